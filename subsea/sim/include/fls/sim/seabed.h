// The simulated world: a seabed reflectivity raster over the mission area, and the objects on
// it (mine-like shapes and natural clutter) with their ground truth.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "fls/common/status.h"

namespace fls::sim {

enum class SeabedType { kRipples, kRock, kSeagrass, kFlat };
Result<SeabedType> ParseSeabedType(const std::string& name);
const char* SeabedTypeName(SeabedType type);

enum class ObjectKind { kCylinder, kTruncatedCone, kSphere, kRock };
const char* ObjectKindName(ObjectKind kind);

// An object on the seabed, local frame. Its footprint is a rectangle (cylinder: length x
// diameter along `orientation_deg`), a circle (sphere, cone: base diameter) or an ellipse
// (rock); `height_m` above the seabed sets its shadow.
struct SeabedObject {
  uint32_t id = 0;
  ObjectKind kind = ObjectKind::kCylinder;
  bool mine_like = true;
  double x_m = 0.0;
  double y_m = 0.0;
  double length_m = 2.0;
  double width_m = 0.5;
  double height_m = 0.5;
  double orientation_deg = 0.0;  // Of the long axis, clockwise from north, [0, 180).
  double reflectivity = 1.0;     // Highlight strength relative to sand (~0.35).
};

// A north-up raster of reflectivity (0..1 as CV_8UC1 0..255) with cell (0, 0) at local
// (x0_m, y1_m): columns go east, rows go south.
class SeabedMap {
 public:
  // Builds the map for the box [x0, x1] x [y0, y1] (metres) at `cell_m`, deterministic for `seed`.
  static SeabedMap Generate(SeabedType type, double x0_m, double y0_m, double x1_m, double y1_m,
                            double cell_m, uint64_t seed);

  // Reflectivity 0..255 at a local point; 0 outside the map.
  uint8_t At(double x_m, double y_m) const {
    const int c = static_cast<int>((x_m - x0_m_) * inv_cell_);
    const int r = static_cast<int>((y1_m_ - y_m) * inv_cell_);
    if (static_cast<unsigned>(c) >= static_cast<unsigned>(cols_) ||
        static_cast<unsigned>(r) >= static_cast<unsigned>(rows_)) {
      return 0;
    }
    return data_[static_cast<size_t>(r) * cols_ + c];
  }

  const cv::Mat& raster() const { return raster_; }
  double cell_m() const { return 1.0 / inv_cell_; }
  double x0_m() const { return x0_m_; }
  double y1_m() const { return y1_m_; }

 private:
  cv::Mat raster_;
  const uint8_t* data_ = nullptr;
  int cols_ = 0;
  int rows_ = 0;
  double x0_m_ = 0.0;
  double y1_m_ = 0.0;
  double inv_cell_ = 1.0;
};

// Does the ray from (ox, oy) along the unit vector (ux, uy) cross `object`'s footprint? If so,
// sets the ground ranges where it enters and leaves it (enter >= 0).
bool RayFootprint(const SeabedObject& object, double ox, double oy, double ux, double uy,
                  double* enter_m, double* leave_m);

}  // namespace fls::sim
