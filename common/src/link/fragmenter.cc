#include "fls/common/link/fragmenter.h"

#include <algorithm>
#include <cassert>

namespace fls::link {
namespace {

// Header + CRC bytes of the largest-overhead packet of a message of `count` fragments, poll
// id included.
size_t WorstOverhead(uint64_t message_id, uint32_t count) {
  return DataOverheadBytes(DataPacket{.message_id = message_id,
                                      .fragment_index = count - 1,
                                      .fragment_count = count,
                                      .poll_id = kMaxPollId,
                                      .payload = {}});
}

}  // namespace

uint32_t MaxFragmentCount(size_t packet_bytes) {
  // An ACK holding one entry with a 10-byte id and a 2-byte count.
  const size_t fixed = AckBytes(kMaxPollId, UINT32_MAX, 1, 10 + 2);
  if (packet_bytes <= fixed) return 1;
  const size_t bits = 8 * (packet_bytes - fixed);
  return static_cast<uint32_t>(std::min<size_t>(bits, kMaxFragmentCount));
}

Result<std::vector<DataPacket>> FragmentMessage(uint64_t message_id,
                                                std::span<const uint8_t> message,
                                                size_t packet_bytes) {
  const uint32_t max_count = MaxFragmentCount(packet_bytes);
  uint32_t count = 1;
  size_t capacity = 0;
  // The header grows with the count's varint, which can raise the count: iterate to a fixpoint
  // (at most a few rounds, the count only grows).
  for (int round = 0; round < 8; ++round) {
    const size_t overhead = WorstOverhead(message_id, count);
    if (packet_bytes <= overhead) {
      return Status::InvalidArgument("a modem packet of " + std::to_string(packet_bytes) +
                                     " bytes leaves no room for payload after a " +
                                     std::to_string(overhead) + "-byte header");
    }
    capacity = packet_bytes - overhead;
    const size_t needed = std::max<size_t>(1, (message.size() + capacity - 1) / capacity);
    if (needed > max_count) {
      return Status::InvalidArgument(
          "message " + std::to_string(message_id) + " of " + std::to_string(message.size()) +
          " bytes needs " + std::to_string(needed) + " fragments of " + std::to_string(capacity) +
          " bytes; at most " + std::to_string(max_count) + " fit one ACK: send smaller messages");
    }
    if (needed == count) break;
    count = static_cast<uint32_t>(needed);
  }
  std::vector<DataPacket> out;
  out.reserve(count);
  for (uint32_t i = 0; i < count; ++i) {
    const size_t begin = std::min(message.size(), size_t{i} * capacity);
    const size_t end = std::min(message.size(), begin + capacity);
    out.push_back(DataPacket{.message_id = message_id,
                             .fragment_index = i,
                             .fragment_count = count,
                             .poll_id = 0,
                             .payload = {message.begin() + begin, message.begin() + end}});
  }
  return out;
}

Reassembler::Reassembler(ReassemblerConfig config) : config_(config) {
  assert(config_.max_messages >= 1 && config_.max_bytes >= 1 && config_.expiry_s > 0);
}

Reassembler::Outcome Reassembler::Add(Seconds now, const DataPacket& f) {
  Expire(now);
  auto refuse = [this](std::string reason) {
    ++stats_.fragments_refused;
    return Outcome{.kind = Outcome::Kind::kRefused, .message = {}, .reason = std::move(reason)};
  };
  const std::string what = "message " + std::to_string(f.message_id) + " fragment " +
                           std::to_string(f.fragment_index) + "/" +
                           std::to_string(f.fragment_count);
  if (f.fragment_count == 0 || f.fragment_index >= f.fragment_count) {
    return refuse(what + ": index out of range");
  }
  if (completed_.contains(f.message_id)) {
    ++stats_.fragments_duplicate;
    return Outcome{.kind = Outcome::Kind::kDuplicate, .message = {}, .reason = {}};
  }
  auto remember = [this](uint64_t id) {
    if (config_.completed_window == 0) return;
    completed_.insert(id);
    completed_order_.push_back(id);
    while (completed_order_.size() > config_.completed_window) {
      completed_.erase(completed_order_.front());
      completed_order_.pop_front();
    }
  };
  if (f.fragment_count == 1) {
    remember(f.message_id);
    ++stats_.fragments_accepted;
    ++stats_.messages_completed;
    return Outcome{.kind = Outcome::Kind::kCompleted, .message = f.payload, .reason = {}};
  }
  auto it = partials_.find(f.message_id);
  if (it == partials_.end()) {
    if (partials_.size() >= config_.max_messages) {
      return refuse(what + ": " + std::to_string(partials_.size()) +
                    " partial messages held already (max_messages)");
    }
  } else if (it->second.received.size() != f.fragment_count) {
    return refuse(what + ": fragment count differs from the " +
                  std::to_string(it->second.received.size()) + " seen before");
  } else if (it->second.received[f.fragment_index]) {
    ++stats_.fragments_duplicate;
    it->second.last_activity = now;
    return Outcome{.kind = Outcome::Kind::kDuplicate, .message = {}, .reason = {}};
  }
  if (bytes_held_ + f.payload.size() > config_.max_bytes) {
    return refuse(what + ": " + std::to_string(bytes_held_) + " bytes held already, " +
                  std::to_string(f.payload.size()) + " more exceed max_bytes " +
                  std::to_string(config_.max_bytes));
  }
  if (it == partials_.end()) {
    Partial p;
    p.fragments.resize(f.fragment_count);
    p.received.assign(f.fragment_count, false);
    it = partials_.emplace(f.message_id, std::move(p)).first;
  }
  Partial& p = it->second;
  p.fragments[f.fragment_index] = f.payload;
  p.received[f.fragment_index] = true;
  ++p.count_received;
  p.bytes += f.payload.size();
  bytes_held_ += f.payload.size();
  p.last_activity = now;
  ++stats_.fragments_accepted;
  if (p.count_received < p.received.size()) {
    return Outcome{.kind = Outcome::Kind::kAccepted, .message = {}, .reason = {}};
  }
  std::vector<uint8_t> message;
  message.reserve(p.bytes);
  for (const auto& frag : p.fragments) message.insert(message.end(), frag.begin(), frag.end());
  bytes_held_ -= p.bytes;
  partials_.erase(it);
  remember(f.message_id);
  ++stats_.messages_completed;
  return Outcome{.kind = Outcome::Kind::kCompleted, .message = std::move(message), .reason = {}};
}

void Reassembler::ForgetCompleted(uint64_t id) {
  if (completed_.erase(id) == 0) return;
  if (auto it = std::find(completed_order_.begin(), completed_order_.end(), id);
      it != completed_order_.end()) {
    completed_order_.erase(it);
  }
}

size_t Reassembler::Expire(Seconds now) {
  size_t dropped = 0;
  for (auto it = partials_.begin(); it != partials_.end();) {
    if ((now - it->second.last_activity).count() >= config_.expiry_s) {
      bytes_held_ -= it->second.bytes;
      it = partials_.erase(it);
      ++dropped;
    } else {
      ++it;
    }
  }
  stats_.messages_expired += dropped;
  return dropped;
}

const std::vector<bool>* Reassembler::Received(uint64_t id) const {
  const auto it = partials_.find(id);
  return it == partials_.end() ? nullptr : &it->second.received;
}

const std::vector<uint8_t>* Reassembler::Fragment(uint64_t id, uint32_t index) const {
  const auto it = partials_.find(id);
  if (it == partials_.end() || index >= it->second.received.size() || !it->second.received[index]) {
    return nullptr;
  }
  return &it->second.fragments[index];
}

}  // namespace fls::link
