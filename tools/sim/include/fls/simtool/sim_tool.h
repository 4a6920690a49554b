// fls-sim's job: run the simulator for a mission and write the recording, the ground truth and
// a preview picture.
#pragma once

#include <string>

#include "fls/common/geo.h"
#include "fls/common/status.h"
#include "fls/proto/config.pb.h"

namespace fls::simtool {

struct SimToolOptions {
  config::SimulatorConfig sim;
  geo::LatLon origin{43.0950, 5.9300};
  std::string out_path;      // Recording; required.
  std::string truth_path;    // Ground truth JSON; optional.
  std::string preview_path;  // PNG; optional.
  int preview_frame = -1;    // -1: the ping with the most mine-like targets in view.
  bool quiet = false;
};

// Runs the mission. Errors name the file or the config field.
Status RunSimTool(const SimToolOptions& options);

}  // namespace fls::simtool
