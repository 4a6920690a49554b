// fls-demo's job: start fls-link-sim, fls-topside and fls-subsea on free loopback ports, run
// the mission to its end, stop them cleanly, and write DIR/report.json.
#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <string>

#include "fls/common/status.h"
#include "fls/demo/child_process.h"
#include "fls/proto/config.pb.h"

namespace fls::demo {

// Checks a config before start; the message names the field.
Status ValidateConfig(const config::DemoConfig& config);

// The config a mission really runs: scenario "mcm" becomes the lawnmower survey with the
// modem, loss and frames of the whole MCM mission, where not set explicitly; any other is
// returned as it is.
config::DemoConfig EffectiveConfig(const config::DemoConfig& config);
// Pings of the mcm mission's lawnmower at 10 Hz (the planned route ends at ping 2,202).
constexpr uint32_t kMcmFrames = 2210;
// The largest fleet fls-demo runs on one machine (each vehicle is two more processes).
constexpr uint32_t kMaxDemoVehicles = 8;

struct MissionOutcome {
  nlohmann::json report;  // As written to report.json.
  bool success = false;   // Every partial sent was received, every command acknowledged.
  std::string why;        // When !success: what was missing.
};

// What the caller wants to hear while a mission runs (both optional).
struct MissionHooks {
  // The operator console's address and login, once fls-topside serves it (config.serve_port
  // set).
  std::function<void(const ConsoleAddress& console)> on_console;
  // With a console: called once the mission is complete and report.json written, while
  // fls-topside still serves the console; returning ends it.
  std::function<void(const MissionOutcome& outcome)> on_mission_done;
};

// Runs the mission. An error (a daemon that would not start or died, a timeout) names the
// daemon and its log file; the report is still written when there is one to write.
Result<MissionOutcome> RunMission(const config::DemoConfig& config, const MissionHooks& hooks = {});

}  // namespace fls::demo
