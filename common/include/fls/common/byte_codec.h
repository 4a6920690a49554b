// Little-endian field codecs for the project's own binary records (the vehicle's mission log
// and snapshot): a writer that appends fields, and a reader, pure over a byte span, that reads
// them back in order and names what was short and where.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace fls {

class ByteWriter {
 public:
  ByteWriter() = default;
  // Writes into `buffer`, emptied first: its capacity is reused (a large state written again and
  // again does not fault its pages in anew each time).
  explicit ByteWriter(std::vector<uint8_t> buffer) : out_(std::move(buffer)) { out_.clear(); }
  // Room for `n` more bytes.
  void Reserve(size_t n) { out_.reserve(out_.size() + n); }
  void U8(uint8_t v) { out_.push_back(v); }
  void Bool(bool v) { U8(v ? 1 : 0); }
  void U32(uint32_t v) {
    for (int i = 0; i < 4; ++i) out_.push_back(static_cast<uint8_t>(v >> (8 * i)));
  }
  void U64(uint64_t v) {
    for (int i = 0; i < 8; ++i) out_.push_back(static_cast<uint8_t>(v >> (8 * i)));
  }
  void I64(int64_t v) { U64(static_cast<uint64_t>(v)); }
  void F64(double v) { U64(std::bit_cast<uint64_t>(v)); }
  // A u32 length, then the bytes.
  void Bytes(std::span<const uint8_t> b) {
    U32(static_cast<uint32_t>(b.size()));
    out_.insert(out_.end(), b.begin(), b.end());
  }
  void String(std::string_view s) {
    Bytes(std::span(reinterpret_cast<const uint8_t*>(s.data()), s.size()));
  }
  size_t size() const { return out_.size(); }
  std::vector<uint8_t> Take() { return std::move(out_); }

 private:
  std::vector<uint8_t> out_;
};

// Reads fields in order; the first short read fails every later one, and error() names the
// field and its byte offset.
class ByteReader {
 public:
  explicit ByteReader(std::span<const uint8_t> in) : in_(in) {}
  bool U8(uint8_t* v, const char* what) {
    if (!Need(1, what)) return false;
    *v = in_[at_++];
    return true;
  }
  bool Bool(bool* v, const char* what) {
    uint8_t b = 0;
    if (!U8(&b, what)) return false;
    if (b > 1) return FailAt(at_ - 1, std::string(what) + " is " + std::to_string(b) + ", not 0 or 1");
    *v = b == 1;
    return true;
  }
  bool U32(uint32_t* v, const char* what) {
    if (!Need(4, what)) return false;
    *v = 0;
    for (int i = 0; i < 4; ++i) *v |= static_cast<uint32_t>(in_[at_++]) << (8 * i);
    return true;
  }
  bool U64(uint64_t* v, const char* what) {
    if (!Need(8, what)) return false;
    *v = 0;
    for (int i = 0; i < 8; ++i) *v |= static_cast<uint64_t>(in_[at_++]) << (8 * i);
    return true;
  }
  bool I64(int64_t* v, const char* what) {
    uint64_t bits = 0;
    if (!U64(&bits, what)) return false;
    *v = static_cast<int64_t>(bits);
    return true;
  }
  bool F64(double* v, const char* what) {
    uint64_t bits = 0;
    if (!U64(&bits, what)) return false;
    *v = std::bit_cast<double>(bits);
    return true;
  }
  bool Bytes(std::vector<uint8_t>* v, const char* what) {
    std::span<const uint8_t> view;
    if (!BytesView(&view, what)) return false;
    v->assign(view.begin(), view.end());
    return true;
  }
  // As Bytes, pointing into the input.
  bool BytesView(std::span<const uint8_t>* v, const char* what) {
    uint32_t n = 0;
    if (!U32(&n, what) || !Need(n, what)) return false;
    *v = in_.subspan(at_, n);
    at_ += n;
    return true;
  }
  bool String(std::string* v, const char* what) {
    std::span<const uint8_t> view;
    if (!BytesView(&view, what)) return false;
    v->assign(reinterpret_cast<const char*>(view.data()), view.size());
    return true;
  }
  // A count of items that each take at least `min_item_bytes`: refused when the rest of the
  // input could not hold them, so a damaged count cannot make the caller allocate.
  bool Count(uint32_t* n, size_t min_item_bytes, const char* what) {
    if (!U32(n, what)) return false;
    if (min_item_bytes > 0 && *n > remaining() / min_item_bytes) {
      return FailAt(at_ - 4, std::string(what) + " " + std::to_string(*n) + " is more than the " +
                                 std::to_string(remaining()) + " bytes left can hold");
    }
    return true;
  }
  bool Fail(std::string why) { return FailAt(at_, std::move(why)); }
  // `why` about the field at byte `offset`.
  bool FailAt(size_t offset, std::string why) {
    if (error_.empty()) error_ = std::move(why) + " at byte " + std::to_string(offset);
    return false;
  }
  bool ok() const { return error_.empty(); }
  size_t offset() const { return at_; }
  size_t remaining() const { return in_.size() - at_; }
  const std::string& error() const { return error_; }

 private:
  bool Need(size_t n, const char* what) {
    if (!error_.empty()) return false;
    if (remaining() < n) return Fail(std::string("truncated ") + what);
    return true;
  }
  std::span<const uint8_t> in_;
  size_t at_ = 0;
  std::string error_;
};

}  // namespace fls
