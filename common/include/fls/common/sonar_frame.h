// The frame model every sonar source yields (simulator, recordings, Oculus logs), so that
// everything downstream is tested on simulated data and runs on real data.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace fls {

enum class NavSource { kNone = 0, kDgps = 1, kIns = 2, kUsbl = 3 };

// "none", "dgps", "ins", "usbl" (for logs and JSON).
inline const char* NavSourceName(NavSource source) {
  switch (source) {
    case NavSource::kNone:
      return "none";
    case NavSource::kDgps:
      return "dgps";
    case NavSource::kIns:
      return "ins";
    case NavSource::kUsbl:
      return "usbl";
  }
  return "unknown";
}

// One navigation sample of the vehicle's reference point at the time of a ping.
struct NavSample {
  double lat_deg = 0.0;
  double lon_deg = 0.0;
  double x_m = 0.0;          // Local frame: east of the mission origin.
  double y_m = 0.0;          // Local frame: north of the mission origin.
  double heading_deg = 0.0;  // Clockwise from north.
  double speed_mps = 0.0;
  double depth_m = 0.0;
  double altitude_m = 0.0;  // Above the seabed; the sonar's height follows from it.
  NavSource source = NavSource::kNone;
  double position_stddev_m = 0.0;
  double heading_stddev_deg = 0.0;
};

// Where the sonar sits on the vehicle: lever arm from the navigation reference
// (x forward, y starboard, z down, metres) and its pan and tilt.
struct SonarMount {
  double lever_x_m = 0.0;
  double lever_y_m = 0.0;
  double lever_z_m = 0.0;
  double pan_deg = 0.0;   // Positive to starboard.
  double tilt_deg = 0.0;  // Positive down.
};

// The settings the sonar pinged with.
struct SonarSettings {
  double range_m = 0.0;
  double gain_pct = 0.0;
  double tilt_deg = 0.0;
};

// One ping as a polar image: rows are range samples (row 0 nearest), columns are beams.
struct SonarFrame {
  uint64_t ping_id = 0;
  double timestamp_s = 0.0;  // Mission time.
  cv::Mat image;             // CV_8UC1 or CV_16UC1, samples x beams.
  // Bearing of each beam in degrees, positive to starboard, ascending; uneven spacing allowed.
  std::vector<double> bearings_deg;
  double range_start_m = 0.0;       // Range of row 0.
  double range_resolution_m = 0.0;  // Range step between rows.
  double sound_speed_mps = 1500.0;
  SonarMount mount;
  SonarSettings settings;
  std::optional<NavSample> nav;  // Absent when the source carries no navigation.
  std::string sonar_model;

  int beams() const { return image.cols; }
  int samples() const { return image.rows; }
  double range_max_m() const { return range_start_m + range_resolution_m * samples(); }
};

}  // namespace fls
