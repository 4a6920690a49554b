// The files behind the link's security (issue 8, item 1; docs/security.md): the pre-shared key
// of a vehicle, which must be private to its user, and the sealer's counters and replay window
// (SealState), which must survive restarts.
#pragma once

#include <memory>
#include <string>

#include "fls/common/link/seal.h"
#include "fls/common/status.h"

namespace fls::link {

// Reads a key file (64 hex digits, docs/security.md). Refuses, naming the file and saying
// why: one that is missing or unreadable (NotFound/IoError), not a regular file, owned by
// another user, readable or writable by group or others ("chmod 600 FILE"), or not a key
// (InvalidArgument).
Result<LinkKey> ReadKeyFile(const std::string& path);

// Writes a new random key to `path`, created with mode 0600; never over an existing file.
Result<LinkKey> CreateKeyFile(const std::string& path);

// The sealer's state on disk: two 64-byte slots written in turn (EncodeSealState), so a write
// torn by a crash leaves the other slot, and the newer valid slot wins at open.
class SealStateFile {
 public:
  // Opens `path`, creating it. A new or empty file starts from SealState{}. Corruption naming
  // the file if it has bytes but no valid slot: starting the counters again under the same key
  // would reuse nonces, so the daemon must not start (docs/security.md says what to do).
  static Result<std::unique_ptr<SealStateFile>> Open(const std::string& path, bool sync);
  ~SealStateFile();
  SealStateFile(const SealStateFile&) = delete;
  SealStateFile& operator=(const SealStateFile&) = delete;

  const SealState& initial() const { return initial_; }
  // Writes `state` to the older slot and, with sync, fdatasyncs it. IoError naming the file.
  Status Write(const SealState& state);
  const std::string& path() const { return path_; }

 private:
  SealStateFile(std::string path, int fd, bool sync)
      : path_(std::move(path)), fd_(fd), sync_(sync) {}
  std::string path_;
  int fd_;
  bool sync_;
  uint64_t sequence_ = 0;
  SealState initial_;
};

}  // namespace fls::link
