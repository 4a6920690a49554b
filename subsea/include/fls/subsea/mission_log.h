// The vehicle's mission log (STATE_DIR/mission.log): every input that changed the vehicle, in
// order, with a digest of each message it handed to the link for it, so that a restarted
// fls-subsea rebuilds the vehicle the killed one was by running the same inputs again
// (ResumableVehicle, docs/mission.md "Restarts").
//
// File: an AppendLog (common/append_log.h), strict and locked: records, each one frame of
// common/framing (magic, length, CRC-32C of header and body), written with one write(2) and made
// durable with fdatasync(2) before the call returns. Bodies, little-endian:
//   header (1): u32 version (1), u32 n, n bytes: the mission's config (MissionConfigOf),
//               serialized; always the first record
//   step   (2): u8 kind (1 ping, 2 message, 3 status), u64 pings, f64 now_s,
//               u8 has_set_backlog, u64 set_backlog_bytes, u64 status_backlog_bytes,
//               u32 status_backlog_messages, u32 n, n bytes of message,
//               u32 k, k x (u32 bytes, u64 FNV-1a) of the messages handed to the link
//   handed (3): empty: the step before it had every message handed to the link
// A kill can only cut the last record short (each is one write): Open drops such a torn tail.
// A damaged record anywhere, or one that does not decode, is Corruption naming the file, the
// record and its byte offset: the vehicle's progress cannot be trusted then, and guessing would
// send messages twice or never.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fls/common/append_log.h"
#include "fls/common/status.h"
#include "fls/proto/config.pb.h"

namespace fls::subsea {

// A message's size and FNV-1a 64-bit hash: enough to tell that a replay made the same bytes.
struct MessageDigest {
  uint32_t bytes = 0;
  uint64_t fnv1a = 0;
  bool operator==(const MessageDigest&) const = default;
};
MessageDigest DigestOf(std::span<const uint8_t> message);

// One thing the vehicle was asked to do.
struct MissionStep {
  enum class Kind : uint8_t {
    kPing = 1,     // The next ping on the schedule.
    kMessage = 2,  // An Envelope from the link (Vehicle::HandleMessage).
    kStatus = 3,   // A VehicleStatus made (Vehicle::MakeStatus).
  };
  Kind kind = Kind::kPing;
  uint64_t pings = 0;  // kPing: this ping's index (0-based); else the pings made before the step.
  double now_s = 0.0;  // The mission time the vehicle was given.
  // kPing: the link's own measure of its queue, set first (Vehicle::SetLinkBacklog).
  std::optional<uint64_t> set_backlog_bytes;
  uint64_t status_backlog_bytes = 0;  // kStatus: as MakeStatus's arguments.
  uint32_t status_backlog_messages = 0;
  std::vector<uint8_t> message;        // kMessage: the envelope's bytes.
  std::vector<MessageDigest> outputs;  // What the vehicle made for the link, in order.
  bool operator==(const MissionStep&) const = default;
};

struct MissionRecord {
  enum class Type : uint8_t { kHeader = 1, kStep = 2, kHanded = 3 };
  Type type = Type::kStep;
  std::string mission;  // kHeader: MissionConfigOf(config), serialized.
  MissionStep step;     // kStep.
};

// A record's body. Pure.
std::vector<uint8_t> EncodeMissionRecord(const MissionRecord& record);
// The record in `body`, or Corruption saying what is wrong at which byte of the body. Pure and
// safe on any input.
Result<MissionRecord> DecodeMissionRecord(std::span<const uint8_t> body);

// What of a config decides the mission's course and output: everything but where the link is,
// the warp, the files written at exit, the state directory, the status interval (statuses are
// logged as inputs) and the mosaic's memory budget and spill directory.
config::SubseaConfig MissionConfigOf(const config::SubseaConfig& config);

// The log file. Not thread-safe; one owner.
class MissionLog {
 public:
  // Opens `path` (creating it if missing), locks it for this process, and reads every record.
  // Unavailable if another process holds it; IoError if it cannot be opened or read; Corruption
  // (naming the file, the record's index and byte offset) for a damaged record, one that does not
  // decode, no header first, or a second header. A torn last record is cut off (replay_note() says
  // so).
  static Result<std::unique_ptr<MissionLog>> Open(const std::string& path);
  ~MissionLog();
  MissionLog(const MissionLog&) = delete;
  MissionLog& operator=(const MissionLog&) = delete;

  const std::string& path() const { return path_; }
  // The header's mission config (serialized), nullopt in a new log.
  const std::optional<std::string>& mission() const { return mission_; }
  // The steps read at Open, in order.
  const std::vector<MissionStep>& steps() const { return steps_; }
  // Steps in the log: those read at Open and those appended since.
  uint64_t step_count() const { return step_count_; }
  // Whether a handed record follows the last step read (true when there is none).
  bool last_step_handed() const { return last_step_handed_; }
  // Frees the steps read at Open, once they have been replayed.
  void ReleaseSteps() { steps_ = {}; }

  // Each appends one record durably (write(2), then fdatasync(2)); IoError naming the file if
  // either fails (the file then ends at the last good record). The header goes first, once.
  Status AppendHeader(const std::string& mission);
  Status AppendStep(const MissionStep& step);
  Status AppendHanded();

  uint64_t bytes() const { return file_->bytes(); }
  uint64_t records() const { return file_->records(); }
  // What Open found at the end of the file ("" when it was clean).
  const std::string& replay_note() const { return file_->replay_note(); }

 private:
  explicit MissionLog(std::string path) : path_(std::move(path)) {}
  Status Append(const MissionRecord& record);

  std::string path_;
  std::unique_ptr<AppendLog> file_;  // The records' framing, durability and lock.
  std::optional<std::string> mission_;
  std::vector<MissionStep> steps_;
  uint64_t step_count_ = 0;
  bool last_step_handed_ = true;
};

}  // namespace fls::subsea
