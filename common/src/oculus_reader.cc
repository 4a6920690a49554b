#include "fls/common/oculus_reader.h"

#include <algorithm>
#include <bit>
#include <cassert>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <iomanip>
#include <sstream>
#include <utility>

namespace fls {
namespace {

// Header offsets (every message).
constexpr size_t kMagicAt = 0;
constexpr size_t kMessageIdAt = 6;
constexpr size_t kVersionAt = 8;
constexpr size_t kPayloadSizeAt = 10;

// Fire message, the same in V1 and V2.
constexpr size_t kFlagsAt = 20;
constexpr size_t kRangeDemandAt = 21;
constexpr size_t kGainDemandAt = 29;
constexpr uint8_t kFlagRangeInMetres = 1u << 0;
constexpr uint8_t kFlagGainSent = 1u << 2;
constexpr size_t kRowGainBytes = 4;

// Where the ping fields sit; the two versions differ only in these offsets.
struct PingLayout {
  const char* name;
  size_t ping_id;
  size_t sound_speed;
  size_t ping_start_time;  // u32 in V1 (unit undocumented), f64 seconds in V2.
  size_t data_size;
  size_t range_resolution;
  size_t n_ranges;
  size_t n_beams;
  size_t image_offset;
  size_t image_size;
  size_t message_size;
  size_t bearings;  // Start of the i16 bearing table; also the size of the fixed part.
};

constexpr PingLayout kV1{"V1", 53, 85, 93, 97, 98, 106, 108, 110, 114, 118, 122};
constexpr PingLayout kV2{"V2", 89, 145, 153, 161, 162, 170, 172, 190, 194, 198, 202};

// Sound speeds outside this band are not from water (nor from air pinging on the bench).
constexpr double kMinSoundSpeedMps = 1000.0;
constexpr double kMaxSoundSpeedMps = 2500.0;
constexpr double kMaxRangeResolutionM = 10.0;
constexpr int kMaxAbsBearingCentiDeg = 18000;

template <typename... Args>
std::string StrCat(const Args&... args) {
  std::ostringstream out;
  (out << ... << args);
  return out.str();
}

std::string Hex16(uint16_t v) {
  std::ostringstream out;
  out << "0x" << std::hex << std::setw(4) << std::setfill('0') << v;
  return out.str();
}

// Little-endian reads; callers have checked `at + sizeof(T) <= b.size()`.
uint8_t U8(std::span<const uint8_t> b, size_t at) {
  assert(at < b.size());
  return b[at];
}
uint16_t U16(std::span<const uint8_t> b, size_t at) {
  assert(at + 2 <= b.size());
  return static_cast<uint16_t>(b[at] | (b[at + 1] << 8));
}
int16_t I16(std::span<const uint8_t> b, size_t at) { return static_cast<int16_t>(U16(b, at)); }
uint32_t U32(std::span<const uint8_t> b, size_t at) {
  assert(at + 4 <= b.size());
  return static_cast<uint32_t>(b[at]) | (static_cast<uint32_t>(b[at + 1]) << 8) |
         (static_cast<uint32_t>(b[at + 2]) << 16) | (static_cast<uint32_t>(b[at + 3]) << 24);
}
uint64_t U64(std::span<const uint8_t> b, size_t at) {
  return static_cast<uint64_t>(U32(b, at)) | (static_cast<uint64_t>(U32(b, at + 4)) << 32);
}
double F64(std::span<const uint8_t> b, size_t at) { return std::bit_cast<double>(U64(b, at)); }
float F32(std::span<const uint8_t> b, size_t at) { return std::bit_cast<float>(U32(b, at)); }

OculusParse Bad(std::string reason, uint16_t message_id = 0, uint16_t version = 0) {
  OculusParse p;
  p.kind = OculusParse::Kind::kBad;
  p.reason = std::move(reason);
  p.message_id = message_id;
  p.version = version;
  return p;
}

OculusParse NeedMore(size_t needed) {
  OculusParse p;
  p.kind = OculusParse::Kind::kNeedMore;
  p.needed = needed;
  return p;
}

// Decodes a complete simple ping result `m` (exactly 16 + payload size bytes).
OculusParse DecodeSimplePing(std::span<const uint8_t> m, uint16_t version) {
  const PingLayout& at = version == 2 ? kV2 : kV1;
  const uint16_t id = kOculusSimplePingResultId;
  auto bad = [&](const std::string& why) {
    return Bad(StrCat(at.name, " simple ping: ", why), id, version);
  };
  assert(m.size() >= at.bearings);

  const uint8_t data_size = U8(m, at.data_size);
  int bytes_per_sample = 0;
  switch (data_size) {
    case 0:
      bytes_per_sample = 1;
      break;
    case 1:
      bytes_per_sample = 2;
      break;
    case 2:
    case 3:
      return bad(StrCat("data size ", int{data_size}, " (", data_size == 2 ? 24 : 32,
                        "-bit samples, field at +", at.data_size,
                        ") is not supported; only 8- and 16-bit pings can be read"));
    default:
      return bad(StrCat("invalid data size ", int{data_size}, " (field at +", at.data_size,
                        "; 0 = 8 bit, 1 = 16 bit)"));
  }

  const int rows = U16(m, at.n_ranges);
  const int beams = U16(m, at.n_beams);
  if (rows == 0) return bad(StrCat("zero range rows (field at +", at.n_ranges, ")"));
  if (beams == 0 || beams > kOculusMaxBeams) {
    return bad(StrCat("implausible beam count ", beams, " (field at +", at.n_beams,
                      "; expected 1 to ", kOculusMaxBeams, ")"));
  }

  const uint64_t length = m.size();
  const uint64_t bearings_end = at.bearings + 2ull * beams;
  if (bearings_end > length) {
    return bad(StrCat("bearing table of ", beams, " beams ends at +", bearings_end,
                      ", past the end of the ", length, "-byte message"));
  }
  const uint64_t message_size = U32(m, at.message_size);
  if (message_size != length) {
    return bad(StrCat("total message size ", message_size, " (field at +", at.message_size,
                      ") disagrees with the header's 16 + payload size = ", length));
  }
  const uint64_t image_offset = U32(m, at.image_offset);
  const uint64_t image_size = U32(m, at.image_size);
  if (image_offset < bearings_end) {
    return bad(StrCat("image offset ", image_offset, " (field at +", at.image_offset,
                      ") overlaps the header and bearing table, which end at +", bearings_end));
  }
  if (image_offset + image_size > length) {
    return bad(StrCat("image offset ", image_offset, " + image size ", image_size,
                      " runs past the end of the ", length, "-byte message"));
  }
  const uint8_t flags = U8(m, kFlagsAt);
  const bool gain_sent = (flags & kFlagGainSent) != 0;
  const uint64_t row_bytes =
      static_cast<uint64_t>(beams) * bytes_per_sample + (gain_sent ? kRowGainBytes : 0);
  if (image_size != rows * row_bytes) {
    return bad(StrCat("image size ", image_size, " (field at +", at.image_size, ") disagrees with ",
                      rows, " rows x (", beams, " beams x ", bytes_per_sample, " bytes",
                      gain_sent ? " + 4 gain bytes" : "", ") = ", rows * row_bytes));
  }

  const double range_resolution_m = F64(m, at.range_resolution);
  if (!std::isfinite(range_resolution_m) || range_resolution_m <= 0.0 ||
      range_resolution_m > kMaxRangeResolutionM) {
    return bad(StrCat("implausible range resolution ", range_resolution_m, " m (field at +",
                      at.range_resolution, ")"));
  }
  const double sound_speed_mps = F64(m, at.sound_speed);
  if (!std::isfinite(sound_speed_mps) || sound_speed_mps < kMinSoundSpeedMps ||
      sound_speed_mps > kMaxSoundSpeedMps) {
    return bad(StrCat("implausible speed of sound used ", sound_speed_mps, " m/s (field at +",
                      at.sound_speed, ")"));
  }
  double timestamp_s = 0.0;
  if (version == 2) {
    timestamp_s = F64(m, at.ping_start_time);
    if (!std::isfinite(timestamp_s)) {
      return bad(StrCat("ping start time is not a number (field at +", at.ping_start_time, ")"));
    }
  }

  std::vector<double> bearings_deg(beams);
  for (int b = 0; b < beams; ++b) {
    const int centi = I16(m, at.bearings + 2 * b);
    if (std::abs(centi) > kMaxAbsBearingCentiDeg) {
      return bad(StrCat("bearing ", centi / 100.0, " deg of beam ", b, " (at +",
                        at.bearings + 2 * b, ") is outside +-180 deg"));
    }
    bearings_deg[b] = centi / 100.0;
  }
  // The frame model wants ascending bearings; a descending table is accepted and reversed.
  const bool descending = beams > 1 && bearings_deg[1] < bearings_deg[0];
  for (int b = 1; b < beams; ++b) {
    const bool ok =
        descending ? bearings_deg[b] < bearings_deg[b - 1] : bearings_deg[b] > bearings_deg[b - 1];
    if (!ok) {
      return bad(StrCat("bearing table is not monotonic at beam ", b, " (at +", at.bearings + 2 * b,
                        "): ", bearings_deg[b - 1], " then ", bearings_deg[b], " deg"));
    }
  }

  OculusParse p;
  p.kind = OculusParse::Kind::kGood;
  p.consumed = m.size();
  p.message_id = id;
  p.version = version;
  SonarFrame& f = p.frame;
  f.ping_id = U32(m, at.ping_id);
  f.timestamp_s = timestamp_s;
  f.range_start_m = 0.0;
  f.range_resolution_m = range_resolution_m;
  f.sound_speed_mps = sound_speed_mps;
  f.sonar_model = "oculus";
  const double range_demand = F64(m, kRangeDemandAt);
  // V2 sends the range demand as a percentage; V1 as metres only when flag bit 0 is set.
  f.settings.range_m = (version != 2 && (flags & kFlagRangeInMetres) && std::isfinite(range_demand))
                           ? range_demand
                           : rows * range_resolution_m;
  const double gain_demand = F64(m, kGainDemandAt);
  f.settings.gain_pct = std::isfinite(gain_demand) ? gain_demand : 0.0;

  f.image.create(rows, beams, bytes_per_sample == 1 ? CV_8UC1 : CV_16UC1);
  if (gain_sent) p.row_gains.resize(rows);
  const std::span<const uint8_t> image = m.subspan(image_offset, image_size);
  for (int r = 0; r < rows; ++r) {
    std::span<const uint8_t> row = image.subspan(r * row_bytes, row_bytes);
    if (gain_sent) {
      p.row_gains[r] = F32(row, 0);
      row = row.subspan(kRowGainBytes);
    }
    for (int b = 0; b < beams; ++b) {
      const int col = descending ? beams - 1 - b : b;
      if (bytes_per_sample == 1) {
        f.image.at<uint8_t>(r, col) = row[b];
      } else {
        f.image.at<uint16_t>(r, col) = U16(row, 2 * b);
      }
    }
  }
  if (descending) std::reverse(bearings_deg.begin(), bearings_deg.end());
  f.bearings_deg = std::move(bearings_deg);
  return p;
}

}  // namespace

OculusParse ParseOculusMessage(std::span<const uint8_t> bytes) {
  if (bytes.size() >= 2 && U16(bytes, kMagicAt) != kOculusMagic) {
    return Bad(StrCat("oculus id ", Hex16(U16(bytes, kMagicAt)), " (field at +0), expected ",
                      Hex16(kOculusMagic), ": not an Oculus message"));
  }
  if (bytes.size() < kOculusHeaderBytes) return NeedMore(kOculusHeaderBytes);

  const uint16_t id = U16(bytes, kMessageIdAt);
  const uint16_t version = U16(bytes, kVersionAt);
  const uint32_t payload = U32(bytes, kPayloadSizeAt);
  const size_t length = kOculusHeaderBytes + static_cast<size_t>(payload);
  if (id != kOculusSimplePingResultId) {
    OculusParse p;
    p.kind = OculusParse::Kind::kSkip;
    p.consumed = length;
    p.message_id = id;
    p.version = version;
    return p;
  }

  if (version > 2) {
    // A later firmware's layout read as V1 would be garbage that passes for a ping.
    return Bad(StrCat("simple ping: message version ", version,
                      " (field at +8) is not one this reader knows (0 or 1: V1, 2: V2)"),
               id, version);
  }
  const PingLayout& at = version == 2 ? kV2 : kV1;
  if (payload > kOculusMaxSimplePingPayload) {
    return Bad(
        StrCat(at.name, " simple ping: payload size ", payload,
               " bytes (field at +10) is implausible (limit ", kOculusMaxSimplePingPayload, ")"),
        id, version);
  }
  if (length < at.bearings) {
    return Bad(StrCat(at.name, " simple ping: payload size ", payload,
                      " bytes (field at +10) is shorter than the ",
                      at.bearings - kOculusHeaderBytes, " bytes of its fixed fields"),
               id, version);
  }
  if (bytes.size() < length) return NeedMore(length);
  return DecodeSimplePing(bytes.first(length), version);
}

bool LooksLikeOculusLog(std::span<const uint8_t> first_bytes) {
  if (first_bytes.size() < kOculusHeaderBytes) return false;
  return ParseOculusMessage(first_bytes).kind != OculusParse::Kind::kBad;
}

OculusLogReader::OculusLogReader(std::string path, std::ifstream file, uint64_t file_size)
    : path_(std::move(path)), file_(std::move(file)), file_size_(file_size) {}

Result<OculusLogReader> OculusLogReader::Open(const std::string& path) {
  std::error_code ec;
  const std::filesystem::file_status st = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(st)) {
    return Status::NotFound(StrCat(path, ": cannot open Oculus log: no such file"));
  }
  if (!std::filesystem::is_regular_file(st)) {
    return Status::IoError(StrCat(path, ": cannot open Oculus log: not a regular file"));
  }
  const uint64_t size = std::filesystem::file_size(path, ec);
  if (ec) return Status::IoError(StrCat(path, ": cannot read the size: ", ec.message()));
  std::ifstream file(path, std::ios::binary);
  if (!file) {
    return Status::IoError(StrCat(path, ": cannot open Oculus log: ", std::strerror(errno)));
  }

  if (size > 0) {
    std::vector<uint8_t> head(std::min<uint64_t>(size, kOculusHeaderBytes));
    if (!file.read(reinterpret_cast<char*>(head.data()),
                   static_cast<std::streamsize>(head.size()))) {
      return Status::IoError(StrCat(path, ": read failed at byte offset 0"));
    }
    // A short prefix of a valid header is let through: Next() reports it as truncated.
    const OculusParse p = ParseOculusMessage(head);
    if (p.kind == OculusParse::Kind::kBad) {
      return Status::Corruption(StrCat(path, ": not an Oculus log at byte offset 0: ", p.reason));
    }
    file.seekg(0);
  }
  return OculusLogReader(path, std::move(file), size);
}

std::optional<SonarFrame> OculusLogReader::Fail(Status status) {
  status_ = std::move(status);
  done_ = true;
  buffer_.clear();
  buffer_.shrink_to_fit();
  return std::nullopt;
}

std::optional<SonarFrame> OculusLogReader::Next() {
  while (!done_) {
    if (offset_ >= file_size_) {
      done_ = true;
      break;
    }
    const uint64_t remain = file_size_ - offset_;
    const std::string where = StrCat(path_, ": ");
    if (remain < kOculusHeaderBytes) {
      return Fail(Status::Corruption(StrCat(where, "truncated message at byte offset ", offset_,
                                            ": ", remain, " bytes remain, fewer than the ",
                                            kOculusHeaderBytes, "-byte header")));
    }
    auto read = [&](size_t from, size_t count) {
      buffer_.resize(from + count);
      return static_cast<bool>(file_.read(reinterpret_cast<char*>(buffer_.data() + from),
                                          static_cast<std::streamsize>(count)));
    };
    file_.seekg(static_cast<std::streamoff>(offset_));
    if (!read(0, kOculusHeaderBytes)) {
      return Fail(Status::IoError(StrCat(where, "read failed at byte offset ", offset_)));
    }
    OculusParse p = ParseOculusMessage(buffer_);
    if (p.kind == OculusParse::Kind::kNeedMore) {
      assert(p.needed > kOculusHeaderBytes);
      if (p.needed > remain) {
        return Fail(Status::Corruption(StrCat(where, "truncated message at byte offset ", offset_,
                                              ": header says ", p.needed - kOculusHeaderBytes,
                                              " payload bytes, ", remain - kOculusHeaderBytes,
                                              " remain after the header")));
      }
      if (!read(kOculusHeaderBytes, p.needed - kOculusHeaderBytes)) {
        return Fail(
            Status::IoError(StrCat(where, "read failed in the message at byte offset ", offset_)));
      }
      p = ParseOculusMessage(buffer_);
      assert(p.kind != OculusParse::Kind::kNeedMore);
    }
    switch (p.kind) {
      case OculusParse::Kind::kGood:
        offset_ += p.consumed;
        return std::move(p.frame);
      case OculusParse::Kind::kSkip:
        if (p.consumed > remain) {
          return Fail(Status::Corruption(
              StrCat(where, "truncated message (id ", Hex16(p.message_id), ") at byte offset ",
                     offset_, ": header says ", p.consumed - kOculusHeaderBytes, " payload bytes, ",
                     remain - kOculusHeaderBytes, " remain after the header")));
        }
        offset_ += p.consumed;
        break;
      case OculusParse::Kind::kBad:
      case OculusParse::Kind::kNeedMore:  // Unreachable: the whole message was given.
        return Fail(Status::Corruption(
            StrCat(where, "corrupt message at byte offset ", offset_, ": ", p.reason)));
    }
  }
  return std::nullopt;
}

}  // namespace fls
