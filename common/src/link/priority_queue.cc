#include "fls/common/link/priority_queue.h"

#include <algorithm>
#include <cassert>
#include <string>

namespace fls::link {

std::string_view MessageClassName(MessageClass message_class) {
  switch (message_class) {
    case MessageClass::kCommand:
      return "command";
    case MessageClass::kAck:
      return "ack";
    case MessageClass::kDetection:
      return "detection";
    case MessageClass::kStatus:
      return "status";
    case MessageClass::kPartialMosaic:
      return "partial_mosaic";
    case MessageClass::kDetailMosaic:
      return "detail_mosaic";
  }
  return "unknown";
}

int ClassRank(MessageClass message_class) {
  switch (message_class) {
    case MessageClass::kCommand:
      return 0;
    case MessageClass::kAck:
      return 1;
    case MessageClass::kDetection:
    case MessageClass::kStatus:
      return 2;
    case MessageClass::kPartialMosaic:
      return 3;
    case MessageClass::kDetailMosaic:
      return 4;
  }
  return 5;
}

std::array<ClassPolicy, kMessageClassCount> DefaultClassPolicies() {
  return {{
      {.value = 10.0, .ttl_s = 600.0},  // command
      {.value = 8.0, .ttl_s = 600.0},   // ack
      {.value = 5.0, .ttl_s = 3600.0},  // detection
      {.value = 3.0, .ttl_s = 60.0},    // status
      {.value = 2.0, .ttl_s = 1800.0},  // partial_mosaic
      {.value = 1.0, .ttl_s = 3600.0},  // detail_mosaic
  }};
}

namespace {
size_t Index(MessageClass message_class) { return static_cast<size_t>(message_class); }
}  // namespace

OutgoingQueue::OutgoingQueue(std::array<ClassPolicy, kMessageClassCount> policies)
    : policies_(policies) {
  for (const ClassPolicy& p : policies_) {
    assert(p.value > 0.0 && p.ttl_s > 0.0 && "class policies need value > 0 and ttl_s > 0");
    (void)p;
  }
}

Status OutgoingQueue::Push(Seconds now, OutgoingMessage message) {
  return Insert(now, std::move(message), Seconds(0.0));
}

Status OutgoingQueue::Restore(Seconds now, OutgoingMessage message, Seconds age) {
  return Insert(now, std::move(message), std::max(age, Seconds(0.0)));
}

Status OutgoingQueue::Insert(Seconds now, OutgoingMessage message, Seconds age) {
  const std::string what = "outgoing message " + std::to_string(message.id) + " (" +
                           std::string(MessageClassName(message.message_class)) + ")";
  if (Index(message.message_class) >= kMessageClassCount) {
    return Status::InvalidArgument(what + ": unknown message class");
  }
  if (message.bytes.empty()) return Status::InvalidArgument(what + ": no bytes to send");
  if (message.ttl_s && !(*message.ttl_s > 0.0)) {
    return Status::InvalidArgument(what + ": ttl_s must be > 0, got " +
                                   std::to_string(*message.ttl_s));
  }
  for (const Entry& e : entries_) {
    if (e.message.id == message.id) {
      return Status::InvalidArgument(what + ": id already queued; ids must be unique per sender");
    }
  }
  Entry entry;
  entry.ttl_s = message.ttl_s.value_or(policies_[Index(message.message_class)].ttl_s);
  entry.pushed_at = now - age;
  entry.sequence = next_sequence_++;
  entry.message = std::move(message);
  entries_.push_back(std::move(entry));
  return Status::Ok();
}

bool OutgoingQueue::Expired(const Entry& entry, Seconds now) const {
  return (now - entry.pushed_at).count() >= entry.ttl_s;
}

double OutgoingQueue::PriorityOf(const Entry& entry, Seconds now) const {
  return ClassPriority(policies_[Index(entry.message.message_class)].value,
                       (now - entry.pushed_at).count(), entry.ttl_s);
}

std::optional<size_t> OutgoingQueue::Best(Seconds now) const {
  std::optional<size_t> best;
  int best_rank = 0;
  double best_priority = 0.0;
  for (size_t i = 0; i < entries_.size(); ++i) {
    const Entry& e = entries_[i];
    if (Expired(e, now)) continue;
    const int rank = ClassRank(e.message.message_class);
    const double priority = PriorityOf(e, now);
    // entries_ is in push order, so a strict comparison keeps the earlier push on a tie.
    if (!best || rank < best_rank || (rank == best_rank && priority > best_priority)) {
      best = i;
      best_rank = rank;
      best_priority = priority;
    }
  }
  return best;
}

std::optional<uint64_t> OutgoingQueue::Peek(Seconds now) const {
  const std::optional<size_t> best = Best(now);
  if (!best) return std::nullopt;
  return entries_[*best].message.id;
}

void OutgoingQueue::DropExpired(Seconds now) {
  auto it = std::remove_if(entries_.begin(), entries_.end(), [&](const Entry& e) {
    if (!Expired(e, now)) return false;
    expired_.push_back({.id = e.message.id,
                        .message_class = e.message.message_class,
                        .total_bytes = e.message.bytes.size(),
                        .sent_bytes = e.sent_bytes,
                        .age_s = (now - e.pushed_at).count()});
    return true;
  });
  entries_.erase(it, entries_.end());
}

std::optional<OutgoingMessage> OutgoingQueue::Pop(Seconds now) {
  DropExpired(now);
  const std::optional<size_t> best = Best(now);
  if (!best) return std::nullopt;
  OutgoingMessage message = std::move(entries_[*best].message);
  entries_.erase(entries_.begin() + static_cast<std::ptrdiff_t>(*best));
  return message;
}

std::optional<Chunk> OutgoingQueue::NextChunk(Seconds now, size_t max_bytes) {
  assert(max_bytes > 0 && "a chunk needs room for at least one byte");
  DropExpired(now);
  const std::optional<size_t> best = Best(now);
  if (!best) return std::nullopt;
  Entry& e = entries_[*best];
  const size_t total = e.message.bytes.size();
  assert(e.sent_bytes < total);  // A fully handed-out message has left the queue.
  const size_t n = std::min(max_bytes, total - e.sent_bytes);
  const auto from = e.message.bytes.begin() + static_cast<std::ptrdiff_t>(e.sent_bytes);
  Chunk chunk{.id = e.message.id,
              .message_class = e.message.message_class,
              .offset = e.sent_bytes,
              .total_bytes = total,
              .bytes = std::vector<uint8_t>(from, from + static_cast<std::ptrdiff_t>(n))};
  e.sent_bytes += n;
  if (e.sent_bytes == total) entries_.erase(entries_.begin() + static_cast<std::ptrdiff_t>(*best));
  return chunk;
}

bool OutgoingQueue::Remove(uint64_t id) {
  auto it = std::find_if(entries_.begin(), entries_.end(),
                         [&](const Entry& e) { return e.message.id == id; });
  if (it == entries_.end()) return false;
  entries_.erase(it);
  return true;
}

std::vector<ExpiredMessage> OutgoingQueue::TakeExpired(Seconds now) {
  DropExpired(now);
  std::vector<ExpiredMessage> out;
  out.swap(expired_);
  return out;
}

Backlog OutgoingQueue::ClassBacklog(MessageClass message_class) const {
  Backlog b;
  for (const Entry& e : entries_) {
    if (e.message.message_class != message_class) continue;
    ++b.messages;
    b.bytes += e.message.bytes.size();
    b.unsent_bytes += e.message.bytes.size() - e.sent_bytes;
  }
  return b;
}

Backlog OutgoingQueue::TotalBacklog() const {
  Backlog b;
  for (const Entry& e : entries_) {
    ++b.messages;
    b.bytes += e.message.bytes.size();
    b.unsent_bytes += e.message.bytes.size() - e.sent_bytes;
  }
  return b;
}

std::optional<double> OutgoingQueue::Priority(Seconds now, uint64_t id) const {
  for (const Entry& e : entries_) {
    if (e.message.id == id) return PriorityOf(e, now);
  }
  return std::nullopt;
}

}  // namespace fls::link
