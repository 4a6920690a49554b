// The fls-link-sim daemon: one Relay on an io_context until SIGINT or SIGTERM.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "fls/common/status.h"
#include "fls/proto/config.pb.h"

namespace fls::link_sim {

// One line of live statistics from Relay::StatsJson: mission time, then per direction the
// frames and bytes delivered, the share of time on air, frames dropped and, with a modem,
// packets lost and the 95th-percentile packet latency. Pure.
std::string LiveStatsLine(const nlohmann::json& stats);

class LinkSimApp {
 public:
  // `config` must have passed ValidateConfig.
  explicit LinkSimApp(config::LinkSimConfig config) : config_(std::move(config)) {}

  // Binds, prints "fls-link-sim: listening subsea_port=P topside_port=Q" on stdout (the ports
  // actually bound, so port 0 picks free ones), relays until a signal, then writes the
  // statistics to config.stats_json if set. An error names the port or file.
  Status Run();

 private:
  config::LinkSimConfig config_;
};

}  // namespace fls::link_sim
