// The fls-topside daemon: drives a Station from the link and a one-second tick, exports the
// global mosaic into --out periodically and at exit. Runs until SIGINT/SIGTERM, or with
// exit_when_complete until the mission is complete.
#pragma once

#include "fls/common/status.h"
#include "fls/proto/config.pb.h"

namespace fls::topside {

class TopsideApp {
 public:
  // `config` must have passed ValidateConfig.
  explicit TopsideApp(config::TopsideConfig config) : config_(std::move(config)) {}

  // An error names the file or endpoint; running out of max_runtime_s before the mission is
  // complete is an error that says what is missing.
  Status Run();

 private:
  config::TopsideConfig config_;
};

}  // namespace fls::topside
