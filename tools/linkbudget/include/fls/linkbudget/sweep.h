// fls-linkbudget: the link-budget experiments our users run. A simulated mission's vehicle
// (subsea/Vehicle, in virtual time) publishes partial mosaics under each publishing policy; its
// messages cross the reliable transport (common/link ARQ) over a half-duplex acoustic Medium at
// each bit rate and loss (link_sim/transport_run.h). Writes per run and per partial mosaic the
// time from trigger to operator, and the backlog over time, as CSV and PNG plots.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "fls/common/status.h"

namespace fls::linkbudget {

struct SweepOptions {
  std::vector<double> bitrates_bps = {80, 600, 5400};
  std::vector<double> losses = {0.0, 0.1, 0.3};   // i.i.d. packet loss.
  std::vector<uint32_t> every_frames = {20, 60};  // The publishing policy: a partial every N.
  uint32_t send_threshold = 0;  // atr.send_threshold: 0 sends every partial whole.
  double deadline_s = 0;        // > 0: the vehicle's link budget (link_budget.deadline_s) is on.
  std::string scenario = "lawnmower";
  uint32_t frames = 2000;  // Pings of the mission (10 Hz).
  uint64_t seed = 1;
  double distance_m = 1000;
  double mosaic_ttl_s = 3600;  // Partial mosaics given up after this.
  std::string out_dir;         // runs.csv, partials.csv, backlog.csv, latency.png, backlog.png.
};

// The modem used for a bit rate: 32-byte frames up to 100 bps (FSK), 192-byte packets up to
// 1,000 bps (Micro-Modem rate 1), 2,048-byte packets above; half duplex, 0.5 s turnaround.
struct ModemChoice {
  size_t packet_bytes;
  double turnaround_s;
};
ModemChoice ModemFor(double bitrate_bps);

// Runs the sweep; InvalidArgument names a bad option, IoError an output it could not write.
// Returns {"runs": [...]} with each run's figures.
Result<nlohmann::json> RunSweep(const SweepOptions& options);

}  // namespace fls::linkbudget
