// Projects a polar sonar frame onto the mosaic grid (common/tile_mosaic) from a 2-D pose:
// the paper's orthographic approximation (forward = r cos(theta), starboard = r sin(theta)),
// sampled backwards from each grid cell so the far range has no holes. Bearings come from the
// frame's own table; uneven spacing is handled.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "fls/common/sonar_frame.h"
#include "fls/common/tile_mosaic.h"

namespace fls::subsea {

// Where the sonar head is and which way it looks, in the mosaic's UTM grid.
struct SonarPose2d {
  double easting_m = 0.0;
  double northing_m = 0.0;
  double heading_deg = 0.0;  // Of the sonar's axis, clockwise from north.
};

// The sonar pose from the vehicle's pose and the mount (lever arm x forward / y starboard,
// pan as a pure rotation).
SonarPose2d SonarPoseFromVehicle(double easting_m, double northing_m, double vehicle_heading_deg,
                                 const SonarMount& mount);

// Region of interest within the fan.
struct FanCut {
  double near_m = 0.0;    // Drop ranges nearer than this (water column, blind zone).
  double edge_deg = 0.0;  // Drop this much at each side of the fan.
};

// A projected frame: `values` (CV_8UC1) and `mask` (CV_8UC1, 255 where the fan covers the cell)
// with top-left cell (col0, row0) on the grid of the mosaic it was made for.
struct GridRaster {
  int64_t col0 = 0;
  int64_t row0 = 0;
  cv::Mat values;
  cv::Mat mask;
};

// Projects `frame` (8- or 16-bit; 16-bit is scaled by 1/256) seen from `pose` onto cells of
// `cell_m` on the grid convention of TileMosaic. Empty raster if nothing is left after the cut.
GridRaster ProjectFrame(const SonarFrame& frame, const SonarPose2d& pose, double cell_m,
                        const FanCut& cut);

}  // namespace fls::subsea
