#include "fls/common/link/key_store.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <vector>

namespace fls::link {
namespace {

std::string Errno() { return std::strerror(errno); }

std::string Octal(unsigned mode) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "%04o", mode & 07777);
  return buf;
}

}  // namespace

Result<LinkKey> ReadKeyFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
  if (fd < 0) {
    const int e = errno;
    const std::string why = "key file " + path + ": " + std::strerror(e);
    if (e == ELOOP) return Status::InvalidArgument(why + " (a symbolic link is refused)");
    return e == ENOENT ? Status::NotFound(why) : Status::IoError(why);
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const std::string why = Errno();
    ::close(fd);
    return Status::IoError("key file " + path + ": " + why);
  }
  auto refuse = [&](std::string why) {
    ::close(fd);
    return Status::InvalidArgument("key file " + path + " " + why);
  };
  if (!S_ISREG(st.st_mode)) return refuse("is not a regular file");
  if (st.st_uid != ::geteuid()) {
    return refuse("belongs to uid " + std::to_string(st.st_uid) + ", not to this user (uid " +
                  std::to_string(::geteuid()) + "): a key must be private to its user");
  }
  if ((st.st_mode & 077) != 0) {
    return refuse("has mode " + Octal(st.st_mode) +
                  ": group or others may read or write it; chmod 600 " + path);
  }
  std::vector<uint8_t> text(256);
  const ssize_t n = ::read(fd, text.data(), text.size());
  const std::string read_error = n < 0 ? Errno() : "";
  ::close(fd);
  if (n < 0) return Status::IoError("key file " + path + ": " + read_error);
  text.resize(static_cast<size_t>(n));
  Result<LinkKey> key = ParseKey(text);
  if (!key.ok()) return Status::InvalidArgument("key file " + path + ": " + key.status().message());
  return key;
}

Result<LinkKey> CreateKeyFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
  if (fd < 0) return Status::IoError("key file " + path + ": " + Errno());
  const LinkKey key = GenerateKey();
  const std::string text = FormatKey(key);
  const bool ok = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size()) &&
                  ::fsync(fd) == 0;
  const std::string why = ok ? "" : Errno();
  ::close(fd);
  if (!ok) {
    ::unlink(path.c_str());
    return Status::IoError("key file " + path + ": " + why);
  }
  return key;
}

Result<std::unique_ptr<SealStateFile>> SealStateFile::Open(const std::string& path, bool sync) {
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0) return Status::IoError("seal state " + path + ": " + Errno());
  auto f = std::unique_ptr<SealStateFile>(new SealStateFile(path, fd, sync));
  std::array<uint8_t, 2 * kSealStateBytes> bytes{};
  const ssize_t n = ::pread(fd, bytes.data(), bytes.size(), 0);
  if (n < 0) return Status::IoError("seal state " + path + ": " + Errno());
  if (n == 0) return f;
  std::optional<SealStateRecord> best;
  for (size_t slot = 0; slot < 2; ++slot) {
    if (static_cast<size_t>(n) < (slot + 1) * kSealStateBytes) break;
    Result<SealStateRecord> r =
        DecodeSealState(std::span(bytes.data() + slot * kSealStateBytes, kSealStateBytes));
    if (r.ok() && (!best || r->sequence > best->sequence)) best = *r;
  }
  if (!best) {
    return Status::Corruption(
        "seal state " + path +
        " has no valid record: the counters cannot be trusted, so the link's nonces could "
        "repeat; generate a new key for this vehicle and remove the file (docs/security.md)");
  }
  f->sequence_ = best->sequence;
  f->initial_ = best->state;
  return f;
}

SealStateFile::~SealStateFile() { ::close(fd_); }

Status SealStateFile::Write(const SealState& state) {
  const uint64_t sequence = sequence_ + 1;
  const std::array<uint8_t, kSealStateBytes> record = EncodeSealState(sequence, state);
  const off_t at = static_cast<off_t>((sequence % 2) * kSealStateBytes);
  if (::pwrite(fd_, record.data(), record.size(), at) != static_cast<ssize_t>(record.size())) {
    return Status::IoError("seal state " + path_ + ": " + Errno());
  }
  if (sync_ && ::fdatasync(fd_) != 0)
    return Status::IoError("seal state " + path_ + ": " + Errno());
  sequence_ = sequence;
  return Status::Ok();
}

}  // namespace fls::link
