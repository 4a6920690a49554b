// The fls-subsea daemon: drives a Vehicle from the ping timer and the link, sends what it
// produces, reports status periodically. Runs until SIGINT or SIGTERM.
#pragma once

#include "fls/common/status.h"
#include "fls/proto/config.pb.h"

namespace fls::subsea {

class SubseaApp {
 public:
  // `config` must have passed ValidateConfig.
  explicit SubseaApp(config::SubseaConfig config) : config_(std::move(config)) {}

  // Runs the mission; after the planned pings it keeps obeying commands until a signal.
  // Writes config.stats_json at exit if set. An error names the file or endpoint.
  Status Run();

 private:
  config::SubseaConfig config_;
};

}  // namespace fls::subsea
