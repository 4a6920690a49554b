// Fragmentation of messages into modem packets and their reassembly (issue 6, item 5).
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "fls/common/clock.h"
#include "fls/common/link/packet.h"
#include "fls/common/status.h"

namespace fls::link {

// The most fragments a message may have on a modem of `packet_bytes`: an ACK that carries a
// whole message's bitmap must fit one packet, and kMaxFragmentCount.
uint32_t MaxFragmentCount(size_t packet_bytes);

// Splits `message` into fragments whose encoded packets are at most `packet_bytes` long even
// with a poll id added; every fragment but the last carries the same payload size. An empty
// message is one empty fragment. InvalidArgument if `packet_bytes` leaves no room for payload
// or the message needs more than MaxFragmentCount(packet_bytes) fragments.
Result<std::vector<DataPacket>> FragmentMessage(uint64_t message_id,
                                                std::span<const uint8_t> message,
                                                size_t packet_bytes);

struct ReassemblerConfig {
  size_t max_messages = 64;       // Partial messages held at once (>= 1).
  size_t max_bytes = 8u << 20;    // Payload bytes held across them (>= 1).
  double expiry_s = 600.0;        // A partial idle this long is dropped (> 0).
  size_t completed_window = 256;  // Completed ids remembered to drop late duplicates.
};

struct ReassemblerStats {
  uint64_t fragments_accepted = 0;
  uint64_t fragments_duplicate = 0;
  uint64_t fragments_refused = 0;  // Inconsistent with earlier fragments, or over a limit.
  uint64_t messages_completed = 0;
  uint64_t messages_expired = 0;
};

// Collects fragments of partial messages, in any order and with duplicates, within bounded
// memory. Late duplicates of the last `completed_window` completed messages are recognised
// (kDuplicate); older ones would start a partial again, which expires (ArqReceiver keeps its own,
// larger window of delivered ids). Not thread-safe.
class Reassembler {
 public:
  explicit Reassembler(ReassemblerConfig config);

  struct Outcome {
    enum class Kind {
      kAccepted,   // Stored; the message is not complete yet.
      kDuplicate,  // Already held; ignored.
      kCompleted,  // This fragment completed the message: `message` holds it.
      kRefused,    // Not stored: `reason` says why (the sender will retransmit).
    };
    Kind kind = Kind::kRefused;
    std::vector<uint8_t> message;
    std::string reason;
  };

  // Adds one fragment at mission time `now` (non-decreasing), expiring stale partials first.
  // A new message is refused while max_messages partials are held, and a fragment that would
  // take the held bytes past max_bytes is refused; so is a fragment whose count differs from
  // its message's earlier fragments.
  Outcome Add(Seconds now, const DataPacket& fragment);

  // Drops partials idle for expiry_s or more by `now`; returns how many.
  size_t Expire(Seconds now);

  // Forgets that message `id` completed, so that its fragments are taken again (the
  // application could not keep it, and the sender sends it again).
  void ForgetCompleted(uint64_t id);

  // Which fragments of partial message `id` are held; nullptr if none (unknown, complete or
  // expired). Valid until the next non-const call.
  const std::vector<bool>* Received(uint64_t id) const;
  // The payload of fragment `index` of partial message `id`; nullptr if not held.
  const std::vector<uint8_t>* Fragment(uint64_t id, uint32_t index) const;

  size_t messages_in_progress() const { return partials_.size(); }
  size_t bytes_held() const { return bytes_held_; }
  const ReassemblerStats& stats() const { return stats_; }

 private:
  struct Partial {
    std::vector<std::vector<uint8_t>> fragments;
    std::vector<bool> received;
    size_t count_received = 0;
    size_t bytes = 0;
    Seconds last_activity{0};
  };
  ReassemblerConfig config_;
  std::map<uint64_t, Partial> partials_;
  std::deque<uint64_t> completed_order_;
  std::set<uint64_t> completed_;
  size_t bytes_held_ = 0;
  ReassemblerStats stats_;
};

}  // namespace fls::link
