#include "fls/common/link/transport.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <system_error>
#include <utility>

namespace fls::link {

int ArqRank(MessageClass c) {
  switch (c) {
    case MessageClass::kCommand:
      return kRankCommand;
    case MessageClass::kAck:
      return kRankAck;
    case MessageClass::kDetection:
    case MessageClass::kStatus:
      return kRankStatus;
    case MessageClass::kPartialMosaic:
      return kRankPartialMosaic;
    case MessageClass::kDetailMosaic:
      return kRankDetailMosaic;
  }
  return kRankDetailMosaic;
}

namespace {

const ClassPolicy& PolicyOf(const TransportOptions& o, MessageClass c) {
  return o.policies[static_cast<size_t>(c)];
}

}  // namespace

Transport::Transport(TransportOptions options) : options_(std::move(options)) {}
Transport::~Transport() = default;

Result<std::unique_ptr<Transport>> Transport::Open(TransportOptions options, Seconds now) {
  for (size_t i = 0; i < kMessageClassCount; ++i) {
    const ClassPolicy& p = options.policies[i];
    if (!(p.value > 0) || !(p.ttl_s > 0)) {
      return Status::InvalidArgument("transport: the " +
                                     std::string(MessageClassName(static_cast<MessageClass>(i))) +
                                     " class needs value > 0 and ttl_s > 0");
    }
  }
  if (options.max_messages < 1) return Status::InvalidArgument("transport: max_messages >= 1");
  auto t = std::unique_ptr<Transport>(new Transport(std::move(options)));
  // Ids start at the wall clock's milliseconds, so that they still increase when a sender lost
  // its journal (or never had one) while the far end remembers its ids; the journal keeps them
  // increasing should the clock step back.
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                      std::chrono::system_clock::now().time_since_epoch())
                      .count();
  t->next_id_ = static_cast<uint64_t>(std::max<int64_t>(1, ms));
  const std::string& dir = t->options_.state_dir;
  if (!dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) return Status::IoError("state directory " + dir + ": " + ec.message());
  }
  if (t->options_.key) {
    SealState initial;
    Sealer::Persist persist;
    if (!dir.empty()) {
      auto file = SealStateFile::Open(dir + "/seal.state",
                                      t->options_.journal.fsync != FsyncPolicy::kNever);
      if (!file.ok()) return file.status();
      t->seal_file_ = std::move(file).value();
      initial = t->seal_file_->initial();
      persist = [f = t->seal_file_.get()](const SealState& s) { return f->Write(s); };
    }
    auto sealer = Sealer::Create(
        *t->options_.key,
        Sealer::Options{.self = t->options_.role, .tag_bytes = t->options_.tag_bytes}, initial,
        std::move(persist));
    if (!sealer.ok()) return sealer.status();
    t->sealer_ = std::move(sealer).value();
  }
  if (dir.empty()) return t;
  auto journal = QueueJournal::Open(dir + "/outgoing.journal", t->options_.journal);
  if (!journal.ok()) return journal.status();
  t->journal_ = std::move(journal).value();
  auto received = ReceivedIds::Open(dir + "/received.ids",
                                    ReceivedIdsOptions{.window = t->options_.received_ids_window,
                                                       .journal = t->options_.journal});
  if (!received.ok()) return received.status();
  t->received_ = std::move(received).value();

  const QueueReplay& replay = t->journal_->replay();
  if (replay.tail.kind != ReplayTail::Kind::kClean) t->replay_note_ = replay.tail.message;
  if (t->received_->replay_tail().kind != ReplayTail::Kind::kClean) {
    if (!t->replay_note_.empty()) t->replay_note_ += "; ";
    t->replay_note_ += t->received_->replay_tail().message;
  }
  t->journal_offset_s_ = replay.last_at_s - now.count();
  t->next_id_ = std::max(t->next_id_, replay.max_id + 1);
  for (const JournaledMessage& j : t->journal_->Pending()) {
    const MessageClass c = j.message.message_class;
    const double ttl_s = j.message.ttl_s.value_or(PolicyOf(t->options_, c).ttl_s);
    Pending p{.message_class = c,
              .bytes = j.message.bytes,
              .queued_at = Seconds(j.pushed_at_s - t->journal_offset_s_),
              .ttl_s = ttl_s,
              .order = t->next_order_++};
    t->pending_bytes_ += p.bytes.size();
    t->pending_.emplace(j.message.id, std::move(p));
    ++t->stats_.messages_restored;
  }
  t->ExpireWithoutArq(now);
  return t;
}

Result<uint64_t> Transport::Send(Seconds now, MessageClass message_class,
                                 std::vector<uint8_t> bytes, std::optional<double> ttl_s) {
  if (bytes.empty()) return Status::InvalidArgument("transport: an empty message");
  const double ttl = ttl_s.value_or(PolicyOf(options_, message_class).ttl_s);
  if (!(ttl > 0) || !std::isfinite(ttl)) {
    return Status::InvalidArgument("transport: ttl_s must be > 0 (got " + std::to_string(ttl) +
                                   ")");
  }
  if (pending_.size() >= options_.max_messages) {
    return Status::Unavailable("transport: " + std::to_string(pending_.size()) +
                               " messages pending (max_messages)");
  }
  const uint64_t id = next_id_;
  if (sender_ != nullptr) {
    // Refuse what the modem cannot carry before anything is journaled.
    if (bytes.size() >
        static_cast<size_t>(MaxFragmentCount(arq_packet_bytes_)) * arq_packet_bytes_) {
      return Status::InvalidArgument("transport: " + std::to_string(bytes.size()) +
                                     "-byte message is too large for " +
                                     std::to_string(packet_bytes_) + "-byte modem packets");
    }
  }
  if (journal_) {
    OutgoingMessage record{.id = id, .message_class = message_class, .bytes = bytes, .ttl_s = ttl};
    if (Status s = journal_->RecordPush(JournalTime(now), record); !s.ok()) {
      // A full or failing disk: the message still goes, from memory (a restart before it is
      // confirmed would lose it); the caller is told through the counters and last_error.
      ++stats_.journal_errors;
      ++stats_.messages_not_persisted;
      last_journal_error_ = s.message();
    }
  }
  ++next_id_;
  Pending p{.message_class = message_class,
            .bytes = std::move(bytes),
            .queued_at = now,
            .ttl_s = ttl,
            .order = next_order_++};
  pending_bytes_ += p.bytes.size();
  auto [it, inserted] = pending_.emplace(id, std::move(p));
  (void)inserted;
  ++stats_.messages_queued;
  if (sender_ != nullptr) {
    if (Status s = HandToArq(now, id, it->second); !s.ok()) {
      Finish(now, id, TransportEvent::Kind::kExpired);
      return s;
    }
  }
  return id;
}

Status Transport::HandToArq(Seconds now, uint64_t id, const Pending& p) {
  const double remaining_s = p.ttl_s - (now - p.queued_at).count();
  if (!(remaining_s > 0)) return Status::Unavailable("transport: its TTL has passed");
  return sender_->Send(now, id, p.bytes, remaining_s, ArqRank(p.message_class),
                       PolicyOf(options_, p.message_class).value);
}

ArqSenderConfig Transport::SenderConfigFor(size_t arq_bytes) const {
  return ArqSenderConfig{.packet_bytes = arq_bytes,
                         .batch_packets = options_.batch_packets,
                         .initial_rto_s = 30.0,
                         .min_rto_s = 4.0,
                         .max_rto_s = 600.0,
                         .clock_granularity_s = 0.1,
                         .max_backoff = 4.0,
                         .max_messages = options_.max_messages,
                         .fec_group = options_.fec_group,
                         .fec_min_rank = kRankPartialMosaic};
}

ArqReceiverConfig Transport::ReceiverConfigFor(size_t arq_bytes) const {
  return ArqReceiverConfig{.packet_bytes = arq_bytes,
                           .ack_delay_s = options_.ack_delay_s,
                           .dedup_window = options_.received_ids_window,
                           .reassembly = ReassemblerConfig{}};
}

size_t Transport::min_packet_bytes() const {
  const size_t overhead = sealer_ ? sealer_->overhead_bytes() : 0;
  // The ARQ's own floor is a few tens of bytes (one ACK entry, one fragment header).
  for (size_t arq_bytes = 1; arq_bytes < 1024; ++arq_bytes) {
    if (ValidateArqSenderConfig(SenderConfigFor(arq_bytes)).ok() &&
        ValidateArqReceiverConfig(ReceiverConfigFor(arq_bytes)).ok()) {
      return arq_bytes + overhead;
    }
  }
  return 1024 + overhead;
}

Status Transport::SetModem(Seconds now, size_t packet_bytes) {
  if (packet_bytes == 0) {  // Frame mode.
    sender_.reset();
    receiver_.reset();
    packet_bytes_ = 0;
    arq_packet_bytes_ = 0;
    return Status::Ok();
  }
  if (sender_ != nullptr && packet_bytes == packet_bytes_) return Status::Ok();
  const size_t overhead = sealer_ ? sealer_->overhead_bytes() : 0;
  const std::string tag =
      sealer_ ? " with " + std::to_string(sealer_->tag_bytes()) + "-byte tags (link.tag_bytes)"
              : " (plaintext)";
  if (packet_bytes > kMaxModemPacketBytes) {
    return Status::InvalidArgument("transport: " + std::to_string(packet_bytes) +
                                   "-byte modem packets are beyond any modem's (at most " +
                                   std::to_string(kMaxModemPacketBytes) + ")");
  }
  const size_t smallest = min_packet_bytes();
  if (packet_bytes < smallest) {
    return Status::InvalidArgument("transport: " + std::to_string(packet_bytes) +
                                   "-byte modem packets are too small for the ARQ" + tag +
                                   ": it needs at least " + std::to_string(smallest) + " bytes");
  }
  const size_t arq_bytes = packet_bytes - overhead;
  const ArqSenderConfig sc = SenderConfigFor(arq_bytes);
  const ArqReceiverConfig rc = ReceiverConfigFor(arq_bytes);
  if (Status s = ValidateArqSenderConfig(sc); !s.ok()) return s;
  if (Status s = ValidateArqReceiverConfig(rc); !s.ok()) return s;
  sender_ = std::make_unique<ArqSender>(sc);
  receiver_ = std::make_unique<ArqReceiver>(rc);
  packet_bytes_ = packet_bytes;
  arq_packet_bytes_ = arq_bytes;
  ack_turn_ = true;
  ExpireWithoutArq(now);
  std::vector<uint64_t> refused;
  for (const auto& [id, p] : pending_) {
    if (!HandToArq(now, id, p).ok()) refused.push_back(id);
  }
  for (uint64_t id : refused) Finish(now, id, TransportEvent::Kind::kExpired);
  return Status::Ok();
}

Status Transport::OnPacket(Seconds now, std::span<const uint8_t> bytes) {
  ++stats_.packets_in;
  if (sender_ == nullptr) {
    ++stats_.packets_refused;
    return Status::Unavailable("transport: a packet before the modem's hello");
  }
  std::vector<uint8_t> opened;
  if (sealer_) {
    Result<std::vector<uint8_t>> plain = sealer_->OpenPacket(bytes);
    if (!plain.ok()) {
      ++stats_.packets_refused;
      return plain.status();
    }
    opened = std::move(plain).value();
    bytes = opened;
  }
  // Routed by byte 0 alone; the ARQ side decodes and checks the whole packet once.
  const std::optional<PacketHeader> header = PeekPacketHeader(bytes);
  const bool ack = header && header->kind == PacketHeader::Kind::kAck;
  Status s = ack ? sender_->OnPacket(now, bytes) : receiver_->OnPacket(now, bytes);
  if (s.code() == Status::Code::kCorruption) ++stats_.packets_refused;
  if (ack) return s;
  for (DeliveredMessage& d : receiver_->TakeDelivered()) {
    // Recorded as received only once the application has kept it (Accepted).
    if (received_ && received_->Check(0, d.id) != ReceivedIds::Verdict::kNew) {
      ++stats_.messages_duplicate;
      continue;
    }
    ++stats_.messages_delivered;
    delivered_.push_back(std::move(d));
  }
  return s;
}

void Transport::Accepted(const DeliveredMessage& message) {
  if (!received_ || message.id == 0) return;
  if (Result<ReceivedIds::Verdict> v = received_->Accept(0, message.id); !v.ok()) {
    // The application has it; a restart may have it delivered again, which it drops by id.
    ++stats_.journal_errors;
    last_journal_error_ = v.status().message();
  }
}

void Transport::Refused(const DeliveredMessage& message) {
  ++stats_.messages_refused_by_receiver;
  if (receiver_ && message.id != 0) receiver_->Forget(message);
}

std::optional<std::vector<uint8_t>> Transport::NextPacket(Seconds now) {
  if (sender_ == nullptr) return std::nullopt;
  std::optional<std::vector<uint8_t>> p;
  if (ack_turn_) {
    p = receiver_->NextPacket(now);
    if (!p) p = sender_->NextPacket(now);
  } else {
    p = sender_->NextPacket(now);
    if (!p) p = receiver_->NextPacket(now);
  }
  if (!p) return p;
  ack_turn_ = !ack_turn_;
  if (sealer_) {
    // A packet that cannot be sealed (its counter not persisted) is not sent: the ARQ takes it
    // as lost and sends it again.
    Result<std::vector<uint8_t>> sealed = sealer_->SealPacket(*p);
    if (!sealed.ok()) return std::nullopt;
    p = std::move(sealed).value();
  }
  ++stats_.packets_out;
  return p;
}

Status Transport::OnFrame(Seconds now, std::vector<uint8_t> bytes) {
  if (sealer_) {
    Result<std::vector<uint8_t>> plain = sealer_->OpenMessage(bytes);
    if (!plain.ok()) {
      ++stats_.packets_refused;
      return plain.status();
    }
    bytes = std::move(plain).value();
  }
  ++stats_.messages_delivered;
  delivered_.push_back(DeliveredMessage{.id = 0, .at = now, .bytes = std::move(bytes)});
  return Status::Ok();
}

std::optional<Seconds> Transport::NextTimer(Seconds now) const {
  std::optional<Seconds> t;
  auto take = [&t](std::optional<Seconds> s) {
    if (s && (!t || *s < *t)) t = s;
  };
  if (sender_ != nullptr) {
    take(sender_->NextTimer(now));
    take(receiver_->NextTimer());
  } else {
    for (const auto& [id, p] : pending_) take(p.queued_at + Seconds(p.ttl_s));
  }
  return t;
}

std::vector<DeliveredMessage> Transport::TakeDelivered() {
  std::vector<DeliveredMessage> out = std::exchange(delivered_, {});
  for (const DeliveredMessage& d : out) Accepted(d);
  return out;
}

void Transport::Deliver(const std::function<bool(DeliveredMessage&)>& keep) {
  for (DeliveredMessage& d : std::exchange(delivered_, {})) {
    if (keep(d)) {
      Accepted(d);
    } else {
      Refused(d);
    }
  }
}

std::vector<TransportEvent> Transport::TakeEvents(Seconds now) {
  if (sender_ != nullptr) {
    for (const ArqEvent& e : sender_->TakeEvents()) {
      Finish(now, e.message_id,
             e.kind == ArqEvent::Kind::kConfirmed ? TransportEvent::Kind::kConfirmed
                                                  : TransportEvent::Kind::kExpired);
    }
  } else {
    ExpireWithoutArq(now);
  }
  return std::exchange(events_, {});
}

std::vector<std::vector<uint8_t>> Transport::TakeForFrames(Seconds now) {
  ExpireWithoutArq(now);
  std::vector<std::pair<uint64_t, Pending*>> order;
  for (auto& [id, p] : pending_) order.emplace_back(id, &p);
  auto key = [&](const Pending& p) {
    const double priority = ClassPriority(PolicyOf(options_, p.message_class).value,
                                          (now - p.queued_at).count(), p.ttl_s);
    return std::tuple(ArqRank(p.message_class), -priority, p.order);
  };
  std::sort(order.begin(), order.end(),
            [&](const auto& a, const auto& b) { return key(*a.second) < key(*b.second); });
  std::vector<std::vector<uint8_t>> out;
  out.reserve(order.size());
  size_t taken = 0;
  for (auto& [id, p] : order) {
    const size_t plain_bytes = p->bytes.size();
    std::vector<uint8_t> bytes;
    if (sealer_) {
      // One that cannot be sealed (its counter not persisted) stays pending, with those after it.
      Result<std::vector<uint8_t>> sealed = sealer_->SealMessage(p->bytes);
      if (!sealed.ok()) break;
      bytes = std::move(sealed).value();
    } else {
      bytes = std::move(p->bytes);
    }
    if (journal_ && !journal_->RecordDone(JournalTime(now), id).ok()) ++stats_.journal_errors;
    taken += plain_bytes;
    out.push_back(std::move(bytes));
    ++stats_.messages_framed;
  }
  for (size_t i = 0; i < out.size(); ++i) pending_.erase(order[i].first);
  pending_bytes_ -= taken;
  return out;
}

void Transport::Finish(Seconds now, uint64_t id, TransportEvent::Kind kind) {
  auto it = pending_.find(id);
  if (it == pending_.end()) return;
  const Pending& p = it->second;
  events_.push_back(TransportEvent{.kind = kind,
                                   .id = id,
                                   .message_class = p.message_class,
                                   .bytes = p.bytes.size(),
                                   .age_s = (now - p.queued_at).count(),
                                   .message = {}});
  if (kind == TransportEvent::Kind::kExpired) events_.back().message = p.bytes;
  if (journal_) {
    const Status s = kind == TransportEvent::Kind::kConfirmed
                         ? journal_->RecordDone(JournalTime(now), id)
                         : journal_->RecordExpired(JournalTime(now), id);
    if (!s.ok()) ++stats_.journal_errors;
  }
  if (kind == TransportEvent::Kind::kConfirmed) {
    ++stats_.messages_confirmed;
  } else {
    ++stats_.messages_expired;
  }
  pending_bytes_ -= p.bytes.size();
  pending_.erase(it);
}

void Transport::ExpireWithoutArq(Seconds now) {
  if (sender_ != nullptr) return;  // The ARQ expires its own.
  std::vector<uint64_t> expired;
  for (const auto& [id, p] : pending_) {
    if (p.queued_at + Seconds(p.ttl_s) <= now) expired.push_back(id);
  }
  for (uint64_t id : expired) Finish(now, id, TransportEvent::Kind::kExpired);
}

}  // namespace fls::link
