#include "fls/common/link/arq.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <iterator>
#include <limits>
#include <string>
#include <utility>
#include <variant>

#include "fls/common/link/priority_queue.h"

namespace fls::link {

Status ValidateArqSenderConfig(const ArqSenderConfig& c) {
  auto bad = [](const std::string& what) { return Status::InvalidArgument("arq sender: " + what); };
  if (c.batch_packets < 1) return bad("batch_packets must be >= 1");
  if (!(c.min_rto_s > 0)) return bad("min_rto_s must be > 0");
  if (!(c.max_rto_s >= c.min_rto_s)) return bad("max_rto_s must be >= min_rto_s");
  if (!(c.initial_rto_s >= c.min_rto_s && c.initial_rto_s <= c.max_rto_s)) {
    return bad("initial_rto_s must be within [min_rto_s, max_rto_s]");
  }
  if (!(c.clock_granularity_s >= 0)) return bad("clock_granularity_s must be >= 0");
  if (!(c.max_backoff >= 1)) return bad("max_backoff must be >= 1");
  if (c.max_messages < 1) return bad("max_messages must be >= 1");
  if (c.fec_group > kMaxFragmentCount) return bad("fec_group must be <= 4096");
  auto probe = FragmentMessage(0, {}, c.packet_bytes - (c.fec_group > 0 ? kRepairExtraBytes : 0));
  if (!probe.ok()) return bad("packet_bytes: " + probe.status().message());
  return Status::Ok();
}

Status ValidateArqReceiverConfig(const ArqReceiverConfig& c) {
  auto bad = [](const std::string& what) {
    return Status::InvalidArgument("arq receiver: " + what);
  };
  const size_t smallest = AckBytes(kMaxPollId, UINT32_MAX, 1, 10 + 2) + 1;
  if (c.packet_bytes < smallest) {
    return bad("packet_bytes must be >= " + std::to_string(smallest) + " (one ACK entry)");
  }
  if (!(c.ack_delay_s > 0)) return bad("ack_delay_s must be > 0");
  if (c.dedup_window < 1) return bad("dedup_window must be >= 1");
  if (c.reassembly.max_messages < 1 || c.reassembly.max_bytes < 1 || !(c.reassembly.expiry_s > 0)) {
    return bad("reassembly limits must be >= 1 and expiry_s > 0");
  }
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// ArqSender

ArqSender::ArqSender(ArqSenderConfig config)
    : config_(config), rto_s_(config.initial_rto_s), base_rto_s_(config.initial_rto_s) {
  assert(ValidateArqSenderConfig(config_).ok());
}

Status ArqSender::Send(Seconds now, uint64_t id, std::span<const uint8_t> bytes, double ttl_s,
                       int rank, double value) {
  ExpireMessages(now);
  if (!(ttl_s > 0) || !std::isfinite(ttl_s)) {
    return Status::InvalidArgument("message " + std::to_string(id) + ": ttl_s must be > 0 (got " +
                                   std::to_string(ttl_s) + ")");
  }
  if (!(value > 0) || !std::isfinite(value)) {
    return Status::InvalidArgument("message " + std::to_string(id) + ": value must be > 0 (got " +
                                   std::to_string(value) + ")");
  }
  if (messages_.contains(id)) {
    return Status::InvalidArgument("message " + std::to_string(id) +
                                   " is still being sent: message ids must be unique");
  }
  if (messages_.size() >= config_.max_messages) {
    return Status::Unavailable(std::to_string(messages_.size()) +
                               " messages pending (max_messages): try again later");
  }
  const bool fec = config_.fec_group > 0 && rank >= config_.fec_min_rank;
  auto fragments = FragmentMessage(id, bytes, config_.packet_bytes - (fec ? kRepairExtraBytes : 0));
  if (!fragments.ok()) return fragments.status();
  Message m;
  m.fragments = std::move(fragments).value();
  const uint8_t packet_rank = static_cast<uint8_t>(std::clamp<int>(rank, 0, kMaxPacketRank));
  for (DataPacket& f : m.fragments) f.rank = packet_rank;
  m.fec = fec;
  if (fec) {
    m.repair_sent.assign((m.fragments.size() + config_.fec_group - 1) / config_.fec_group, false);
  }
  m.state.assign(m.fragments.size(), FragState::kPending);
  m.ever_sent.assign(m.fragments.size(), false);
  m.accepted = now;
  m.deadline = now + Seconds(ttl_s);
  m.rank = rank;
  m.value = value;
  m.sequence = next_sequence_++;
  messages_.emplace(id, std::move(m));
  auto rank_of = [this](uint64_t other) {
    const auto it = messages_.find(other);
    return it == messages_.end() ? std::numeric_limits<int>::min() : it->second.rank;
  };
  ++stats_.messages_accepted;
  // Outranks what the batch still has to hand out: rebuild the rest of the batch.
  const bool outranks = std::any_of(batch_queue_.begin(), batch_queue_.end(),
                                    [&](const FragRef& r) { return rank_of(r.id) > rank; });
  if (outranks) {
    batch_queue_.clear();  // Their fragments are still pending.
    BuildBatch(now);
  }
  return Status::Ok();
}

void ArqSender::ExpireMessages(Seconds now) {
  for (auto it = messages_.begin(); it != messages_.end();) {
    if (it->second.deadline <= now) {
      events_.push_back(ArqEvent{.kind = ArqEvent::Kind::kExpired,
                                 .message_id = it->first,
                                 .at = now,
                                 .fragments = static_cast<uint32_t>(it->second.fragments.size()),
                                 .fragments_acked = it->second.acked});
      ++stats_.messages_expired;
      it = messages_.erase(it);
    } else {
      ++it;
    }
  }
}

void ArqSender::BuildBatch(Seconds now) {
  // A batch started (and not yet polled) keeps its size: what was handed out counts.
  const size_t capacity = std::max<size_t>(
      1, config_.batch_packets - std::min(config_.batch_packets, batch_sent_.size()));
  // Messages with a fragment to send, best first: rank, then value × age / ttl, then age.
  struct Candidate {
    int rank;
    double priority;
    uint64_t sequence;
    uint64_t id;
  };
  std::vector<Candidate> candidates;
  for (const auto& [id, m] : messages_) {
    if (std::find(m.state.begin(), m.state.end(), FragState::kPending) == m.state.end()) continue;
    const double ttl_s = (m.deadline - m.accepted).count();
    candidates.push_back(
        {m.rank, ClassPriority(m.value, (now - m.accepted).count(), ttl_s), m.sequence, id});
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    if (a.rank != b.rank) return a.rank < b.rank;
    if (a.priority != b.priority) return a.priority > b.priority;
    return a.sequence < b.sequence;
  });
  for (const Candidate& c : candidates) {
    if (batch_queue_.size() >= capacity) break;
    const Message& m = messages_.at(c.id);
    for (uint32_t i = 0; i < m.state.size() && batch_queue_.size() < capacity; ++i) {
      if (m.state[i] == FragState::kPending) batch_queue_.push_back({c.id, i});
    }
  }
}

std::optional<std::vector<uint8_t>> ArqSender::NextPacket(Seconds now) {
  ExpireMessages(now);
  if (awaiting_) {
    if (now < awaiting_->deadline) return std::nullopt;
    ++stats_.timeouts;
    // Doubling, but at most max_backoff times the estimate: losses on an acoustic link are the
    // channel's, not congestion, and a long RTO only leaves the link idle.
    rto_s_ = std::min({config_.max_rto_s, 2 * rto_s_, config_.max_backoff * base_rto_s_});
    EndBatch();
  }
  auto live = [this](const FragRef& r) {
    const auto m = messages_.find(r.id);
    if (m == messages_.end()) return false;
    if (!r.repair) return m->second.state[r.index] != FragState::kAcked;
    const size_t end = std::min(m->second.state.size(), r.index + config_.fec_group);
    for (size_t i = r.index; i < end; ++i) {
      if (m->second.state[i] != FragState::kAcked) return true;
    }
    return false;
  };
  std::erase_if(batch_queue_, [&](const FragRef& r) { return !live(r); });
  if (batch_queue_.empty() && !batch_sent_.empty()) {
    // The batch's remaining fragments went away (acked or expired) before its poll was sent:
    // end the batch with a poll on a fragment still in flight, if any.
    std::erase_if(batch_sent_, [&](const FragRef& r) { return !live(r); });
    if (!batch_sent_.empty()) {
      batch_queue_.push_back(batch_sent_.back());
      batch_sent_.pop_back();
    }
  }
  if (batch_queue_.empty()) BuildBatch(now);
  if (batch_queue_.empty()) return std::nullopt;

  const FragRef ref = batch_queue_.front();
  batch_queue_.pop_front();
  Message& m = messages_.at(ref.id);
  Packet packet;
  if (ref.repair) {
    packet = MakeRepair(m, ref.id, ref.index);
    ++stats_.repair_packets_sent;
  } else {
    packet = m.fragments[ref.index];
    if (m.ever_sent[ref.index]) ++stats_.fragments_retransmitted;
    m.ever_sent[ref.index] = true;
    m.state[ref.index] = FragState::kInFlight;
    if (auto repair = RepairDue(ref.id, m, ref.index)) {
      m.repair_sent[repair->index / config_.fec_group] = true;
      batch_queue_.push_front(*repair);  // Right behind its group.
    }
  }
  ++stats_.packets_sent;
  batch_sent_.push_back(ref);
  if (batch_queue_.empty()) {
    const uint32_t poll_id = next_poll_id_;
    if (auto* data = std::get_if<DataPacket>(&packet)) {
      data->poll_id = poll_id;
    } else {
      std::get<RepairPacket>(packet).poll_id = poll_id;
    }
    next_poll_id_ = next_poll_id_ % kMaxPollId + 1;
    awaiting_ = Awaiting{.poll_id = poll_id,
                         .sent_at = now,
                         .deadline = now + Seconds(rto_s_),
                         .batch = std::move(batch_sent_)};
    batch_sent_.clear();
    ++stats_.batches_sent;
  }
  return EncodePacket(packet);
}

std::optional<ArqSender::FragRef> ArqSender::RepairDue(uint64_t id, const Message& m,
                                                       uint32_t index) const {
  if (!m.fec) return std::nullopt;
  const size_t group = index / config_.fec_group;
  if (m.repair_sent[group]) return std::nullopt;
  const uint32_t first = static_cast<uint32_t>(group * config_.fec_group);
  const size_t end = std::min(m.fragments.size(), first + config_.fec_group);
  for (size_t i = first; i < end; ++i) {
    if (!m.ever_sent[i]) return std::nullopt;
  }
  return FragRef{.id = id, .index = first, .repair = true};
}

RepairPacket ArqSender::MakeRepair(const Message& m, uint64_t id, uint32_t first) const {
  const size_t end = std::min(m.fragments.size(), first + config_.fec_group);
  RepairPacket r{.message_id = id,
                 .first_index = first,
                 .group_size = static_cast<uint32_t>(end - first),
                 .fragment_count = static_cast<uint32_t>(m.fragments.size()),
                 .last_bytes = 0,
                 .poll_id = 0,
                 .payload = {},
                 .rank = m.fragments.front().rank};
  for (size_t i = first; i < end; ++i) {
    const std::vector<uint8_t>& p = m.fragments[i].payload;
    if (p.size() > r.payload.size()) r.payload.resize(p.size(), 0);
    for (size_t k = 0; k < p.size(); ++k) r.payload[k] ^= p[k];
  }
  if (end == m.fragments.size()) {
    r.last_bytes = static_cast<uint32_t>(m.fragments.back().payload.size());
  }
  return r;
}

void ArqSender::EndBatch() {
  assert(awaiting_);
  for (const FragRef& r : awaiting_->batch) {
    if (r.repair) continue;
    auto m = messages_.find(r.id);
    if (m != messages_.end() && m->second.state[r.index] == FragState::kInFlight) {
      m->second.state[r.index] = FragState::kPending;
    }
  }
  awaiting_.reset();
}

void ArqSender::MarkAcked(Seconds now, uint64_t id, uint32_t index) {
  auto it = messages_.find(id);
  if (it == messages_.end()) return;
  Message& m = it->second;
  if (index >= m.state.size() || m.state[index] == FragState::kAcked) return;
  m.state[index] = FragState::kAcked;
  if (++m.acked == m.state.size()) Confirm(now, it);
}

void ArqSender::Confirm(Seconds now, std::map<uint64_t, Message>::iterator it) {
  events_.push_back(
      ArqEvent{.kind = ArqEvent::Kind::kConfirmed,
               .message_id = it->first,
               .at = now,
               .fragments = static_cast<uint32_t>(it->second.fragments.size()),
               .fragments_acked = static_cast<uint32_t>(it->second.fragments.size())});
  ++stats_.messages_confirmed;
  messages_.erase(it);
}

Status ArqSender::OnPacket(Seconds now, std::span<const uint8_t> bytes) {
  ExpireMessages(now);
  auto decoded = DecodePacket(bytes);
  if (!decoded.ok()) {
    ++stats_.packets_refused;
    return decoded.status();
  }
  const auto* ack = std::get_if<AckPacket>(&decoded.value());
  if (ack == nullptr) {
    ++stats_.packets_refused;
    return Status::InvalidArgument("arq sender: got a data packet; route data to the receiver");
  }
  ++stats_.acks_received;
  for (const AckEntry& e : ack->entries) {
    auto it = messages_.find(e.message_id);
    if (it == messages_.end()) continue;  // Confirmed or expired already.
    if (e.complete) {
      // Confirm at once (without walking each fragment).
      it->second.acked = static_cast<uint32_t>(it->second.state.size());
      Confirm(now, it);
      continue;
    }
    if (e.received.size() != it->second.state.size()) continue;  // Not this message's shape.
    for (uint32_t i = 0; i < e.received.size(); ++i) {
      if (e.received[i]) {
        MarkAcked(now, e.message_id, i);
        if (!messages_.contains(e.message_id)) break;
      } else if (it->second.state[i] == FragState::kAcked) {
        // The receiver no longer has it (it restarted, or its partial expired): send it again.
        it->second.state[i] = FragState::kPending;
        --it->second.acked;
        ++stats_.fragments_unacked;
      }
    }
  }
  if (awaiting_ && !ack->more) {
    if (ack->echo_poll_id == awaiting_->poll_id) {
      const double rtt_s = (now - awaiting_->sent_at).count() - ack->hold_ms / 1000.0;
      AddRttSample(std::max(0.0, rtt_s));
      EndBatch();  // What the ACK did not list was lost: send it again in the next batch.
    } else if (ack->echo_poll_id == 0) {
      // The receiver's delayed ACK after a silence: the poll was lost, the ACK still says what
      // arrived. Ending the batch now saves waiting for the RTO (no RTT sample from it).
      EndBatch();
    }
  }
  return Status::Ok();
}

void ArqSender::AddRttSample(double r) {
  ++stats_.rtt_samples;
  if (!srtt_s_) {
    srtt_s_ = r;
    rttvar_s_ = r / 2;
  } else {
    rttvar_s_ = 0.75 * rttvar_s_ + 0.25 * std::abs(*srtt_s_ - r);
    srtt_s_ = 0.875 * *srtt_s_ + 0.125 * r;
  }
  base_rto_s_ = std::clamp(*srtt_s_ + std::max(config_.clock_granularity_s, 4 * rttvar_s_),
                           config_.min_rto_s, config_.max_rto_s);
  rto_s_ = base_rto_s_;
}

std::optional<Seconds> ArqSender::NextTimer(Seconds now) const {
  std::optional<Seconds> t;
  auto take = [&t](Seconds s) {
    if (!t || s < *t) t = s;
  };
  for (const auto& [id, m] : messages_) take(m.deadline);
  if (awaiting_) {
    take(awaiting_->deadline);
  } else if (!batch_queue_.empty() || !batch_sent_.empty()) {
    take(now);
  } else {
    for (const auto& [id, m] : messages_) {
      if (std::find(m.state.begin(), m.state.end(), FragState::kPending) != m.state.end()) {
        take(now);
        break;
      }
    }
  }
  return t;
}

std::vector<ArqEvent> ArqSender::TakeEvents() { return std::exchange(events_, {}); }

// ---------------------------------------------------------------------------------------------
// ArqReceiver

ArqReceiver::ArqReceiver(ArqReceiverConfig config)
    : config_(config), reassembler_(config.reassembly) {
  assert(ValidateArqReceiverConfig(config_).ok());
}

void ArqReceiver::Touch(uint64_t id) {
  if (touched_set_.insert(id).second) touched_.push_back(id);
}

Status ArqReceiver::OnPacket(Seconds now, std::span<const uint8_t> bytes) {
  ++stats_.packets_received;
  reassembler_.Expire(now);
  if (repairs_.size() > config_.reassembly.max_messages) {
    // Repairs of messages that are no longer partial (expired): forget them.
    std::erase_if(repairs_, [this](const auto& e) { return !reassembler_.Received(e.first); });
  }
  auto decoded = DecodePacket(bytes);
  if (!decoded.ok()) {
    ++stats_.packets_refused;
    return decoded.status();
  }
  if (auto* repair = std::get_if<RepairPacket>(&decoded.value())) {
    ++stats_.repairs_received;
    const uint64_t id = repair->message_id;
    const uint32_t poll_id = repair->poll_id;
    if (WasDelivered(id)) {
      ++stats_.messages_duplicate;
    } else {
      // Bounded: repairs are kept only for as many messages as may be partial at once.
      auto& held = repairs_[id];
      if (repairs_.size() <= 2 * config_.reassembly.max_messages &&
          held.size() < kMaxFragmentCount) {
        held.push_back(std::move(*repair));
      }
      if (held.empty()) repairs_.erase(id);
      TryRepair(now, id);
    }
    Touch(id);
    HandlePoll(now, poll_id);
    return Status::Ok();
  }
  auto* data = std::get_if<DataPacket>(&decoded.value());
  if (data == nullptr) {
    ++stats_.packets_refused;
    return Status::InvalidArgument("arq receiver: got an ACK; route ACKs to the sender");
  }
  Status result;
  if (WasDelivered(data->message_id)) {
    ++stats_.messages_duplicate;
    Touch(data->message_id);
  } else {
    auto outcome = reassembler_.Add(now, *data);
    switch (outcome.kind) {
      case Reassembler::Outcome::Kind::kCompleted:
        Complete(now, data->message_id, std::move(outcome.message), data->fragment_count);
        break;
      case Reassembler::Outcome::Kind::kDuplicate:
        ++stats_.fragments_duplicate;
        Touch(data->message_id);
        break;
      case Reassembler::Outcome::Kind::kAccepted:
        Touch(data->message_id);
        if (repairs_.contains(data->message_id)) TryRepair(now, data->message_id);
        break;
      case Reassembler::Outcome::Kind::kRefused:
        if (reassembler_.Received(data->message_id) != nullptr) Touch(data->message_id);
        result = Status::Unavailable("arq receiver: " + outcome.reason);
        break;
    }
  }
  HandlePoll(now, data->poll_id);
  return result;
}

void ArqReceiver::HandlePoll(Seconds now, uint32_t poll_id) {
  if (poll_id != 0) {
    ++stats_.polls_received;
    echo_poll_ = poll_id;
    poll_at_ = now;
    ack_due_ = now;
  } else if (echo_poll_ == 0) {
    ack_due_ = now + Seconds(config_.ack_delay_s);
  }
}

void ArqReceiver::Complete(Seconds now, uint64_t id, std::vector<uint8_t> message,
                           uint32_t fragment_count) {
  delivered_.push_back(DeliveredMessage{
      .id = id, .at = now, .bytes = std::move(message), .fragment_count = fragment_count});
  forgotten_.erase(id);
  ++stats_.messages_delivered;
  delivered_order_.push_back(id);
  delivered_set_.insert(id);
  while (delivered_order_.size() > config_.dedup_window) {
    delivered_set_.erase(delivered_order_.front());
    delivered_order_.pop_front();
  }
  repairs_.erase(id);
  Touch(id);
}

void ArqReceiver::TryRepair(Seconds now, uint64_t id) {
  auto it = repairs_.find(id);
  if (it == repairs_.end()) return;
  for (size_t k = 0; k < it->second.size();) {
    const std::vector<bool>* map = reassembler_.Received(id);
    if (map == nullptr) return;  // Nothing held yet (or it completed): keep the repairs.
    const RepairPacket& r = it->second[k];
    if (r.fragment_count != map->size()) {  // Not this message's shape: useless.
      it->second.erase(it->second.begin() + static_cast<std::ptrdiff_t>(k));
      continue;
    }
    uint32_t missing = 0, lost = 0;
    for (uint32_t i = r.first_index; i < r.first_index + r.group_size; ++i) {
      if (!(*map)[i]) {
        ++missing;
        lost = i;
      }
    }
    if (missing > 1) {
      ++k;
      continue;
    }
    if (missing == 1) {
      std::vector<uint8_t> payload = r.payload;
      for (uint32_t i = r.first_index; i < r.first_index + r.group_size; ++i) {
        if (i == lost) continue;
        const std::vector<uint8_t>* f = reassembler_.Fragment(id, i);
        // Every fragment but the message's last is as long as the repair (the sender cuts them
        // equal): anything else is a repair of other fragments (say, of a sender restarted
        // with another fec_group), and rebuilding from it would corrupt the message.
        const bool full = i + 1 < r.fragment_count;
        if (f == nullptr || f->size() > payload.size() || (full && f->size() != payload.size())) {
          payload.clear();
          break;
        }
        for (size_t b = 0; b < f->size(); ++b) payload[b] ^= (*f)[b];
      }
      if (!payload.empty() || r.payload.empty()) {
        payload.resize(lost + 1 == r.fragment_count ? r.last_bytes : r.payload.size());
        auto outcome = reassembler_.Add(now, DataPacket{.message_id = id,
                                                        .fragment_index = lost,
                                                        .fragment_count = r.fragment_count,
                                                        .poll_id = 0,
                                                        .payload = std::move(payload)});
        if (outcome.kind == Reassembler::Outcome::Kind::kCompleted ||
            outcome.kind == Reassembler::Outcome::Kind::kAccepted) {
          ++stats_.fragments_repaired;
        }
        if (outcome.kind == Reassembler::Outcome::Kind::kCompleted) {
          Complete(now, id, std::move(outcome.message), r.fragment_count);  // Erases the repairs.
          return;
        }
      }
    }
    it->second.erase(it->second.begin() + static_cast<std::ptrdiff_t>(k));
  }
  if (it->second.empty()) repairs_.erase(it);
}

std::optional<std::vector<uint8_t>> ArqReceiver::NextPacket(Seconds now) {
  reassembler_.Expire(now);
  if (!ack_due_ || now < *ack_due_) return std::nullopt;
  const uint32_t hold_ms =
      echo_poll_ == 0
          ? 0
          : static_cast<uint32_t>(std::lround(std::max(0.0, (now - poll_at_).count()) * 1000.0));
  AckPacket ack{.echo_poll_id = echo_poll_, .hold_ms = hold_ms, .more = false, .entries = {}};
  size_t entry_bytes = 0;
  size_t used = 0;
  for (; used < touched_.size(); ++used) {
    const uint64_t id = touched_[used];
    AckEntry e{.message_id = id, .complete = false, .received = {}};
    if (WasDelivered(id)) {
      e.complete = true;
    } else if (const auto* map = reassembler_.Received(id)) {
      e.received = *map;
    } else if (auto f = forgotten_.find(id); f != forgotten_.end()) {
      e.received.assign(f->second, false);  // None kept: the sender sends them all again.
      forgotten_.erase(f);
    } else {
      continue;  // Expired since: nothing to report.
    }
    const size_t eb = AckEntryBytes(e);
    if (!ack.entries.empty() && AckBytes(echo_poll_, hold_ms, ack.entries.size() + 1,
                                         entry_bytes + eb) > config_.packet_bytes) {
      break;
    }
    entry_bytes += eb;
    ack.entries.push_back(std::move(e));
  }
  for (size_t i = 0; i < used; ++i) touched_set_.erase(touched_[i]);
  touched_.erase(touched_.begin(), touched_.begin() + static_cast<std::ptrdiff_t>(used));
  if (touched_.empty()) {
    ack_due_.reset();
    echo_poll_ = 0;
  } else {
    ack.more = true;  // The rest goes in the next ACK, due at once.
  }
  ++stats_.acks_sent;
  return EncodePacket(ack);
}

std::vector<DeliveredMessage> ArqReceiver::TakeDelivered() { return std::exchange(delivered_, {}); }

void ArqReceiver::Forget(const DeliveredMessage& message) {
  if (!delivered_set_.erase(message.id)) return;
  if (auto it = std::find(delivered_order_.begin(), delivered_order_.end(), message.id);
      it != delivered_order_.end()) {
    delivered_order_.erase(it);
  }
  reassembler_.ForgetCompleted(message.id);
  if (message.fragment_count > 0) forgotten_[message.id] = message.fragment_count;
  Touch(message.id);
}

}  // namespace fls::link
