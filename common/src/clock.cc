#include "fls/common/clock.h"

#include <cassert>

namespace fls {

WarpedClock::WarpedClock(double warp) : warp_(warp), epoch_(std::chrono::steady_clock::now()) {
  assert(warp > 0.0);
}

Seconds WarpedClock::Now() const {
  const Seconds wall = std::chrono::steady_clock::now() - epoch_;
  return wall * warp_;
}

std::chrono::steady_clock::duration WarpedClock::ToWall(Seconds mission) const {
  if (mission.count() <= 0.0) return {};
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(mission / warp_);
}

}  // namespace fls
