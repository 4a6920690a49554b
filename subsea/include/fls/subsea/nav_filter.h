// The navigation filter in front of the mosaic: a constant-velocity Kalman filter per axis
// whose process noise is the vehicle's acceleration bound; a position more than 4 sigma (and
// the tolerance) from the prediction is a jump, replaced by the prediction; a jump that lasts
// `reacquire_s` is taken as the truth. Heading is smoothed.
// Pure logic over (sample, mission time); one instance per vehicle.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <optional>

#include "fls/common/sonar_frame.h"

namespace fls {
class ByteReader;
class ByteWriter;
}  // namespace fls

namespace fls::subsea {

struct NavFilterConfig {
  double max_speed_mps = 3.0;   // Faster apparent motion is a jump.
  double max_accel_mps2 = 0.2;  // Bounds how far the vehicle may leave its predicted track.
  double tolerance_m = 1.0;     // Position noise allowed on top of the motion bound.
  double reacquire_s = 15.0;    // A jump that lasts this long is taken as the truth.
  double heading_time_constant_s = 0.2;  // Exponential smoothing of heading; 0: none.
};

class NavFilter {
 public:
  explicit NavFilter(NavFilterConfig config = {}) : config_(config) {}

  // The filtered sample for `measured` at mission time `t_s` (non-decreasing): the filter's
  // position (lat/lon zeroed: derive them from x/y), its standard deviation, and the smoothed
  // heading. A jump is replaced by dead reckoning from the good samples before it.
  NavSample Filter(const NavSample& measured, double t_s);

  // Whether the last sample's position was replaced.
  bool last_repaired() const { return last_repaired_; }
  uint64_t repaired() const { return repaired_; }
  uint64_t reacquired() const { return reacquired_; }

  // The filter's state (not its config), for the vehicle's snapshot; LoadState restores it into
  // a filter of the same config, false with r's error set when the bytes do not decode.
  void SaveState(ByteWriter& w) const;
  bool LoadState(ByteReader& r);

 private:
  NavFilterConfig config_;
  bool started_ = false;
  double t_s_ = 0.0;
  // A constant-velocity Kalman filter per axis (east, north).
  struct Axis {
    double p = 0.0;
    double v = 0.0;
    double P[2][2] = {{0, 0}, {0, 0}};
  };
  void Reset(const double z[2], double r);
  Axis axes_[2];
  double heading_deg_ = 0.0;
  double rejecting_since_s_ = -1.0;
  double jump_m_[2] = {0, 0};  // The displacement when the current jump began (east, north).
  bool last_repaired_ = false;
  uint64_t repaired_ = 0;
  uint64_t reacquired_ = 0;
};

}  // namespace fls::subsea
