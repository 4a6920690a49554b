#include "fls/link_sim/channel.h"

#include <algorithm>
#include <cassert>

namespace fls::link_sim {

ChannelDirection::ChannelDirection(double bitrate_bps, Seconds delay, size_t max_queued_frames,
                                   size_t overhead_bytes)
    : bitrate_bps_(bitrate_bps),
      delay_(delay),
      max_queued_frames_(max_queued_frames),
      overhead_bytes_(overhead_bytes) {
  assert(bitrate_bps > 0.0 && delay.count() >= 0.0);
}

bool ChannelDirection::Offer(Seconds now, std::vector<uint8_t> bytes) {
  const size_t wire_bytes = bytes.size() + overhead_bytes_;
  ++stats_.frames_offered;
  stats_.bytes_offered += wire_bytes;
  // Frames not yet on air at `now` are the transmitter's queue: the newest ones, since frames
  // go on air in order, so count from the back.
  size_t waiting = 0;
  for (auto it = frames_.rbegin(); it != frames_.rend() && it->tx_start > now; ++it) ++waiting;
  if (waiting >= max_queued_frames_) {
    ++stats_.frames_dropped;
    return false;
  }
  const Seconds tx_start = std::max(now, busy_until_);
  const Seconds on_air(static_cast<double>(wire_bytes) * 8.0 / bitrate_bps_);
  busy_until_ = tx_start + on_air;
  stats_.busy_s += on_air.count();
  frames_.push_back({now, tx_start, busy_until_ + delay_, std::move(bytes)});
  return true;
}

std::vector<std::vector<uint8_t>> ChannelDirection::TakeArrived(Seconds now) {
  std::vector<std::vector<uint8_t>> out;
  while (!frames_.empty() && frames_.front().arrival <= now) {
    InFlight& f = frames_.front();
    ++stats_.frames_delivered;
    stats_.bytes_delivered += f.bytes.size() + overhead_bytes_;
    stats_.max_latency_s = std::max(stats_.max_latency_s, (f.arrival - f.offered).count());
    out.push_back(std::move(f.bytes));
    frames_.pop_front();
  }
  return out;
}

std::optional<Seconds> ChannelDirection::NextArrival() const {
  if (frames_.empty()) return std::nullopt;
  return frames_.front().arrival;
}

}  // namespace fls::link_sim
