// A builder of Blueprint Subsea Oculus simple ping results (and of other messages) from the
// layout in docs/oculus-simple-ping.md of the shared docs, written apart from the reader's code
// so that tests can check it: the reader's tests and the fuzz seed generator (tests/fuzz) use
// it. Free of GoogleTest. Little-endian writes throw std::out_of_range outside the buffer.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace fls::test {

using Bytes = std::vector<uint8_t>;

// Little-endian writes of a field at byte `at`.
inline void PutU8(Bytes& b, size_t at, uint8_t v) { b.at(at) = v; }
inline void PutU16(Bytes& b, size_t at, uint16_t v) {
  b.at(at) = v & 0xff;
  b.at(at + 1) = v >> 8;
}
inline void PutU32(Bytes& b, size_t at, uint32_t v) {
  PutU16(b, at, v & 0xffff);
  PutU16(b, at + 2, v >> 16);
}
inline void PutF64(Bytes& b, size_t at, double v) {
  const uint64_t u = std::bit_cast<uint64_t>(v);
  PutU32(b, at, u & 0xffffffffu);
  PutU32(b, at + 4, u >> 32);
}
inline void PutF32(Bytes& b, size_t at, float v) { PutU32(b, at, std::bit_cast<uint32_t>(v)); }

// What BuildSimplePing makes.
struct PingSpec {
  int version = 1;  // 1 or 2.
  int bytes_per_sample = 1;
  bool gain_sent = false;
  int rows = 7;
  int beams = 5;
  uint32_t ping_id = 4242;
  double range_resolution_m = 0.0125;
  double sound_speed_mps = 1487.25;
  double ping_start_time_s = 123.456789;  // V2 only.
  double range_demand = 3.5;              // Metres in V1 (flag bit 0 set), percent in V2.
  double gain_demand_pct = 40.0;
  size_t image_padding = 6;       // Bytes between the bearing table and the image.
  std::vector<int16_t> bearings;  // Hundredths of a degree; empty: evenly spread.
};

// Where the ping fields sit in V1 and V2 messages (byte offsets from the message start).
struct Offsets {
  size_t ping_id, sound_speed, start_time, data_size, resolution, rows, beams, image_offset,
      image_size, message_size, bearings;
};
constexpr Offsets kV1At{53, 85, 93, 97, 98, 106, 108, 110, 114, 118, 122};
constexpr Offsets kV2At{89, 145, 153, 161, 162, 170, 172, 190, 194, 198, 202};
inline const Offsets& At(int version) { return version == 2 ? kV2At : kV1At; }

// The bearing table of `s`.
inline std::vector<int16_t> BearingsOf(const PingSpec& s) {
  if (!s.bearings.empty()) return s.bearings;
  std::vector<int16_t> out(s.beams);
  for (int b = 0; b < s.beams; ++b) out[b] = static_cast<int16_t>(-2000 + 4000 * b / s.beams);
  return out;
}

// The sample the builder puts at row `r`, beam `b`, and the gain of row `r`.
inline uint16_t SampleOf(const PingSpec& s, int r, int b) {
  const uint32_t v = static_cast<uint32_t>(r) * 977u + static_cast<uint32_t>(b) * 131u + 17u;
  return static_cast<uint16_t>(s.bytes_per_sample == 1 ? v & 0xff : (v * 61u) & 0xffff);
}

inline float RowGainOf(int r) { return 1.0f + 0.25f * static_cast<float>(r); }

// The 16-byte message header of `m`, its payload size from m.size().
inline void PutHeader(Bytes& m, uint16_t id, uint16_t version) {
  PutU16(m, 0, 0x4f53);
  PutU16(m, 2, 7892);
  PutU16(m, 4, 0);
  PutU16(m, 6, id);
  PutU16(m, 8, version);
  PutU32(m, 10, static_cast<uint32_t>(m.size() - 16));
}

// A whole simple ping result message as `s` says.
inline Bytes BuildSimplePing(const PingSpec& s) {
  const Offsets& at = At(s.version);
  const size_t bearings_end = at.bearings + 2 * static_cast<size_t>(s.beams);
  const size_t image_offset = bearings_end + s.image_padding;
  const size_t row_bytes =
      static_cast<size_t>(s.beams) * s.bytes_per_sample + (s.gain_sent ? 4 : 0);
  const size_t image_size = row_bytes * s.rows;
  Bytes m(image_offset + image_size, 0xee);
  PutHeader(m, 0x23, s.version == 2 ? 2 : 1);
  PutU16(m, 14, 0);
  PutU8(m, 16, 2);
  PutU8(m, 17, 0);
  PutU8(m, 18, 0xff);
  PutU8(m, 19, 255);
  PutU8(m, 20,
        static_cast<uint8_t>(0b1001 | (s.bytes_per_sample == 2 ? 0b10 : 0) |
                             (s.gain_sent ? 0b100 : 0)));
  PutF64(m, 21, s.range_demand);
  PutF64(m, 29, s.gain_demand_pct);
  PutF64(m, 37, 0.0);
  PutF64(m, 45, 35.0);
  PutU32(m, at.ping_id, s.ping_id);
  PutU32(m, at.ping_id + 4, 0);      // Status.
  PutF64(m, at.ping_id + 8, 1.2e6);  // Frequency.
  PutF64(m, at.sound_speed, s.sound_speed_mps);
  if (s.version == 2) {
    PutF64(m, at.start_time, s.ping_start_time_s);
  } else {
    PutU32(m, at.start_time, 987654321u);
  }
  PutU8(m, at.data_size, s.bytes_per_sample == 1 ? 0 : 1);
  PutF64(m, at.resolution, s.range_resolution_m);
  PutU16(m, at.rows, static_cast<uint16_t>(s.rows));
  PutU16(m, at.beams, static_cast<uint16_t>(s.beams));
  PutU32(m, at.image_offset, static_cast<uint32_t>(image_offset));
  PutU32(m, at.image_size, static_cast<uint32_t>(image_size));
  PutU32(m, at.message_size, static_cast<uint32_t>(m.size()));
  const std::vector<int16_t> bearings = BearingsOf(s);
  for (int b = 0; b < s.beams; ++b) {
    PutU16(m, at.bearings + 2 * b, static_cast<uint16_t>(bearings[b]));
  }
  for (int r = 0; r < s.rows; ++r) {
    size_t p = image_offset + r * row_bytes;
    if (s.gain_sent) {
      PutF32(m, p, RowGainOf(r));
      p += 4;
    }
    for (int b = 0; b < s.beams; ++b) {
      if (s.bytes_per_sample == 1) {
        PutU8(m, p + b, static_cast<uint8_t>(SampleOf(s, r, b)));
      } else {
        PutU16(m, p + 2 * b, SampleOf(s, r, b));
      }
    }
  }
  return m;
}

// A V1 message of another id, its payload `payload_bytes` of filler.
inline Bytes BuildOtherMessage(uint16_t id, size_t payload_bytes) {
  Bytes m(16 + payload_bytes, 0x5a);
  PutHeader(m, id, 1);
  return m;
}

}  // namespace fls::test
