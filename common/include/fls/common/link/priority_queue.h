// The outgoing queue of one end of the acoustic link (issue 6, item 7): which message goes next,
// a packet's worth at a time, so a command never waits behind more than one packet of a mosaic.
//
// Order. Classes first, by rank: commands > acks > detections and status > partial mosaics >
// detail mosaics (detections and status share a rank). Within a rank the priority of a message
// is goby3's rule, value × age / ttl, so it grows with age and a short-lived message climbs
// faster; ties go to the message pushed first. A message whose age reaches its TTL is dropped
// and reported by TakeExpired(), even if part of it was already sent.
//
// How the sender uses it. The transport asks for the next *packet's worth* only when the modem
// can take one more packet (one packet in flight, never a batch fetched ahead):
//
//   while (modem.ReadyForPacket()) {
//     auto chunk = queue.NextChunk(clock.Now(), packet_payload_bytes);
//     if (!chunk) break;
//     fragmenter.Send(*chunk);              // id, offset, total_bytes let the receiver reassemble
//     if (chunk->last()) arq.AwaitAck(chunk->id);
//   }
//   for (const ExpiredMessage& e : queue.TakeExpired(clock.Now())) journal.RecordExpired(...);
//
// Every NextChunk() chooses the best message afresh, so a command pushed while a mosaic is half
// sent goes out at the next chunk boundary and the mosaic resumes at its offset afterwards. A
// message leaves the queue when its last chunk is handed out; its acknowledgement, retries and
// durability are the ARQ's and the journal's (queue_journal.h), not the queue's.
//
// Cost: every call scans the queue (O(n)); n is the backlog of a 5 kbit/s link (hundreds).
// Not thread-safe: one owner (the link's strand) calls it.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include "fls/common/clock.h"
#include "fls/common/status.h"

namespace fls::link {

enum class MessageClass { kCommand, kAck, kDetection, kStatus, kPartialMosaic, kDetailMosaic };
inline constexpr size_t kMessageClassCount = 6;

// "command", "ack", "detection", "status", "partial_mosaic", "detail_mosaic".
std::string_view MessageClassName(MessageClass message_class);

// The rank of a class: 0 is sent first. Detections and status share rank 2.
int ClassRank(MessageClass message_class);

// Goby's priority of a message within its rank: value × age / ttl (an age below 0, a message
// restored from before a restart, counts as 0). The ARQ sender, the frame-mode transport and
// OutgoingQueue all order by it.
inline double ClassPriority(double value, double age_s, double ttl_s) {
  return value * (age_s > 0 ? age_s : 0.0) / ttl_s;
}

// Goby's per-class parameters: the priority's slope (value) and the time to live.
struct ClassPolicy {
  double value = 1.0;   // > 0; only compares messages of the same rank.
  double ttl_s = 60.0;  // > 0; the default TTL of the class's messages.
};

// The defaults, {value, ttl_s}:
//   command        {10,  600}  the vessel resends after command_retry_s; stale after 10 min
//   ack            { 8,  600}  an ack lives as long as the command it answers
//   detection      { 5, 3600}  a contact matters for the whole sortie
//   status         { 3,   60}  superseded by the next status; climbs fast, dies fast
//   partial_mosaic { 2, 1800}  ~45 s of link time each at 5,400 bps; useful for 30 min
//   detail_mosaic  { 1, 3600}  asked for by the operator, sent when nothing else waits
std::array<ClassPolicy, kMessageClassCount> DefaultClassPolicies();

struct OutgoingMessage {
  uint64_t id = 0;  // Unique per sender among queued messages (the envelope's message_id).
  MessageClass message_class = MessageClass::kStatus;
  std::vector<uint8_t> bytes;   // The whole encoded message; not empty.
  std::optional<double> ttl_s;  // Overrides the class's TTL when set (> 0).
};

// A packet's worth of one message: bytes [offset, offset + bytes.size()) of total_bytes.
struct Chunk {
  uint64_t id = 0;
  MessageClass message_class = MessageClass::kStatus;
  size_t offset = 0;
  size_t total_bytes = 0;
  std::vector<uint8_t> bytes;
  bool last() const { return offset + bytes.size() == total_bytes; }
};

// A message dropped because its age reached its TTL.
struct ExpiredMessage {
  uint64_t id = 0;
  MessageClass message_class = MessageClass::kStatus;
  size_t total_bytes = 0;
  size_t sent_bytes = 0;  // Handed out by NextChunk() before it expired (0: never started).
  double age_s = 0.0;
};

// What waits in one class: messages, their bytes, and the bytes not yet handed out.
struct Backlog {
  size_t messages = 0;
  size_t bytes = 0;
  size_t unsent_bytes = 0;
};

class OutgoingQueue {
 public:
  explicit OutgoingQueue(
      std::array<ClassPolicy, kMessageClassCount> policies = DefaultClassPolicies());

  // Queues `message` at mission time `now`. InvalidArgument (nothing queued) if its bytes are
  // empty, its ttl_s is not > 0, or its id is already queued.
  Status Push(Seconds now, OutgoingMessage message);
  // Re-queues a message replayed from the journal after a restart as if it had been waiting
  // `age` already (its remaining TTL is ttl − age). Same checks as Push().
  Status Restore(Seconds now, OutgoingMessage message, Seconds age);

  // The id of the message NextChunk() or Pop() would choose now, without changing anything
  // (messages already expired at `now` are skipped). nullopt when nothing is eligible.
  std::optional<uint64_t> Peek(Seconds now) const;
  // Removes and returns the best whole message (for a transport that sends whole messages);
  // any part already handed out by NextChunk() is included. Expired messages are dropped first.
  std::optional<OutgoingMessage> Pop(Seconds now);
  // The next at most `max_bytes` (> 0) of the best message, from where it was left. The message
  // leaves the queue with its last chunk. Expired messages are dropped first.
  std::optional<Chunk> NextChunk(Seconds now, size_t max_bytes);

  // Removes a queued message (e.g. cancelled); false if `id` is not queued.
  bool Remove(uint64_t id);

  // Drops messages expired at `now` and returns every message dropped so far, in the order
  // they were dropped; the list is then empty.
  std::vector<ExpiredMessage> TakeExpired(Seconds now);

  // Accounting of what is queued (expired messages not yet dropped included).
  Backlog ClassBacklog(MessageClass message_class) const;
  Backlog TotalBacklog() const;
  bool empty() const { return entries_.empty(); }
  size_t size() const { return entries_.size(); }

  // value × age / ttl of a queued message at `now` (the within-rank priority); nullopt if
  // `id` is not queued.
  std::optional<double> Priority(Seconds now, uint64_t id) const;

 private:
  struct Entry {
    OutgoingMessage message;
    double ttl_s = 0.0;      // Effective TTL.
    Seconds pushed_at{0.0};  // May be before the process's epoch (Restore).
    size_t sent_bytes = 0;   // Handed out by NextChunk(); < message.bytes.size().
    uint64_t sequence = 0;   // Push order, for ties.
  };

  Status Insert(Seconds now, OutgoingMessage message, Seconds age);
  void DropExpired(Seconds now);
  bool Expired(const Entry& entry, Seconds now) const;
  double PriorityOf(const Entry& entry, Seconds now) const;
  // Index into entries_ of the best eligible message, or nullopt.
  std::optional<size_t> Best(Seconds now) const;

  std::array<ClassPolicy, kMessageClassCount> policies_;
  std::vector<Entry> entries_;  // In push order.
  std::vector<ExpiredMessage> expired_;
  uint64_t next_sequence_ = 0;
};

}  // namespace fls::link
