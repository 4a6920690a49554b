#include "fls/common/append_log.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "fls/common/files.h"
#include "fls/common/framing.h"

namespace fls {

namespace {
std::string Errno() { return std::strerror(errno); }
}  // namespace

Result<std::unique_ptr<AppendLog>> AppendLog::Open(
    const std::string& path, const std::function<void(std::span<const uint8_t>)>& on_record,
    size_t max_record_bytes) {
  AppendLogOptions options;
  options.max_record_bytes = max_record_bytes;
  return Open(
      path,
      [&](std::span<const uint8_t> record) {
        on_record(record);
        return Status::Ok();
      },
      options);
}

Result<std::unique_ptr<AppendLog>> AppendLog::Open(
    const std::string& path, const std::function<Status(std::span<const uint8_t>)>& on_record,
    const AppendLogOptions& options) {
  const bool existed = ::access(path.c_str(), F_OK) == 0;
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0) return Status::IoError(path + ": cannot open: " + Errno());
  auto log = std::unique_ptr<AppendLog>(new AppendLog(fd, path));
  if (options.lock && ::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    return errno == EWOULDBLOCK ? Status::Unavailable(path + ": in use by another process")
                                : Status::IoError(path + ": cannot lock: " + Errno());
  }
  // The new file's name must survive a power loss too.
  if (!existed) SyncParentDirectory(path);
  auto bytes = ReadFileBytes(path);
  if (!bytes.ok()) return bytes.status();
  const std::span<const uint8_t> all(*bytes);
  size_t good = 0;
  auto corrupt = [&](const std::string& what) {
    return Status::Corruption(path + ": record " + std::to_string(log->records_) + " at byte " +
                              std::to_string(good) + ": " + what);
  };
  while (good < all.size()) {
    const FrameDecode d = DecodeFrame(all.subspan(good), options.max_record_bytes);
    if (d.kind == FrameDecode::Kind::kNeedMore) {
      // A kill in the middle of the last write: that record was never reported written.
      log->replay_note_ = path + ": a torn last record at byte " + std::to_string(good) + " of " +
                          std::to_string(all.size()) + "; the " + std::to_string(log->records_) +
                          " records before it are kept, the rest cut";
      break;
    }
    if (d.kind == FrameDecode::Kind::kBad) {
      if (options.strict) return corrupt(d.error);
      log->replay_note_ = path + ": a bad record (" + d.error + ") at byte " +
                          std::to_string(good) + " of " + std::to_string(all.size()) + "; the " +
                          std::to_string(log->records_) +
                          " records before it are kept, the rest cut";
      break;
    }
    if (Status s = on_record(d.payload); !s.ok()) return corrupt(s.message());
    ++log->records_;
    good += d.consumed;
  }
  if (good < all.size() && ::ftruncate(fd, static_cast<off_t>(good)) != 0) {
    return Status::IoError(path + ": cannot cut the bad tail at byte " + std::to_string(good) +
                           ": " + Errno());
  }
  if (::lseek(fd, static_cast<off_t>(good), SEEK_SET) < 0) {
    return Status::IoError(path + ": cannot seek: " + Errno());
  }
  log->bytes_ = good;
  return log;
}

AppendLog::~AppendLog() { ::close(fd_); }

Status AppendLog::Append(std::span<const uint8_t> record) {
  const std::vector<uint8_t> frame = EncodeFrame(record);
  size_t done = 0;
  while (done < frame.size()) {
    const ssize_t n = ::write(fd_, frame.data() + done, frame.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = n < 0 ? Errno() : "nothing written";
      // Leave the file ending at the last good record.
      (void)::ftruncate(fd_, static_cast<off_t>(bytes_));
      (void)::lseek(fd_, static_cast<off_t>(bytes_), SEEK_SET);
      return Status::IoError(path_ + ": cannot append a record of " +
                             std::to_string(record.size()) + " bytes: " + why);
    }
    done += static_cast<size_t>(n);
  }
  if (::fdatasync(fd_) != 0) return Status::IoError(path_ + ": cannot sync: " + Errno());
  bytes_ += frame.size();
  ++records_;
  return Status::Ok();
}

}  // namespace fls
