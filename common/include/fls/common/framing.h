// Length-delimited, checksummed frames on byte streams (TCP between the daemons and the link).
//
// Layout, little-endian, 16-byte header then the payload:
//   0  u8   'F'            magic
//   1  u8   'L'
//   2  u8   version        kFrameVersion
//   3  u8   flags          0: an application payload (an Envelope); kFrameModemPacket,
//                          kFrameModemControl: the daemon <-> modem protocol (link_client.h)
//   4  u32  payload bytes  at most the receiver's limit
//   8  u32  CRC-32C of the payload
//   12 u32  CRC-32C of header bytes 0..11
// The header checksum lets a receiver trust the length before it waits for the payload, so a
// corrupted length never stalls the stream; after any bad frame the decoder resynchronises on
// the next magic.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <span>
#include <string>
#include <vector>

namespace fls {

inline constexpr uint8_t kFrameVersion = 1;
inline constexpr size_t kFrameHeaderBytes = 16;
// Frame flags. A modem packet: the payload is one packet of the reliable transport, carried by
// the modem as it is (common/link/packet.h). Modem control: a wire.ModemControl (hello, grants,
// positions) between a daemon and its modem, never sent over the water.
inline constexpr uint8_t kFrameModemPacket = 0x01;
inline constexpr uint8_t kFrameModemControl = 0x02;

// The frame for `payload`.
std::vector<uint8_t> EncodeFrame(std::span<const uint8_t> payload, uint8_t flags = 0);

// What DecodeFrame found at the start of a byte buffer.
struct FrameDecode {
  enum class Kind {
    kFrame,  // A good frame: `payload` points into the input; drop `consumed` bytes.
    kBad,    // Not a good frame: drop `consumed` (>= 1) bytes and decode again; `error` says why.
    kNeedMore,  // A frame may start here but is incomplete; `consumed` is 0.
  };
  Kind kind = Kind::kNeedMore;
  size_t consumed = 0;
  uint8_t flags = 0;  // kFrame: the header's flags byte.
  std::span<const uint8_t> payload;
  std::string error;
};

// Decodes the frame at the start of `bytes`. Pure: no I/O, no state; safe on any input.
// Payloads larger than `max_payload_bytes` are refused as bad.
FrameDecode DecodeFrame(std::span<const uint8_t> bytes, size_t max_payload_bytes);

// Accumulates stream bytes and yields whole frames; errors name the stream offset.
class FrameStream {
 public:
  explicit FrameStream(size_t max_payload_bytes) : max_payload_bytes_(max_payload_bytes) {}

  void Append(std::span<const uint8_t> bytes);

  // One event from the buffered bytes: a payload, or an error string (the stream then
  // resynchronises by itself). Returns false when more bytes are needed.
  struct Event {
    bool ok = false;
    uint8_t flags = 0;             // When ok.
    std::vector<uint8_t> payload;  // When ok.
    std::string error;             // When !ok: what and at which stream offset.
  };
  bool Next(Event* event);

  uint64_t frames_ok() const { return frames_ok_; }
  uint64_t frames_bad() const { return frames_bad_; }
  uint64_t bytes_discarded() const { return bytes_discarded_; }
  size_t buffered() const { return buffer_.size() - start_; }

 private:
  size_t max_payload_bytes_;
  std::vector<uint8_t> buffer_;
  size_t start_ = 0;            // First unconsumed byte in buffer_.
  uint64_t stream_offset_ = 0;  // Stream offset of buffer_[start_].
  uint64_t frames_ok_ = 0;
  uint64_t frames_bad_ = 0;
  uint64_t bytes_discarded_ = 0;
};

}  // namespace fls
