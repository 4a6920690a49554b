// Levelled logging on stderr through spdlog: cheap when a level is off; never used inside
// per-pixel or per-ping inner loops. One line per event a person on watch would want.
#pragma once

#include <spdlog/spdlog.h>

#include <cstdint>
#include <string>

namespace fls {

// Rate limit for a repeated warning (a bad frame, a refused packet or connection), so that a
// flood of them cannot flood the log: the first is logged at once, then at most one line per
// `interval_s` of the caller's time, saying how many were not logged since the last line.
// Pure: the caller passes its (mission) time; not thread-safe.
class LogLimiter {
 public:
  explicit LogLimiter(double interval_s = 10.0) : interval_s_(interval_s) {}

  // Counts an event at `now_s`. True if it is to be logged, and then `*suppressed` (if not
  // null) is the number of events since the last logged one that were not.
  bool Allow(double now_s, uint64_t* suppressed = nullptr) {
    ++events_;
    if (logged_ && now_s - last_s_ < interval_s_) {
      ++since_;
      ++suppressed_total_;
      return false;
    }
    if (suppressed != nullptr) *suppressed = since_;
    logged_ = true;
    last_s_ = now_s;
    since_ = 0;
    return true;
  }
  uint64_t events() const { return events_; }
  uint64_t suppressed_total() const { return suppressed_total_; }  // Events never logged.

 private:
  double interval_s_;
  bool logged_ = false;
  double last_s_ = 0.0;
  uint64_t since_ = 0;
  uint64_t events_ = 0;
  uint64_t suppressed_total_ = 0;
};

// " (N more like it not logged)" after a line a LogLimiter let through, or "" when N is 0.
inline std::string SuppressedNote(uint64_t suppressed) {
  return suppressed == 0 ? std::string()
                         : " (" + std::to_string(suppressed) + " more like it not logged)";
}

// Names the process in every line and sets the level ("trace".."off"); false if unknown.
bool InitLogging(const std::string& program, const std::string& level = "info");

}  // namespace fls
