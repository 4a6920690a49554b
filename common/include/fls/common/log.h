// Levelled logging on stderr through spdlog: cheap when a level is off; never used inside
// per-pixel or per-ping inner loops. One line per event a person on watch would want.
#pragma once

#include <spdlog/spdlog.h>

#include <cstdint>
#include <string>

namespace fls {

// Lets through at most one line per `interval_s` for an event that may repeat at any rate (bad
// frames, refused messages), and counts the ones it held back, so a flood cannot fill a disk
// with logs. Time is the caller's (mission time or a monotonic clock), so tests drive it.
class LogLimiter {
 public:
  explicit LogLimiter(double interval_s = 10.0) : interval_s_(interval_s) {}
  // True if a line may be written at `now_s`; `*held_back` (if non-null) is then the number of
  // events held back since the last line let through.
  bool Allow(double now_s, uint64_t* held_back = nullptr) {
    if (have_last_ && now_s - last_s_ < interval_s_ && now_s >= last_s_) {
      ++held_back_;
      return false;
    }
    if (held_back) *held_back = held_back_;
    held_back_ = 0;
    last_s_ = now_s;
    have_last_ = true;
    return true;
  }

 private:
  double interval_s_;
  double last_s_ = 0.0;
  bool have_last_ = false;
  uint64_t held_back_ = 0;
};

// Names the process in every line and sets the level ("trace".."off"); false if unknown.
bool InitLogging(const std::string& program, const std::string& level = "info");

}  // namespace fls
