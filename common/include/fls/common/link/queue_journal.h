// Persistence of the link's queues (issue 6, item 8): the sender's outgoing queue as an
// append-only journal, so a restart loses nothing that was queued, and the receiver's recent
// message ids, so it deduplicates across restarts.
//
// File format (little-endian). An 8-byte header: magic "FLQJ", u16 version (1), u16 kind
// (1: outgoing queue, 2: received ids). Then records, each
//   u32 body length | u32 CRC-32C of (type byte + body) | u8 type | body
// with bodies
//   push     (1): u64 id, u8 class, f64 pushed_at_s, u8 has_ttl, f64 ttl_s, u32 n, n bytes
//   done     (2): u64 id, f64 at_s         the receiver acknowledged it (or it was cancelled)
//   expired  (3): u64 id, f64 at_s         its TTL ran out before it was delivered
//   received (4): u32 sender, u64 id       a message the receiver has taken
//   mark     (5): u64 max_id, f64 at_s     written first by compaction: the largest id ever
//                                          pushed and the last record's time, kept across it
// Replay stops at the first record that is incomplete (a torn tail: a crash mid-write) or
// whose checksum or body is wrong, keeps every record before it and reports its byte offset.
//
// Fsync policy (JournalOptions::fsync), default kEveryRecord. Every record reaches the kernel
// with one write(2) at once, so a crash of the process alone loses nothing under any policy;
// the policy decides what a power loss may take. kEveryRecord because records come at the
// link's pace (a few a second at 5,400 bps) while an fsync costs milliseconds, so the only
// policy that makes "nothing queued is lost" hold on power loss is also affordable.
// kEveryNRecords loses up to n − 1 records on power loss; kNever leaves it to the kernel's
// writeback (about 30 s on Linux). Compaction always fsyncs, whatever the policy.
//
// Compaction: when the file is past compact_above_bytes and more than twice what the live
// records need, the live records are written to `path.compact`, fsynced, renamed over `path`,
// and the directory is fsynced.
//
// Neither class is thread-safe: one owner calls it. Each owns its open file; not copyable.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "fls/common/clock.h"
#include "fls/common/link/priority_queue.h"
#include "fls/common/status.h"

namespace fls::link {
namespace internal {
class JournalFile;  // The append-only file both classes share (queue_journal.cc).
}  // namespace internal

enum class FsyncPolicy { kEveryRecord, kEveryNRecords, kNever };

struct JournalOptions {
  FsyncPolicy fsync = FsyncPolicy::kEveryRecord;  // See the file comment for why.
  size_t fsync_every_n = 16;                      // For kEveryNRecords (>= 1).
  uint64_t compact_above_bytes = 8u << 20;        // 8 MiB: a few hundred partial mosaics.
};

// How a replay ended.
struct ReplayTail {
  enum class Kind { kClean, kTorn, kCorrupt };
  Kind kind = Kind::kClean;
  uint64_t offset = 0;  // Where the bad or incomplete record starts (= the good bytes' end).
  std::string message;  // For a person: what was wrong, where, and what was done about it.
};

// A message the journal holds as pending: pushed, neither done nor expired.
struct JournaledMessage {
  OutgoingMessage message;
  double pushed_at_s = 0.0;  // In the time base of the process that pushed it.
};

struct QueueReplay {
  // Every message whose push the file still holds (all of them until a compaction), and what
  // became of it: for audits such as fls-bench soak's.
  struct History {
    MessageClass message_class = MessageClass::kStatus;
    bool done = false;
    bool expired = false;
  };
  std::map<uint64_t, History> history;
  std::vector<JournaledMessage> pending;  // In push order.
  size_t records = 0;                     // Good records read.
  size_t done = 0;
  size_t expired = 0;
  uint64_t max_id = 0;     // The largest id ever pushed: a restarted sender continues above.
  double last_at_s = 0.0;  // Time of the last good record (0 if none).
  ReplayTail tail;
};

// The sender's journal of queue operations.
class QueueJournal {
 public:
  // Reads the journal at `path` without changing it. A missing file is an empty replay;
  // NotFound/IoError if it cannot be read, Corruption if it is not an outgoing-queue journal.
  // A torn or corrupt record is not an error: replay stops there (see QueueReplay::tail).
  static Result<QueueReplay> Replay(const std::string& path);

  // Opens the journal at `path` for appending, creating it if missing. It is replayed first
  // (replay()); a torn or corrupt tail is cut off so that new records follow the good ones,
  // and a corrupt file is first copied to `path.corrupt` for inspection.
  static Result<std::unique_ptr<QueueJournal>> Open(const std::string& path,
                                                    JournalOptions options = {});
  ~QueueJournal();
  QueueJournal(const QueueJournal&) = delete;
  QueueJournal& operator=(const QueueJournal&) = delete;

  // What Open() found. Its pending messages are the ones to Restore() into the queue, e.g.
  // with age last_at_s − pushed_at_s (time while the process was down is not counted).
  const QueueReplay& replay() const { return replay_; }

  // Journals `message` as pushed at `now`. Call it before OutgoingQueue::Push() and push only
  // on success, so nothing is sent that a restart would not know of. InvalidArgument if `id`
  // is already pending; IoError (nothing recorded) if the write fails.
  Status RecordPush(Seconds now, const OutgoingMessage& message);
  // The receiver acknowledged `id`: it will not come back after a restart.
  Status RecordDone(Seconds now, uint64_t id);
  // `id` expired (OutgoingQueue::TakeExpired): it will not come back either.
  Status RecordExpired(Seconds now, uint64_t id);

  // The messages still pending, in push order.
  std::vector<JournaledMessage> Pending() const;
  size_t pending_count() const { return pending_.size(); }

  Status Sync();
  uint64_t file_bytes() const;
  size_t compactions() const;

 private:
  QueueJournal(std::unique_ptr<internal::JournalFile> file, QueueReplay replay);
  Status Append(uint8_t type, const std::vector<uint8_t>& body, double at_s);
  Status MaybeCompact();

  std::unique_ptr<internal::JournalFile> file_;
  QueueReplay replay_;
  std::map<uint64_t, JournaledMessage> pending_;  // By push order: the key is next_order_.
  std::map<uint64_t, uint64_t> order_of_id_;      // id -> key in pending_.
  uint64_t next_order_ = 0;
  uint64_t live_bytes_ = 0;  // What a compacted file would hold.
  uint64_t max_id_ = 0;
  double last_at_s_ = 0.0;
};

struct ReceivedIdsOptions {
  size_t window = 1024;  // Recent ids kept per sender (>= 1).
  JournalOptions journal;
};

// The receiver's memory of the message ids it has taken, per sender, kept on disk.
// Bounded: per sender the `window` largest ids. An id below a full window is "too old" and
// treated as already seen (as an IPsec replay window does): ids increase per sender, so such a
// message is a resend of something long delivered.
class ReceivedIds {
 public:
  enum class Verdict { kNew, kDuplicate, kTooOld };

  // Opens (creating if missing) the file at `path`; as QueueJournal::Open for a bad tail.
  static Result<std::unique_ptr<ReceivedIds>> Open(const std::string& path,
                                                   ReceivedIdsOptions options = {});
  ~ReceivedIds();
  ReceivedIds(const ReceivedIds&) = delete;
  ReceivedIds& operator=(const ReceivedIds&) = delete;

  // kNew: `id` was not seen from `sender`; it is recorded (on disk by the fsync policy) before
  // this returns. Call it when the message is taken, before acting on it; a message is then
  // acted on at most once across restarts (an ack lost in between makes the sender resend, and
  // the resend is a kDuplicate to answer with the latest ack).
  Result<Verdict> Accept(uint32_t sender, uint64_t id);
  // The same verdict without recording anything.
  Verdict Check(uint32_t sender, uint64_t id) const;

  const ReplayTail& replay_tail() const { return tail_; }
  uint64_t file_bytes() const;
  size_t compactions() const;

 private:
  ReceivedIds(std::unique_ptr<internal::JournalFile> file, ReceivedIdsOptions options);
  static void Insert(std::map<uint32_t, std::set<uint64_t>>& ids, size_t window, uint32_t sender,
                     uint64_t id);
  Status MaybeCompact();

  std::unique_ptr<internal::JournalFile> file_;
  ReplayTail tail_;
  ReceivedIdsOptions options_;
  std::map<uint32_t, std::set<uint64_t>> ids_;
};

}  // namespace fls::link
