// Turning a box of a TileMosaic into a wire PartialMosaic and back. Both sides use it: the
// vehicle to publish, the vessel to paste. Decoding treats the message as untrusted.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>

#include "fls/common/status.h"
#include "fls/common/tile_mosaic.h"
#include "fls/proto/wire.pb.h"

namespace fls {

// The UTM zone a mosaic's grid lives in.
struct GridZone {
  int utm_zone = 0;
  bool utm_north = true;
};

// Fills georef, size, codec, quality, image and mask of `*out` from `box` of `mosaic`
// (other fields are left to the caller). `scale` >= 1 downsamples by that factor (area mean)
// for a coarser cell. JPEG quality 1..100.
Status EncodePartialImage(const TileMosaic& mosaic, const CellBox& box, const GridZone& zone,
                          int jpeg_quality, int scale, wire::PartialMosaic* out);

// A partial mosaic's raster on its own grid: top-left cell (col0, row0) of cells of `cell_m`.
struct PartialRaster {
  GridZone zone;
  double cell_m = 0.0;
  int64_t col0 = 0;
  int64_t row0 = 0;
  cv::Mat values;  // CV_8UC1.
  cv::Mat mask;    // CV_8UC1, 255 where the partial holds data.
};

// Checks and decodes the raster of `partial`: a valid zone, a finite positive cell, a corner on
// the cell grid (within 1 % of a cell), a size within `max_cells`, an image and mask of that size.
Result<PartialRaster> DecodePartialImage(const wire::PartialMosaic& partial, uint64_t max_cells);

}  // namespace fls
