#include "fls/common/link/queue_journal.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <bit>
#include <cassert>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <functional>
#include <utility>

#include "fls/common/crc32c.h"
#include "fls/common/files.h"

namespace fls::link {
namespace {

constexpr std::array<uint8_t, 4> kMagic = {'F', 'L', 'Q', 'J'};
constexpr uint16_t kVersion = 1;
constexpr uint16_t kKindQueue = 1;
constexpr uint16_t kKindReceivedIds = 2;
constexpr size_t kFileHeaderBytes = 8;
constexpr size_t kRecordHeaderBytes = 9;  // u32 length, u32 crc, u8 type.
constexpr uint32_t kMaxBodyBytes = 64u << 20;

constexpr uint8_t kPush = 1;
constexpr uint8_t kDone = 2;
constexpr uint8_t kExpired = 3;
constexpr uint8_t kReceived = 4;
constexpr uint8_t kMark = 5;

constexpr size_t kPushFixedBytes = 8 + 1 + 8 + 1 + 8 + 4;
constexpr size_t kReceivedBytes = 4 + 8;

std::string Errno() { return std::strerror(errno); }

// Little-endian encoding.
class Writer {
 public:
  void U8(uint8_t v) { out_.push_back(v); }
  void U16(uint16_t v) { Le(v, 2); }
  void U32(uint32_t v) { Le(v, 4); }
  void U64(uint64_t v) { Le(v, 8); }
  void F64(double v) { U64(std::bit_cast<uint64_t>(v)); }
  void Bytes(std::span<const uint8_t> b) { out_.insert(out_.end(), b.begin(), b.end()); }
  std::vector<uint8_t> Take() { return std::move(out_); }

 private:
  void Le(uint64_t v, int n) {
    for (int i = 0; i < n; ++i) out_.push_back(static_cast<uint8_t>(v >> (8 * i)));
  }
  std::vector<uint8_t> out_;
};

// Bounds-checked little-endian decoding: every getter returns false past the end.
class Reader {
 public:
  explicit Reader(std::span<const uint8_t> in) : in_(in) {}
  bool U8(uint8_t* v) {
    uint64_t x = 0;
    if (!Le(&x, 1)) return false;
    *v = static_cast<uint8_t>(x);
    return true;
  }
  bool U16(uint16_t* v) {
    uint64_t x = 0;
    if (!Le(&x, 2)) return false;
    *v = static_cast<uint16_t>(x);
    return true;
  }
  bool U32(uint32_t* v) {
    uint64_t x = 0;
    if (!Le(&x, 4)) return false;
    *v = static_cast<uint32_t>(x);
    return true;
  }
  bool U64(uint64_t* v) { return Le(v, 8); }
  bool F64(double* v) {
    uint64_t x = 0;
    if (!Le(&x, 8)) return false;
    *v = std::bit_cast<double>(x);
    return true;
  }
  bool Bytes(size_t n, std::vector<uint8_t>* out) {
    if (in_.size() - at_ < n) return false;
    out->assign(in_.begin() + static_cast<std::ptrdiff_t>(at_),
                in_.begin() + static_cast<std::ptrdiff_t>(at_ + n));
    at_ += n;
    return true;
  }
  bool done() const { return at_ == in_.size(); }

 private:
  bool Le(uint64_t* v, int n) {
    if (in_.size() - at_ < static_cast<size_t>(n)) return false;
    uint64_t x = 0;
    for (int i = 0; i < n; ++i) x |= static_cast<uint64_t>(in_[at_ + i]) << (8 * i);
    at_ += static_cast<size_t>(n);
    *v = x;
    return true;
  }
  std::span<const uint8_t> in_;
  size_t at_ = 0;
};

std::vector<uint8_t> FileHeader(uint16_t kind) {
  Writer w;
  w.Bytes(kMagic);
  w.U16(kVersion);
  w.U16(kind);
  return w.Take();
}

std::vector<uint8_t> EncodeRecord(uint8_t type, std::span<const uint8_t> body) {
  const uint32_t crc = Crc32c(body, Crc32c(std::span<const uint8_t>(&type, 1)));
  Writer w;
  w.U32(static_cast<uint32_t>(body.size()));
  w.U32(crc);
  w.U8(type);
  w.Bytes(body);
  return w.Take();
}

const char* KindName(uint16_t kind) {
  return kind == kKindQueue ? "outgoing-queue journal" : "received-ids journal";
}

// Walks the records of the journal at `path`, calling `on_record(type, body)` for each good one;
// a non-OK answer marks that record corrupt. A missing file sets *exists = false and is clean.
Result<ReplayTail> Scan(
    const std::string& path, uint16_t kind,
    const std::function<Status(uint8_t type, std::span<const uint8_t> body)>& on_record,
    bool* exists) {
  std::error_code ec;
  *exists = std::filesystem::exists(path, ec);
  ReplayTail tail;
  if (!*exists) return tail;
  Result<std::vector<uint8_t>> read = ReadFileBytes(path);
  if (!read.ok()) return read.status();
  const std::vector<uint8_t>& bytes = *read;
  const std::vector<uint8_t> header = FileHeader(kind);
  const size_t header_n = std::min(bytes.size(), kFileHeaderBytes);
  if (!std::equal(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(header_n),
                  header.begin())) {
    return Status::Corruption(path + ": not a version-1 " + KindName(kind) +
                              " (bad header at byte 0); move it away or point at another file");
  }
  if (bytes.size() < kFileHeaderBytes) {
    tail.kind = ReplayTail::Kind::kTorn;
    tail.offset = 0;
    tail.message = path + ": torn file header (" + std::to_string(bytes.size()) +
                   " bytes): the file was being created; starting empty";
    return tail;
  }
  size_t at = kFileHeaderBytes;
  while (at < bytes.size()) {
    const std::string where = path + ": record at byte " + std::to_string(at);
    Reader r{std::span<const uint8_t>(bytes).subspan(at)};
    uint32_t length = 0;
    uint32_t crc = 0;
    uint8_t type = 0;
    if (!r.U32(&length) || !r.U32(&crc) || !r.U8(&type) ||
        (length <= kMaxBodyBytes && bytes.size() - at - kRecordHeaderBytes < length)) {
      tail.kind = ReplayTail::Kind::kTorn;
      tail.offset = at;
      tail.message = where + ": incomplete (torn tail, " + std::to_string(bytes.size() - at) +
                     " bytes): a write cut short by a crash; records before it are kept";
      return tail;
    }
    if (length > kMaxBodyBytes) {
      tail.kind = ReplayTail::Kind::kCorrupt;
      tail.offset = at;
      tail.message = where + ": length " + std::to_string(length) +
                     " is impossible (corrupt); records before it are kept, the rest dropped";
      return tail;
    }
    const auto body = std::span(bytes).subspan(at + kRecordHeaderBytes, length);
    const uint32_t want = Crc32c(body, Crc32c(std::span<const uint8_t>(&type, 1)));
    Status status = want == crc ? on_record(type, body)
                                : Status::Corruption("checksum mismatch (corrupt bytes)");
    if (!status.ok()) {
      tail.kind = ReplayTail::Kind::kCorrupt;
      tail.offset = at;
      tail.message = where + ": " + status.message() +
                     "; records before it are kept, this and the rest dropped";
      return tail;
    }
    at += kRecordHeaderBytes + length;
  }
  tail.offset = at;
  return tail;
}

Status FsyncDirectoryOf(const std::string& path) {
  std::string dir = std::filesystem::path(path).parent_path().string();
  if (dir.empty()) dir = ".";
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return Status::IoError(dir + ": cannot open directory to fsync: " + Errno());
  const int rc = ::fsync(fd);
  const std::string err = Errno();
  ::close(fd);
  if (rc != 0) return Status::IoError(dir + ": fsync of the directory failed: " + err);
  return Status::Ok();
}

Status WriteAll(int fd, std::span<const uint8_t> bytes, const std::string& path) {
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return Status::IoError(path + ": write failed: " + Errno());
    done += static_cast<size_t>(n);
  }
  return Status::Ok();
}

}  // namespace

namespace internal {

// An open journal file: appends records with the fsync policy, rewrites itself for compaction.
class JournalFile {
 public:
  // Opens `path` after a Scan() that ended with `tail`: creates it (with its header) when
  // missing or torn in its header, cuts a bad tail off (copying a corrupt file aside first).
  static Result<std::unique_ptr<JournalFile>> Open(const std::string& path, uint16_t kind,
                                                   const JournalOptions& options,
                                                   const ReplayTail& tail, bool exists) {
    if (options.fsync == FsyncPolicy::kEveryNRecords && options.fsync_every_n == 0) {
      return Status::InvalidArgument(path + ": fsync_every_n must be >= 1");
    }
    auto file = std::unique_ptr<JournalFile>(new JournalFile(path, kind, options));
    if (!exists || tail.offset < kFileHeaderBytes) {
      if (Status s = file->Rewrite({}); !s.ok()) return s;
      return file;
    }
    if (tail.kind == ReplayTail::Kind::kCorrupt) {
      std::error_code ec;
      std::filesystem::copy_file(path, path + ".corrupt",
                                 std::filesystem::copy_options::overwrite_existing, ec);
      if (ec)
        return Status::IoError(path + ": cannot keep a copy of the corrupt file: " + ec.message());
    }
    file->fd_ = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
    if (file->fd_ < 0) return Status::IoError(path + ": cannot open for appending: " + Errno());
    if (tail.kind != ReplayTail::Kind::kClean) {
      if (::ftruncate(file->fd_, static_cast<off_t>(tail.offset)) != 0 || ::fsync(file->fd_) != 0) {
        return Status::IoError(path + ": cannot cut the bad tail at byte " +
                               std::to_string(tail.offset) + ": " + Errno());
      }
    }
    if (::lseek(file->fd_, static_cast<off_t>(tail.offset), SEEK_SET) < 0) {
      return Status::IoError(path + ": seek failed: " + Errno());
    }
    file->size_ = tail.offset;
    return file;
  }

  ~JournalFile() {
    if (fd_ >= 0) ::close(fd_);
  }
  JournalFile(const JournalFile&) = delete;
  JournalFile& operator=(const JournalFile&) = delete;

  Status Append(uint8_t type, std::span<const uint8_t> body) {
    const std::vector<uint8_t> record = EncodeRecord(type, body);
    if (Status s = WriteAll(fd_, record, path_); !s.ok()) {
      // Leave no half record behind for the next append to follow.
      if (::ftruncate(fd_, static_cast<off_t>(size_)) == 0) {
        ::lseek(fd_, static_cast<off_t>(size_), SEEK_SET);
      }
      return s;
    }
    size_ += record.size();
    ++unsynced_;
    const bool sync =
        options_.fsync == FsyncPolicy::kEveryRecord ||
        (options_.fsync == FsyncPolicy::kEveryNRecords && unsynced_ >= options_.fsync_every_n);
    return sync ? Sync() : Status::Ok();
  }

  Status Sync() {
    if (::fsync(fd_) != 0) return Status::IoError(path_ + ": fsync failed: " + Errno());
    unsynced_ = 0;
    return Status::Ok();
  }

  // Replaces the file by one holding only `records`: written to `path.compact`, fsynced,
  // renamed over `path`, directory fsynced. On failure the old file stays as it was.
  Status Rewrite(const std::vector<std::pair<uint8_t, std::vector<uint8_t>>>& records) {
    const std::string tmp = path_ + ".compact";
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) return Status::IoError(tmp + ": cannot create: " + Errno());
    std::vector<uint8_t> bytes = FileHeader(kind_);
    for (const auto& [type, body] : records) {
      const std::vector<uint8_t> record = EncodeRecord(type, body);
      bytes.insert(bytes.end(), record.begin(), record.end());
    }
    Status s = WriteAll(fd, bytes, tmp);
    if (s.ok() && ::fsync(fd) != 0) s = Status::IoError(tmp + ": fsync failed: " + Errno());
    if (!s.ok()) {
      ::close(fd);
      ::unlink(tmp.c_str());
      return s;
    }
    if (::rename(tmp.c_str(), path_.c_str()) != 0) {
      const std::string err = Errno();
      ::close(fd);
      ::unlink(tmp.c_str());
      return Status::IoError(path_ + ": cannot rename the compacted file into place: " + err);
    }
    if (fd_ >= 0) ::close(fd_);
    fd_ = fd;  // Still open for writing at its end: the new file.
    size_ = bytes.size();
    unsynced_ = 0;
    return FsyncDirectoryOf(path_);
  }

  uint64_t size() const { return size_; }
  const JournalOptions& options() const { return options_; }
  size_t compactions() const { return compactions_; }
  void CountCompaction() { ++compactions_; }

 private:
  JournalFile(std::string path, uint16_t kind, JournalOptions options)
      : path_(std::move(path)), kind_(kind), options_(options) {}

  std::string path_;
  uint16_t kind_;
  JournalOptions options_;
  int fd_ = -1;
  uint64_t size_ = 0;
  size_t unsynced_ = 0;
  size_t compactions_ = 0;
};

}  // namespace internal

namespace {

std::vector<uint8_t> EncodePush(const JournaledMessage& m) {
  Writer w;
  w.U64(m.message.id);
  w.U8(static_cast<uint8_t>(m.message.message_class));
  w.F64(m.pushed_at_s);
  w.U8(m.message.ttl_s ? 1 : 0);
  w.F64(m.message.ttl_s.value_or(0.0));
  w.U32(static_cast<uint32_t>(m.message.bytes.size()));
  w.Bytes(m.message.bytes);
  return w.Take();
}

Status DecodePush(std::span<const uint8_t> body, JournaledMessage* m) {
  Reader r(body);
  uint8_t cls = 0;
  uint8_t has_ttl = 0;
  double ttl_s = 0.0;
  uint32_t n = 0;
  if (!r.U64(&m->message.id) || !r.U8(&cls) || !r.F64(&m->pushed_at_s) || !r.U8(&has_ttl) ||
      !r.F64(&ttl_s) || !r.U32(&n) || !r.Bytes(n, &m->message.bytes) || !r.done()) {
    return Status::Corruption("push record of the wrong size");
  }
  if (cls >= kMessageClassCount || has_ttl > 1) {
    return Status::Corruption("push record with message class " + std::to_string(cls) +
                              " or ttl flag " + std::to_string(has_ttl) + " out of range");
  }
  m->message.message_class = static_cast<MessageClass>(cls);
  m->message.ttl_s = has_ttl ? std::optional<double>(ttl_s) : std::nullopt;
  return Status::Ok();
}

std::vector<uint8_t> EncodeIdAt(uint64_t id, double at_s) {
  Writer w;
  w.U64(id);
  w.F64(at_s);
  return w.Take();
}

Status DecodeIdAt(std::span<const uint8_t> body, uint64_t* id, double* at_s) {
  Reader r(body);
  if (!r.U64(id) || !r.F64(at_s) || !r.done()) return Status::Corruption("record of wrong size");
  return Status::Ok();
}

uint64_t PushRecordBytes(const JournaledMessage& m) {
  return kRecordHeaderBytes + kPushFixedBytes + m.message.bytes.size();
}

// The state a queue journal's records build up.
struct QueueState {
  std::map<uint64_t, JournaledMessage> pending;  // By push order.
  std::map<uint64_t, uint64_t> order_of_id;
  uint64_t next_order = 0;
  uint64_t live_bytes = 0;
  QueueReplay replay;
};

Result<QueueState> ScanQueue(const std::string& path, bool* exists) {
  QueueState st;
  auto on_record = [&](uint8_t type, std::span<const uint8_t> body) -> Status {
    switch (type) {
      case kPush: {
        JournaledMessage m;
        if (Status s = DecodePush(body, &m); !s.ok()) return s;
        st.replay.max_id = std::max(st.replay.max_id, m.message.id);
        st.replay.last_at_s = m.pushed_at_s;
        st.replay.history[m.message.id].message_class = m.message.message_class;
        if (st.order_of_id.count(m.message.id)) break;  // A repeated push changes nothing.
        st.live_bytes += PushRecordBytes(m);
        st.order_of_id[m.message.id] = st.next_order;
        st.pending.emplace(st.next_order++, std::move(m));
        break;
      }
      case kDone:
      case kExpired: {
        uint64_t id = 0;
        double at_s = 0.0;
        if (Status s = DecodeIdAt(body, &id, &at_s); !s.ok()) return s;
        st.replay.last_at_s = at_s;
        ++(type == kDone ? st.replay.done : st.replay.expired);
        if (auto h = st.replay.history.find(id); h != st.replay.history.end()) {
          (type == kDone ? h->second.done : h->second.expired) = true;
        }
        auto it = st.order_of_id.find(id);
        if (it == st.order_of_id.end()) break;
        st.live_bytes -= PushRecordBytes(st.pending.at(it->second));
        st.pending.erase(it->second);
        st.order_of_id.erase(it);
        break;
      }
      case kMark: {
        uint64_t max_id = 0;
        double at_s = 0.0;
        if (Status s = DecodeIdAt(body, &max_id, &at_s); !s.ok()) return s;
        st.replay.max_id = std::max(st.replay.max_id, max_id);
        st.replay.last_at_s = at_s;
        break;
      }
      default:
        return Status::Corruption("unknown record type " + std::to_string(type));
    }
    ++st.replay.records;
    return Status::Ok();
  };
  Result<ReplayTail> tail = Scan(path, kKindQueue, on_record, exists);
  if (!tail.ok()) return tail.status();
  st.replay.tail = *tail;
  for (const auto& [order, m] : st.pending) st.replay.pending.push_back(m);
  return st;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// QueueJournal

Result<QueueReplay> QueueJournal::Replay(const std::string& path) {
  bool exists = false;
  Result<QueueState> st = ScanQueue(path, &exists);
  if (!st.ok()) return st.status();
  return std::move(st->replay);
}

Result<std::unique_ptr<QueueJournal>> QueueJournal::Open(const std::string& path,
                                                         JournalOptions options) {
  bool exists = false;
  Result<QueueState> st = ScanQueue(path, &exists);
  if (!st.ok()) return st.status();
  Result<std::unique_ptr<internal::JournalFile>> file =
      internal::JournalFile::Open(path, kKindQueue, options, st->replay.tail, exists);
  if (!file.ok()) return file.status();
  auto journal = std::unique_ptr<QueueJournal>(
      new QueueJournal(std::move(file).value(), std::move(st->replay)));
  journal->pending_ = std::move(st->pending);
  journal->order_of_id_ = std::move(st->order_of_id);
  journal->next_order_ = st->next_order;
  journal->live_bytes_ = st->live_bytes;
  journal->max_id_ = journal->replay_.max_id;
  journal->last_at_s_ = journal->replay_.last_at_s;
  return journal;
}

QueueJournal::QueueJournal(std::unique_ptr<internal::JournalFile> file, QueueReplay replay)
    : file_(std::move(file)), replay_(std::move(replay)) {}

QueueJournal::~QueueJournal() = default;

Status QueueJournal::Append(uint8_t type, const std::vector<uint8_t>& body, double at_s) {
  if (Status s = file_->Append(type, body); !s.ok()) return s;
  last_at_s_ = at_s;
  return MaybeCompact();
}

Status QueueJournal::RecordPush(Seconds now, const OutgoingMessage& message) {
  if (order_of_id_.count(message.id)) {
    return Status::InvalidArgument("journal: message " + std::to_string(message.id) +
                                   " is already pending");
  }
  JournaledMessage m{.message = message, .pushed_at_s = now.count()};
  if (Status s = Append(kPush, EncodePush(m), now.count()); !s.ok()) return s;
  max_id_ = std::max(max_id_, message.id);
  live_bytes_ += PushRecordBytes(m);
  order_of_id_[message.id] = next_order_;
  pending_.emplace(next_order_++, std::move(m));
  return Status::Ok();
}

Status QueueJournal::RecordDone(Seconds now, uint64_t id) {
  auto it = order_of_id_.find(id);
  if (it == order_of_id_.end()) return Status::Ok();  // Already done or expired: nothing to do.
  live_bytes_ -= PushRecordBytes(pending_.at(it->second));
  pending_.erase(it->second);
  order_of_id_.erase(it);
  return Append(kDone, EncodeIdAt(id, now.count()), now.count());
}

Status QueueJournal::RecordExpired(Seconds now, uint64_t id) {
  auto it = order_of_id_.find(id);
  if (it == order_of_id_.end()) return Status::Ok();
  live_bytes_ -= PushRecordBytes(pending_.at(it->second));
  pending_.erase(it->second);
  order_of_id_.erase(it);
  return Append(kExpired, EncodeIdAt(id, now.count()), now.count());
}

Status QueueJournal::MaybeCompact() {
  const uint64_t size = file_->size();
  const uint64_t live = kFileHeaderBytes + kRecordHeaderBytes + 16 + live_bytes_;
  if (size <= file_->options().compact_above_bytes || size <= 2 * live) return Status::Ok();
  std::vector<std::pair<uint8_t, std::vector<uint8_t>>> records;
  records.reserve(pending_.size() + 1);
  records.emplace_back(kMark, EncodeIdAt(max_id_, last_at_s_));
  for (const auto& [order, m] : pending_) records.emplace_back(kPush, EncodePush(m));
  if (Status s = file_->Rewrite(records); !s.ok()) return s;
  file_->CountCompaction();
  return Status::Ok();
}

std::vector<JournaledMessage> QueueJournal::Pending() const {
  std::vector<JournaledMessage> out;
  out.reserve(pending_.size());
  for (const auto& [order, m] : pending_) out.push_back(m);
  return out;
}

Status QueueJournal::Sync() { return file_->Sync(); }
uint64_t QueueJournal::file_bytes() const { return file_->size(); }
size_t QueueJournal::compactions() const { return file_->compactions(); }

// ---------------------------------------------------------------------------------------------
// ReceivedIds

Result<std::unique_ptr<ReceivedIds>> ReceivedIds::Open(const std::string& path,
                                                       ReceivedIdsOptions options) {
  if (options.window == 0) return Status::InvalidArgument(path + ": window must be >= 1");
  std::map<uint32_t, std::set<uint64_t>> ids;
  auto on_record = [&](uint8_t type, std::span<const uint8_t> body) -> Status {
    if (type != kReceived) return Status::Corruption("unknown record type " + std::to_string(type));
    Reader r(body);
    uint32_t sender = 0;
    uint64_t id = 0;
    if (!r.U32(&sender) || !r.U64(&id) || !r.done()) {
      return Status::Corruption("received record of the wrong size");
    }
    Insert(ids, options.window, sender, id);
    return Status::Ok();
  };
  bool exists = false;
  Result<ReplayTail> tail = Scan(path, kKindReceivedIds, on_record, &exists);
  if (!tail.ok()) return tail.status();
  Result<std::unique_ptr<internal::JournalFile>> file =
      internal::JournalFile::Open(path, kKindReceivedIds, options.journal, *tail, exists);
  if (!file.ok()) return file.status();
  auto received = std::unique_ptr<ReceivedIds>(new ReceivedIds(std::move(file).value(), options));
  received->ids_ = std::move(ids);
  received->tail_ = *tail;
  return received;
}

ReceivedIds::ReceivedIds(std::unique_ptr<internal::JournalFile> file, ReceivedIdsOptions options)
    : file_(std::move(file)), options_(options) {}

ReceivedIds::~ReceivedIds() = default;

void ReceivedIds::Insert(std::map<uint32_t, std::set<uint64_t>>& ids, size_t window,
                         uint32_t sender, uint64_t id) {
  std::set<uint64_t>& s = ids[sender];
  s.insert(id);
  while (s.size() > window) s.erase(s.begin());
}

ReceivedIds::Verdict ReceivedIds::Check(uint32_t sender, uint64_t id) const {
  auto it = ids_.find(sender);
  if (it == ids_.end()) return Verdict::kNew;
  const std::set<uint64_t>& s = it->second;
  if (s.count(id)) return Verdict::kDuplicate;
  if (s.size() >= options_.window && id < *s.begin()) return Verdict::kTooOld;
  return Verdict::kNew;
}

Result<ReceivedIds::Verdict> ReceivedIds::Accept(uint32_t sender, uint64_t id) {
  const Verdict verdict = Check(sender, id);
  if (verdict != Verdict::kNew) return verdict;
  Writer w;
  w.U32(sender);
  w.U64(id);
  if (Status s = file_->Append(kReceived, w.Take()); !s.ok()) return s;
  Insert(ids_, options_.window, sender, id);
  if (Status s = MaybeCompact(); !s.ok()) return s;
  return Verdict::kNew;
}

Status ReceivedIds::MaybeCompact() {
  size_t count = 0;
  for (const auto& [sender, s] : ids_) count += s.size();
  const uint64_t live = kFileHeaderBytes + count * (kRecordHeaderBytes + kReceivedBytes);
  const uint64_t size = file_->size();
  if (size <= options_.journal.compact_above_bytes || size <= 2 * live) return Status::Ok();
  std::vector<std::pair<uint8_t, std::vector<uint8_t>>> records;
  records.reserve(count);
  for (const auto& [sender, s] : ids_) {
    for (uint64_t id : s) {
      Writer w;
      w.U32(sender);
      w.U64(id);
      records.emplace_back(kReceived, w.Take());
    }
  }
  if (Status s = file_->Rewrite(records); !s.ok()) return s;
  file_->CountCompaction();
  return Status::Ok();
}

uint64_t ReceivedIds::file_bytes() const { return file_->size(); }
size_t ReceivedIds::compactions() const { return file_->compactions(); }

}  // namespace fls::link
