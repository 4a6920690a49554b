// The frame decoder (common/framing.h) on any byte stream: DecodeFrame at every frame start,
// and FrameStream fed the same bytes in uneven pieces. Checks: a decode never consumes more
// than it was given, a bad decode always moves on, a good frame lies inside the input and
// re-encodes to exactly the bytes it came from, and the stream yields the same frames and
// stops at the same place as decoding the whole buffer. The input is run as it is and again
// with every frame's checksums repaired, so that mutations get past the CRCs to the rest.
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "fls/common/crc32c.h"
#include "fls/common/framing.h"
#include "fuzz_support.h"

namespace fls {
namespace {

// Small, so that oversized frames are reachable.
constexpr size_t kMaxPayloadBytes = 4096;

uint32_t GetU32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | static_cast<uint32_t>(p[1]) << 8 |
         static_cast<uint32_t>(p[2]) << 16 | static_cast<uint32_t>(p[3]) << 24;
}

void PutU32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}

// Rewrites the checksums of every "FL" header (and of its payload when it is all there);
// true if anything changed.
bool RepairChecksums(std::vector<uint8_t>* bytes) {
  bool changed = false;
  std::span<uint8_t> b(*bytes);
  for (size_t at = 0; at + kFrameHeaderBytes <= b.size();) {
    if (b[at] != 'F' || b[at + 1] != 'L') {
      ++at;
      continue;
    }
    uint8_t* h = &b[at];
    const uint32_t length = GetU32(h + 4);
    const bool whole = length <= b.size() - at - kFrameHeaderBytes;
    if (whole) {
      const uint32_t crc = Crc32c(b.subspan(at + kFrameHeaderBytes, length));
      changed |= GetU32(h + 8) != crc;
      PutU32(h + 8, crc);
    }
    const uint32_t header_crc = Crc32c(b.subspan(at, 12));
    changed |= GetU32(h + 12) != header_crc;
    PutU32(h + 12, header_crc);
    at += whole ? kFrameHeaderBytes + length : 1;
  }
  return changed;
}

struct Good {
  uint8_t flags;
  std::vector<uint8_t> payload;
  bool operator==(const Good&) const = default;
};

void Check(std::span<const uint8_t> input) {
  // The whole buffer, decoded frame by frame.
  std::vector<Good> frames;
  size_t at = 0;
  while (at < input.size()) {
    const std::span<const uint8_t> rest = input.subspan(at);
    const FrameDecode d = DecodeFrame(rest, kMaxPayloadBytes);
    FLS_FUZZ_CHECK(d.consumed <= rest.size(), "consumed past the end");
    if (d.kind == FrameDecode::Kind::kNeedMore) {
      FLS_FUZZ_CHECK(d.consumed == 0, "need-more consumed bytes");
      break;
    }
    if (d.kind == FrameDecode::Kind::kBad) {
      FLS_FUZZ_CHECK(d.consumed >= 1, "a bad frame must be skipped: " + d.error);
      FLS_FUZZ_CHECK(!d.error.empty(), "a bad frame without a reason");
    } else {
      FLS_FUZZ_CHECK(d.consumed == kFrameHeaderBytes + d.payload.size(), "frame size");
      FLS_FUZZ_CHECK(d.payload.size() <= kMaxPayloadBytes, "payload over the limit");
      FLS_FUZZ_CHECK(d.payload.data() == rest.data() + kFrameHeaderBytes,
                     "payload not inside the input");
      const std::vector<uint8_t> again = EncodeFrame(d.payload, d.flags);
      FLS_FUZZ_CHECK(std::equal(again.begin(), again.end(), rest.begin(),
                                rest.begin() + static_cast<std::ptrdiff_t>(d.consumed)),
                     "a good frame does not re-encode to its bytes");
      frames.push_back({d.flags, {d.payload.begin(), d.payload.end()}});
    }
    at += d.consumed;
  }

  // The same bytes through FrameStream, in pieces of 1 to 7 bytes.
  FrameStream stream(kMaxPayloadBytes);
  std::vector<Good> streamed;
  FrameStream::Event event;
  for (size_t fed = 0, piece = 1; fed < input.size(); fed += piece, piece = piece % 7 + 1) {
    stream.Append(input.subspan(fed, std::min(piece, input.size() - fed)));
    while (stream.Next(&event)) {
      if (event.ok) streamed.push_back({event.flags, event.payload});
    }
  }
  FLS_FUZZ_CHECK(streamed == frames, "the stream and the whole buffer disagree on the frames");
  FLS_FUZZ_CHECK(stream.buffered() == input.size() - at,
                 "the stream and the whole buffer stop at different bytes");
  FLS_FUZZ_CHECK(stream.frames_ok() == frames.size(), "frames_ok");
}

}  // namespace
}  // namespace fls

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::span<const uint8_t> input(data, size);
  fls::Check(input);
  std::vector<uint8_t> repaired(input.begin(), input.end());
  if (fls::RepairChecksums(&repaired)) fls::Check(repaired);
  return 0;
}
