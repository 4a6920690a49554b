// One injectable clock for every timer, rate and timeout, so tests advance time instead of
// sleeping and `--warp K` runs whole missions K times faster than the wall clock.
#pragma once

#include <chrono>

namespace fls {

// Mission time: seconds since the process's mission epoch, as a double-precision duration.
using Seconds = std::chrono::duration<double>;

class Clock {
 public:
  virtual ~Clock() = default;
  // Mission time now. Monotonic non-decreasing.
  virtual Seconds Now() const = 0;
  // The wall-clock duration that `mission` of mission time takes (for real timers).
  virtual std::chrono::steady_clock::duration ToWall(Seconds mission) const = 0;
};

// Mission time from the steady clock, `warp` times faster than the wall clock (warp > 0).
class WarpedClock final : public Clock {
 public:
  explicit WarpedClock(double warp = 1.0);
  Seconds Now() const override;
  std::chrono::steady_clock::duration ToWall(Seconds mission) const override;
  double warp() const { return warp_; }

 private:
  double warp_;
  std::chrono::steady_clock::time_point epoch_;
};

// A clock that moves only when told: for tests and for simulations run as fast as possible.
class ManualClock final : public Clock {
 public:
  explicit ManualClock(Seconds start = Seconds(0)) : now_(start) {}
  Seconds Now() const override { return now_; }
  std::chrono::steady_clock::duration ToWall(Seconds) const override { return {}; }
  void Advance(Seconds by) { now_ += by; }
  void Set(Seconds to) { now_ = to; }

 private:
  Seconds now_;
};

}  // namespace fls
