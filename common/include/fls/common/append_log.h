// An append-only file of records, each one frame of common/framing (magic, length, CRC-32C), for
// state that must survive a crash: fls-topside keeps every message it received in one, and
// replays it at start to rebuild its global mosaic, detections and track.
//
// Every Append is one write(2) followed by fdatasync(2), so a record that Append reported
// written survives a crash of the process and a power loss. A crash in the middle of a write
// leaves a torn tail: Open keeps every whole record before it, cuts the rest off (saying
// where, in replay_note()) and appends after the good ones. A new file's directory is synced,
// so its name survives a power loss too. Not thread-safe.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>

#include "fls/common/status.h"

namespace fls {

struct AppendLogOptions {
  size_t max_record_bytes = 16u << 20;
  // Only a torn last record is cut off: a damaged record (bad magic, length or CRC), or one
  // `on_record` refuses, is Corruption naming the file, the record's index and byte offset, for
  // a log whose every record matters (a damage there is not a crash's doing).
  bool strict = false;
  // Holds an exclusive flock(2) on the file while open; Unavailable if another process holds
  // it. The kernel drops it with the process, however it ends.
  bool lock = false;
};

class AppendLog {
 public:
  // Opens `path` for appending, creating it (and not its directory) if missing, after handing
  // each good record to `on_record` in order. IoError naming the file if it cannot be read or
  // written.
  static Result<std::unique_ptr<AppendLog>> Open(
      const std::string& path, const std::function<void(std::span<const uint8_t>)>& on_record,
      size_t max_record_bytes = 16u << 20);
  // As above, with `options`; `on_record` may refuse a record with an error, which ends Open
  // with it (with options.strict, as Corruption naming the record and its offset).
  static Result<std::unique_ptr<AppendLog>> Open(
      const std::string& path, const std::function<Status(std::span<const uint8_t>)>& on_record,
      const AppendLogOptions& options);
  ~AppendLog();
  AppendLog(const AppendLog&) = delete;
  AppendLog& operator=(const AppendLog&) = delete;

  // Appends one record, durably. IoError (with the file's name) if the write or the sync fails;
  // the file then ends at the last good record.
  Status Append(std::span<const uint8_t> record);

  uint64_t records() const { return records_; }
  uint64_t bytes() const { return bytes_; }
  // What Open found wrong at the end of the file, for the log; "" when it was clean.
  const std::string& replay_note() const { return replay_note_; }
  const std::string& path() const { return path_; }

 private:
  AppendLog(int fd, std::string path) : fd_(fd), path_(std::move(path)) {}
  int fd_;
  std::string path_;
  uint64_t records_ = 0;
  uint64_t bytes_ = 0;
  std::string replay_note_;
};

}  // namespace fls
