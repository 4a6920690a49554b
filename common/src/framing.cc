#include "fls/common/framing.h"

#include <algorithm>
#include <cstring>

#include "fls/common/crc32c.h"

namespace fls {
namespace {

constexpr uint8_t kMagic0 = 'F';
constexpr uint8_t kMagic1 = 'L';

void PutU32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}

uint32_t GetU32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) |
         (static_cast<uint32_t>(p[2]) << 16) | (static_cast<uint32_t>(p[3]) << 24);
}

// Bytes to drop so that the buffer starts at the next possible magic after position 0.
size_t SkipToNextMagic(std::span<const uint8_t> bytes) {
  for (size_t i = 1; i < bytes.size(); ++i) {
    if (bytes[i] != kMagic0) continue;
    if (i + 1 == bytes.size() || bytes[i + 1] == kMagic1) return i;
  }
  return bytes.size();
}

FrameDecode Bad(std::span<const uint8_t> bytes, std::string why) {
  FrameDecode d;
  d.kind = FrameDecode::Kind::kBad;
  d.consumed = SkipToNextMagic(bytes);
  d.error = std::move(why);
  return d;
}

}  // namespace

std::vector<uint8_t> EncodeFrame(std::span<const uint8_t> payload, uint8_t flags) {
  std::vector<uint8_t> frame(kFrameHeaderBytes + payload.size());
  frame[0] = kMagic0;
  frame[1] = kMagic1;
  frame[2] = kFrameVersion;
  frame[3] = flags;
  PutU32(&frame[4], static_cast<uint32_t>(payload.size()));
  PutU32(&frame[8], Crc32c(payload));
  PutU32(&frame[12], Crc32c(std::span<const uint8_t>(frame.data(), 12)));
  if (!payload.empty())
    std::memcpy(frame.data() + kFrameHeaderBytes, payload.data(), payload.size());
  return frame;
}

FrameDecode DecodeFrame(std::span<const uint8_t> bytes, size_t max_payload_bytes) {
  FrameDecode need_more;
  if (bytes.empty()) return need_more;
  if (bytes[0] != kMagic0 || (bytes.size() > 1 && bytes[1] != kMagic1)) {
    return Bad(bytes, "bad magic");
  }
  if (bytes.size() < kFrameHeaderBytes) return need_more;
  const uint32_t header_crc = GetU32(&bytes[12]);
  if (Crc32c(bytes.subspan(0, 12)) != header_crc) return Bad(bytes, "header checksum mismatch");
  if (bytes[2] != kFrameVersion) {
    return Bad(bytes, "unsupported frame version " + std::to_string(bytes[2]));
  }
  const uint32_t length = GetU32(&bytes[4]);
  if (length > max_payload_bytes) {
    return Bad(bytes, "oversized frame: " + std::to_string(length) + " payload bytes, limit " +
                          std::to_string(max_payload_bytes));
  }
  if (bytes.size() < kFrameHeaderBytes + length) return need_more;
  const auto payload = bytes.subspan(kFrameHeaderBytes, length);
  if (Crc32c(payload) != GetU32(&bytes[8])) {
    // The header is intact, so the length is trustworthy: drop the whole frame.
    FrameDecode d;
    d.kind = FrameDecode::Kind::kBad;
    d.consumed = kFrameHeaderBytes + length;
    d.error = "payload checksum mismatch (" + std::to_string(length) + " bytes)";
    return d;
  }
  FrameDecode d;
  d.kind = FrameDecode::Kind::kFrame;
  d.consumed = kFrameHeaderBytes + length;
  d.flags = bytes[3];
  d.payload = payload;
  return d;
}

void FrameStream::Append(std::span<const uint8_t> bytes) {
  // Compact when the consumed prefix dominates, so the buffer never grows without bound.
  if (start_ > 0 && start_ >= buffer_.size() / 2) {
    buffer_.erase(buffer_.begin(), buffer_.begin() + static_cast<std::ptrdiff_t>(start_));
    start_ = 0;
  }
  buffer_.insert(buffer_.end(), bytes.begin(), bytes.end());
}

bool FrameStream::Next(Event* event) {
  const std::span<const uint8_t> pending(buffer_.data() + start_, buffer_.size() - start_);
  const FrameDecode d = DecodeFrame(pending, max_payload_bytes_);
  switch (d.kind) {
    case FrameDecode::Kind::kNeedMore:
      return false;
    case FrameDecode::Kind::kFrame:
      event->ok = true;
      event->flags = d.flags;
      event->payload.assign(d.payload.begin(), d.payload.end());
      event->error.clear();
      ++frames_ok_;
      break;
    case FrameDecode::Kind::kBad:
      event->ok = false;
      event->payload.clear();
      event->error = d.error + " at stream offset " + std::to_string(stream_offset_) +
                     " (skipped " + std::to_string(d.consumed) + " bytes)";
      ++frames_bad_;
      bytes_discarded_ += d.consumed;
      break;
  }
  start_ += d.consumed;
  stream_offset_ += d.consumed;
  return true;
}

}  // namespace fls
