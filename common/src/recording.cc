#include "fls/common/recording.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

#include <algorithm>
#include <cassert>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>
#include <utility>

#include "fls/common/crc32c.h"
#include "fls/common/image_codec.h"
#include "fls/proto/recording.pb.h"

namespace fls {
namespace {

// Preamble offsets.
constexpr size_t kMajorAt = 8;
constexpr size_t kMinorAt = 10;
constexpr size_t kFlagsAt = 12;
constexpr size_t kPreambleCrcAt = 16;
constexpr size_t kVersionEnd = 12;  // Magic and version: the bytes every major version keeps.
// Record offsets.
constexpr size_t kRecordCrcAt = 4;
constexpr size_t kBodyAt = kRecordingRecordHeaderBytes;

template <typename... Args>
std::string StrCat(const Args&... args) {
  std::ostringstream out;
  (out << ... << args);
  return out.str();
}

std::string Hex32(uint32_t v) {
  std::ostringstream out;
  out << "0x" << std::hex << std::setw(8) << std::setfill('0') << v;
  return out.str();
}

std::string HexBytes(std::span<const uint8_t> b) {
  std::ostringstream out;
  out << std::hex << std::setfill('0');
  for (size_t i = 0; i < b.size(); ++i) out << (i ? " " : "") << std::setw(2) << int{b[i]};
  return out.str();
}

// The shortest text that reads back as the same double.
std::string Num(double v) {
  char buf[32];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), v);
  return ec == std::errc() ? std::string(buf, end) : std::string("?");
}

uint16_t U16(std::span<const uint8_t> b, size_t at) {
  assert(at + 2 <= b.size());
  return static_cast<uint16_t>(b[at] | (b[at + 1] << 8));
}
uint32_t U32(std::span<const uint8_t> b, size_t at) {
  assert(at + 4 <= b.size());
  return static_cast<uint32_t>(b[at]) | (static_cast<uint32_t>(b[at + 1]) << 8) |
         (static_cast<uint32_t>(b[at + 2]) << 16) | (static_cast<uint32_t>(b[at + 3]) << 24);
}
void PutU16(uint8_t* out, uint16_t v) {
  out[0] = static_cast<uint8_t>(v);
  out[1] = static_cast<uint8_t>(v >> 8);
}
void PutU32(uint8_t* out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out[i] = static_cast<uint8_t>(v >> (8 * i));
}

// ---------------------------------------------------------------------------------------------
// Field checks shared by the writer (InvalidArgument) and the parser (kBad): "" when fine, else
// one phrase naming the field.

std::string CheckLatLon(const std::string& field, double lat_deg, double lon_deg) {
  if (!std::isfinite(lat_deg) || std::abs(lat_deg) > 90.0) {
    return StrCat(field, ".lat_deg = ", Num(lat_deg), " is not a latitude in [-90, 90]");
  }
  if (!std::isfinite(lon_deg) || std::abs(lon_deg) > 180.0) {
    return StrCat(field, ".lon_deg = ", Num(lon_deg), " is not a longitude in [-180, 180]");
  }
  return "";
}

// True when `s` is well-formed UTF-8 (no overlong forms, surrogates or code points past U+10FFFF).
bool IsUtf8(const std::string& s) {
  size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<uint8_t>(s[i]);
    size_t n = 0;
    uint32_t cp = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xe0) == 0xc0) {
      n = 1;
      cp = c & 0x1f;
    } else if ((c & 0xf0) == 0xe0) {
      n = 2;
      cp = c & 0x0f;
    } else if ((c & 0xf8) == 0xf0) {
      n = 3;
      cp = c & 0x07;
    } else {
      return false;
    }
    if (s.size() - i <= n) return false;
    for (size_t k = 1; k <= n; ++k) {
      const auto cc = static_cast<uint8_t>(s[i + k]);
      if ((cc & 0xc0) != 0x80) return false;
      cp = (cp << 6) | (cc & 0x3f);
    }
    constexpr uint32_t kMinForLength[] = {0, 0x80, 0x800, 0x10000};
    if (cp < kMinForLength[n] || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) return false;
    i += n + 1;
  }
  return true;
}

std::string TextProblem(const char* field, const std::string& text) {
  return IsUtf8(text) ? "" : StrCat(field, " (", text.size(), " bytes) is not UTF-8 text");
}

std::string HeaderProblem(const RecordingHeader& h) {
  for (const auto& [field, text] :
       {std::pair{"writer", &h.writer}, std::pair{"sonar_model", &h.sonar_model},
        std::pair{"metadata_json", &h.metadata_json}}) {
    std::string problem = TextProblem(field, *text);
    if (!problem.empty()) return problem;
  }
  if (h.mission_origin) {
    std::string problem =
        CheckLatLon("mission_origin", h.mission_origin->lat_deg, h.mission_origin->lon_deg);
    if (!problem.empty()) return problem;
  }
  if (!h.metadata_json.empty()) {
    const size_t first = h.metadata_json.find_first_not_of(" \t\r\n");
    // accept() validates without building a document (no deep recursion, bounded memory).
    if (first == std::string::npos || h.metadata_json[first] != '{' ||
        !nlohmann::json::accept(h.metadata_json)) {
      return StrCat("metadata_json (", h.metadata_json.size(),
                    " bytes) is not a JSON object (nor empty)");
    }
  }
  return "";
}

std::string FrameProblem(const SonarFrame& f) {
  if (std::string problem = TextProblem("sonar_model", f.sonar_model); !problem.empty()) {
    return problem;
  }
  if (f.image.empty()) return "image is empty";
  if (f.image.type() != CV_8UC1 && f.image.type() != CV_16UC1) {
    return StrCat("image type ", f.image.type(), " is neither CV_8UC1 nor CV_16UC1");
  }
  if (f.image.dims != 2) return "image is not two-dimensional";
  if (static_cast<uint32_t>(f.image.rows) > kRecordingMaxRangeSamples) {
    return StrCat("image has ", f.image.rows, " range samples (rows), more than the limit of ",
                  kRecordingMaxRangeSamples);
  }
  if (static_cast<uint32_t>(f.image.cols) > kRecordingMaxBeams) {
    return StrCat("image has ", f.image.cols, " beams (columns), more than the limit of ",
                  kRecordingMaxBeams);
  }
  const uint64_t image_bytes = f.image.total() * f.image.elemSize();
  if (image_bytes >= kRecordingMaxRecordBytes) {
    return StrCat("image is ", image_bytes, " bytes, beyond the record limit of ",
                  kRecordingMaxRecordBytes);
  }
  if (f.bearings_deg.size() != static_cast<size_t>(f.image.cols)) {
    return StrCat("bearings_deg holds ", f.bearings_deg.size(), " bearings for ", f.image.cols,
                  " beams");
  }
  for (size_t b = 0; b < f.bearings_deg.size(); ++b) {
    const double v = f.bearings_deg[b];
    if (!std::isfinite(v) || std::abs(v) > 180.0) {
      return StrCat("bearings_deg[", b, "] = ", Num(v), " is outside [-180, 180]");
    }
    if (b > 0 && !(v > f.bearings_deg[b - 1])) {
      return StrCat("bearings_deg[", b, "] = ", Num(v), " is not greater than bearings_deg[", b - 1,
                    "] = ", Num(f.bearings_deg[b - 1]), " (bearings must ascend)");
    }
  }
  if (!std::isfinite(f.range_resolution_m) || f.range_resolution_m <= 0.0) {
    return StrCat("range_resolution_m = ", Num(f.range_resolution_m), " is not positive");
  }
  if (!std::isfinite(f.range_start_m) || f.range_start_m < 0.0) {
    return StrCat("range_start_m = ", Num(f.range_start_m), " is negative or not finite");
  }
  if (!std::isfinite(f.sound_speed_mps) || f.sound_speed_mps <= 0.0) {
    return StrCat("sound_speed_mps = ", Num(f.sound_speed_mps), " is not positive");
  }
  struct Named {
    const char* name;
    double value;
  };
  const Named finite[] = {
      {"timestamp_s", f.timestamp_s},
      {"mount.lever_x_m", f.mount.lever_x_m},
      {"mount.lever_y_m", f.mount.lever_y_m},
      {"mount.lever_z_m", f.mount.lever_z_m},
      {"mount.pan_deg", f.mount.pan_deg},
      {"mount.tilt_deg", f.mount.tilt_deg},
      {"settings.range_m", f.settings.range_m},
      {"settings.gain_pct", f.settings.gain_pct},
      {"settings.tilt_deg", f.settings.tilt_deg},
  };
  for (const Named& n : finite) {
    if (!std::isfinite(n.value)) return StrCat(n.name, " = ", Num(n.value), " is not finite");
  }
  if (f.nav) {
    const NavSample& n = *f.nav;
    std::string problem = CheckLatLon("nav", n.lat_deg, n.lon_deg);
    if (!problem.empty()) return problem;
    const Named nav_finite[] = {
        {"nav.x_m", n.x_m},
        {"nav.y_m", n.y_m},
        {"nav.heading_deg", n.heading_deg},
        {"nav.speed_mps", n.speed_mps},
        {"nav.depth_m", n.depth_m},
        {"nav.altitude_m", n.altitude_m},
    };
    for (const Named& v : nav_finite) {
      if (!std::isfinite(v.value)) return StrCat(v.name, " = ", Num(v.value), " is not finite");
    }
    const Named stddevs[] = {{"nav.position_stddev_m", n.position_stddev_m},
                             {"nav.heading_stddev_deg", n.heading_stddev_deg}};
    for (const Named& v : stddevs) {
      if (!std::isfinite(v.value) || v.value < 0.0) {
        return StrCat(v.name, " = ", Num(v.value), " is negative or not finite");
      }
    }
    switch (n.source) {
      case NavSource::kNone:
      case NavSource::kDgps:
      case NavSource::kIns:
      case NavSource::kUsbl:
        break;
      default:
        return StrCat("nav.source = ", static_cast<int>(n.source), " is not a known source");
    }
  }
  return "";
}

// ---------------------------------------------------------------------------------------------
// SonarFrame <-> fls.rec.Frame.

void ToProto(const SonarFrame& f, rec::Frame* p) {
  const int bytes_per_sample = f.image.type() == CV_16UC1 ? 2 : 1;
  p->set_ping_id(f.ping_id);
  p->set_timestamp_s(f.timestamp_s);
  p->set_sample_bits(8 * bytes_per_sample);
  p->set_range_samples(f.image.rows);
  p->set_beam_count(f.image.cols);
  std::string* image = p->mutable_image();
  image->resize(static_cast<size_t>(f.image.rows) * f.image.cols * bytes_per_sample);
  char* out = image->data();
  for (int r = 0; r < f.image.rows; ++r) {  // Row by row: the Mat may be a ROI.
    if (bytes_per_sample == 1) {
      std::memcpy(out, f.image.ptr<uint8_t>(r), f.image.cols);
      out += f.image.cols;
    } else {
      const uint16_t* row = f.image.ptr<uint16_t>(r);
      for (int c = 0; c < f.image.cols; ++c) {  // Little-endian whatever the host.
        *out++ = static_cast<char>(row[c] & 0xff);
        *out++ = static_cast<char>(row[c] >> 8);
      }
    }
  }
  p->mutable_bearings_deg()->Assign(f.bearings_deg.begin(), f.bearings_deg.end());
  p->set_range_start_m(f.range_start_m);
  p->set_range_resolution_m(f.range_resolution_m);
  p->set_sound_speed_mps(f.sound_speed_mps);
  rec::Mount* m = p->mutable_mount();
  m->set_lever_x_m(f.mount.lever_x_m);
  m->set_lever_y_m(f.mount.lever_y_m);
  m->set_lever_z_m(f.mount.lever_z_m);
  m->set_pan_deg(f.mount.pan_deg);
  m->set_tilt_deg(f.mount.tilt_deg);
  rec::Settings* s = p->mutable_settings();
  s->set_range_m(f.settings.range_m);
  s->set_gain_pct(f.settings.gain_pct);
  s->set_tilt_deg(f.settings.tilt_deg);
  if (f.nav) {
    const NavSample& n = *f.nav;
    rec::Nav* pn = p->mutable_nav();
    pn->set_lat_deg(n.lat_deg);
    pn->set_lon_deg(n.lon_deg);
    pn->set_x_m(n.x_m);
    pn->set_y_m(n.y_m);
    pn->set_heading_deg(n.heading_deg);
    pn->set_speed_mps(n.speed_mps);
    pn->set_depth_m(n.depth_m);
    pn->set_altitude_m(n.altitude_m);
    pn->set_source(static_cast<rec::NavSource>(n.source));
    pn->set_position_stddev_m(n.position_stddev_m);
    pn->set_heading_stddev_deg(n.heading_stddev_deg);
  }
  p->set_sonar_model(f.sonar_model);
}

// The frame in `p`, or "" and a problem. Sizes are checked before anything is allocated.
std::string FromProto(const rec::Frame& p, SonarFrame* f) {
  const uint32_t bits = p.sample_bits();
  if (bits != 8 && bits != 16) return StrCat("frame sample_bits = ", bits, " is neither 8 nor 16");
  const uint32_t rows = p.range_samples();
  const uint32_t beams = p.beam_count();
  if (rows == 0 || rows > kRecordingMaxRangeSamples) {
    return StrCat("frame range_samples = ", rows, " is outside 1 to ", kRecordingMaxRangeSamples);
  }
  if (beams == 0 || beams > kRecordingMaxBeams) {
    return StrCat("frame beam_count = ", beams, " is outside 1 to ", kRecordingMaxBeams);
  }
  const uint64_t expected = uint64_t{rows} * beams * (bits / 8);
  if (p.image().size() != expected) {
    return StrCat("frame image holds ", p.image().size(), " bytes, ", rows, " range samples x ",
                  beams, " beams x ", bits / 8, " bytes need ", expected);
  }
  if (static_cast<uint64_t>(p.bearings_deg_size()) != beams) {
    return StrCat("frame holds ", p.bearings_deg_size(), " bearings for beam_count = ", beams);
  }
  if (p.has_nav() && !rec::NavSource_IsValid(p.nav().source())) {
    return StrCat("frame nav.source = ", static_cast<int>(p.nav().source()),
                  " is not a known source");
  }

  f->ping_id = p.ping_id();
  f->timestamp_s = p.timestamp_s();
  const int r_count = static_cast<int>(rows);
  const int b_count = static_cast<int>(beams);
  f->image.create(r_count, b_count, bits == 8 ? CV_8UC1 : CV_16UC1);
  const auto* in = reinterpret_cast<const uint8_t*>(p.image().data());
  for (int r = 0; r < r_count; ++r) {
    if (bits == 8) {
      std::memcpy(f->image.ptr<uint8_t>(r), in, beams);
      in += beams;
    } else {
      uint16_t* row = f->image.ptr<uint16_t>(r);
      for (int c = 0; c < b_count; ++c, in += 2) row[c] = static_cast<uint16_t>(in[0] | in[1] << 8);
    }
  }
  f->bearings_deg.assign(p.bearings_deg().begin(), p.bearings_deg().end());
  f->range_start_m = p.range_start_m();
  f->range_resolution_m = p.range_resolution_m();
  f->sound_speed_mps = p.sound_speed_mps();
  f->mount.lever_x_m = p.mount().lever_x_m();
  f->mount.lever_y_m = p.mount().lever_y_m();
  f->mount.lever_z_m = p.mount().lever_z_m();
  f->mount.pan_deg = p.mount().pan_deg();
  f->mount.tilt_deg = p.mount().tilt_deg();
  f->settings.range_m = p.settings().range_m();
  f->settings.gain_pct = p.settings().gain_pct();
  f->settings.tilt_deg = p.settings().tilt_deg();
  if (p.has_nav()) {
    const rec::Nav& pn = p.nav();
    NavSample& n = f->nav.emplace();
    n.lat_deg = pn.lat_deg();
    n.lon_deg = pn.lon_deg();
    n.x_m = pn.x_m();
    n.y_m = pn.y_m();
    n.heading_deg = pn.heading_deg();
    n.speed_mps = pn.speed_mps();
    n.depth_m = pn.depth_m();
    n.altitude_m = pn.altitude_m();
    n.source = static_cast<NavSource>(pn.source());
    n.position_stddev_m = pn.position_stddev_m();
    n.heading_stddev_deg = pn.heading_stddev_deg();
  }
  f->sonar_model = p.sonar_model();
  const std::string problem = FrameProblem(*f);
  return problem.empty() ? "" : "frame " + problem;
}

void ToProto(const RecordingHeader& h, rec::Header* p) {
  p->set_writer(h.writer);
  p->set_sonar_model(h.sonar_model);
  if (h.mission_origin) {
    p->mutable_mission_origin()->set_lat_deg(h.mission_origin->lat_deg);
    p->mutable_mission_origin()->set_lon_deg(h.mission_origin->lon_deg);
  }
  p->set_metadata_json(h.metadata_json);
}

std::string FromProto(const rec::Header& p, RecordingHeader* h) {
  h->writer = p.writer();
  h->sonar_model = p.sonar_model();
  if (p.has_mission_origin()) {
    h->mission_origin = geo::LatLon{p.mission_origin().lat_deg(), p.mission_origin().lon_deg()};
  }
  h->metadata_json = p.metadata_json();
  const std::string problem = HeaderProblem(*h);
  return problem.empty() ? "" : "header " + problem;
}

// ---------------------------------------------------------------------------------------------
// Record framing.

// The framed bytes of `record`: length, CRC-32C over the length and the body, body (encoding
// byte, then the serialized record, raw or zstd). Deterministic for a given record and options.
Result<std::vector<uint8_t>> EncodeRecord(const rec::Record& record,
                                          const RecordingWriterOptions& options) {
  const size_t size = record.ByteSizeLong();
  if (size + 1 > kRecordingMaxRecordBytes) {
    return Status::InvalidArgument(StrCat("the record serializes to ", size,
                                          " bytes, beyond the limit of ",
                                          kRecordingMaxRecordBytes - 1));
  }
  std::vector<uint8_t> serialized(size);
  {
    google::protobuf::io::ArrayOutputStream array(serialized.data(), static_cast<int>(size));
    google::protobuf::io::CodedOutputStream coded(&array);
    coded.SetSerializationDeterministic(true);
    record.SerializeWithCachedSizes(&coded);
    if (coded.HadError()) return Status::InvalidArgument("the record failed to serialize");
  }
  std::span<const uint8_t> payload = serialized;
  std::vector<uint8_t> compressed;
  if (options.compress) {
    auto z = ZstdCompress(serialized, options.zstd_level);
    if (!z.ok()) return z.status();
    compressed = std::move(z).value();
    payload = compressed;
  }
  const size_t body = 1 + payload.size();
  if (body > kRecordingMaxRecordBytes) {
    return Status::InvalidArgument(StrCat(
        "the record body is ", body, " bytes, beyond the limit of ", kRecordingMaxRecordBytes));
  }
  std::vector<uint8_t> out(kBodyAt + body);
  PutU32(out.data(), static_cast<uint32_t>(body));
  out[kBodyAt] =
      static_cast<uint8_t>(options.compress ? RecordEncoding::kZstd : RecordEncoding::kRaw);
  std::copy(payload.begin(), payload.end(), out.begin() + kBodyAt + 1);
  const std::span<const uint8_t> all(out);
  PutU32(out.data() + kRecordCrcAt, Crc32c(all.subspan(kBodyAt), Crc32c(all.first(4))));
  return out;
}

std::vector<uint8_t> EncodePreamble() {
  std::vector<uint8_t> out(kRecordingPreambleBytes, 0);
  std::copy(std::begin(kRecordingMagic), std::end(kRecordingMagic), out.begin());
  PutU16(out.data() + kMajorAt, kRecordingVersionMajor);
  PutU16(out.data() + kMinorAt, kRecordingVersionMinor);
  PutU32(out.data() + kFlagsAt, 0);
  PutU32(out.data() + kPreambleCrcAt, Crc32c(std::span(out).first(kPreambleCrcAt)));
  return out;
}

RecordParse BadRecord(std::string reason) {
  RecordParse p;
  p.kind = RecordParse::Kind::kBad;
  p.reason = std::move(reason);
  return p;
}

const char* TypeName(RecordParse::Type type) {
  switch (type) {
    case RecordParse::Type::kHeader:
      return "Header";
    case RecordParse::Type::kFrame:
      return "Frame";
    case RecordParse::Type::kEnd:
      return "End";
    case RecordParse::Type::kUnknown:
      break;
  }
  return "unknown";
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Pure parsing.

RecordingPreambleParse ParseRecordingPreamble(std::span<const uint8_t> bytes) {
  RecordingPreambleParse p;
  const size_t magic_given = std::min(bytes.size(), sizeof(kRecordingMagic));
  if (!std::equal(bytes.begin(), bytes.begin() + magic_given, std::begin(kRecordingMagic))) {
    p.kind = RecordingPreambleParse::Kind::kBad;
    p.reason =
        StrCat("not an FLS recording: the first bytes are ", HexBytes(bytes.first(magic_given)),
               ", a recording starts with ", HexBytes(kRecordingMagic), " (\"\\x89FLSREC\\n\")");
    return p;
  }
  if (bytes.size() < kVersionEnd) {
    p.needed = bytes.size() < sizeof(kRecordingMagic) ? sizeof(kRecordingMagic) : kVersionEnd;
    return p;
  }
  p.preamble.version_major = U16(bytes, kMajorAt);
  p.preamble.version_minor = U16(bytes, kMinorAt);
  const uint16_t major = p.preamble.version_major;
  if (major != kRecordingVersionMajor) {
    p.kind = major == 0 ? RecordingPreambleParse::Kind::kBad
                        : RecordingPreambleParse::Kind::kUnsupportedVersion;
    p.reason =
        StrCat("recording format version ", major, ".", p.preamble.version_minor, " (bytes 8-11) ",
               major == 0                       ? "is not a valid version"
               : major > kRecordingVersionMajor ? "is newer than this reader"
                                                : "is older than this reader",
               ", which reads versions ", kRecordingVersionMajor, ".x",
               major > kRecordingVersionMajor ? "; read it with a newer fls build" : "");
    return p;
  }
  if (bytes.size() < kRecordingPreambleBytes) {
    p.needed = kRecordingPreambleBytes;
    return p;
  }
  const uint32_t stored = U32(bytes, kPreambleCrcAt);
  const uint32_t computed = Crc32c(bytes.first(kPreambleCrcAt));
  if (stored != computed) {
    p.kind = RecordingPreambleParse::Kind::kBad;
    p.reason = StrCat("preamble checksum mismatch: stored CRC-32C ", Hex32(stored),
                      " (bytes 16-19), computed ", Hex32(computed),
                      " over bytes 0-15: the preamble is damaged");
    return p;
  }
  p.preamble.flags = U32(bytes, kFlagsAt);
  p.kind = RecordingPreambleParse::Kind::kGood;
  return p;
}

bool LooksLikeRecording(std::span<const uint8_t> first_bytes) {
  return first_bytes.size() >= sizeof(kRecordingMagic) &&
         std::equal(std::begin(kRecordingMagic), std::end(kRecordingMagic), first_bytes.begin());
}

RecordParse ParseRecord(std::span<const uint8_t> bytes) {
  RecordParse p;
  if (bytes.size() < kRecordingRecordHeaderBytes) {
    p.needed = kRecordingRecordHeaderBytes;
    return p;
  }
  const uint32_t length = U32(bytes, 0);
  if (length == 0) {
    return BadRecord("record length 0 (field at +0): a body holds at least its encoding byte");
  }
  if (length > kRecordingMaxRecordBytes) {
    return BadRecord(StrCat("record length ", length,
                            " bytes (field at +0) is beyond the limit of ",
                            kRecordingMaxRecordBytes));
  }
  const size_t total = kBodyAt + length;
  if (bytes.size() < total) {
    p.needed = total;
    return p;
  }
  const std::span<const uint8_t> body = bytes.subspan(kBodyAt, length);
  const uint32_t stored = U32(bytes, kRecordCrcAt);
  const uint32_t computed = Crc32c(body, Crc32c(bytes.first(4)));
  if (stored != computed) {
    return BadRecord(StrCat(
        "checksum mismatch: stored CRC-32C ", Hex32(stored), " (field at +4), computed ",
        Hex32(computed), " over the length and the ", length, "-byte body: the record is damaged"));
  }

  std::span<const uint8_t> serialized = body.subspan(1);
  std::vector<uint8_t> decompressed;
  switch (body[0]) {
    case static_cast<uint8_t>(RecordEncoding::kRaw):
      break;
    case static_cast<uint8_t>(RecordEncoding::kZstd): {
      auto z = ZstdDecompress(serialized, kRecordingMaxRecordBytes);
      if (!z.ok()) {
        return BadRecord(StrCat("zstd body (at +", kBodyAt + 1, "): ", z.status().message()));
      }
      decompressed = std::move(z).value();
      serialized = decompressed;
      break;
    }
    default:
      return BadRecord(StrCat("unknown body encoding ", int{body[0]}, " (at +", kBodyAt,
                              "; 0 = raw, 1 = zstd)"));
  }

  rec::Record record;
  if (!record.ParseFromArray(serialized.data(), static_cast<int>(serialized.size()))) {
    return BadRecord(
        StrCat("the ", serialized.size(), "-byte body is not a valid fls.rec.Record protobuf"));
  }
  std::string problem;
  switch (record.record_case()) {
    case rec::Record::kHeader:
      p.type = RecordParse::Type::kHeader;
      problem = FromProto(record.header(), &p.header);
      break;
    case rec::Record::kFrame:
      p.type = RecordParse::Type::kFrame;
      problem = FromProto(record.frame(), &p.frame);
      break;
    case rec::Record::kEnd:
      p.type = RecordParse::Type::kEnd;
      p.end_frame_count = record.end().frame_count();
      break;
    case rec::Record::RECORD_NOT_SET:
      p.type = RecordParse::Type::kUnknown;
      break;
  }
  if (!problem.empty()) return BadRecord(std::move(problem));
  p.kind = RecordParse::Kind::kGood;
  p.consumed = total;
  return p;
}

Status ValidateRecordingFrame(const SonarFrame& frame) {
  const std::string problem = FrameProblem(frame);
  return problem.empty() ? Status::Ok() : Status::InvalidArgument(problem);
}

// ---------------------------------------------------------------------------------------------
// RecordingWriter.

RecordingWriter::RecordingWriter(std::string path, std::ofstream file,
                                 RecordingWriterOptions options)
    : path_(std::move(path)), file_(std::move(file)), options_(options) {}

Result<RecordingWriter> RecordingWriter::Create(const std::string& path,
                                                const RecordingHeader& header,
                                                const RecordingWriterOptions& options) {
  const std::string problem = HeaderProblem(header);
  if (!problem.empty()) {
    return Status::InvalidArgument(StrCat(path, ": recording header refused: ", problem));
  }
  if (options.compress && (options.zstd_level < 1 || options.zstd_level > 19)) {
    return Status::InvalidArgument(
        StrCat(path, ": zstd level ", options.zstd_level, " is outside 1 to 19"));
  }
  rec::Record record;
  ToProto(header, record.mutable_header());
  auto bytes = EncodeRecord(record, options);
  if (!bytes.ok()) return bytes.status().WithContext(path + ": recording header refused");
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) {
    return Status::IoError(StrCat(path, ": cannot create recording: ", std::strerror(errno)));
  }
  RecordingWriter writer(path, std::move(file), options);
  if (Status s = writer.WriteRecord(EncodePreamble()); !s.ok()) return s;
  if (Status s = writer.WriteRecord(*bytes); !s.ok()) return s;
  return writer;
}

Status RecordingWriter::WriteRecord(const std::vector<uint8_t>& record) {
  file_.write(reinterpret_cast<const char*>(record.data()),
              static_cast<std::streamsize>(record.size()));
  file_.flush();
  if (!file_) {
    failed_ = Status::IoError(
        StrCat(path_, ": write failed at byte offset ", offset_, ": ", std::strerror(errno)));
    return failed_;
  }
  offset_ += record.size();
  return Status::Ok();
}

Status RecordingWriter::Append(const SonarFrame& frame) {
  if (closed_) return Status::InvalidArgument(StrCat(path_, ": Append after Close"));
  if (!failed_.ok()) return failed_;
  auto refused = [&](const std::string& why) {
    return Status::InvalidArgument(StrCat(path_, ": frame ", frames_written_, " (ping id ",
                                          frame.ping_id, ") refused: ", why));
  };
  const std::string problem = FrameProblem(frame);
  if (!problem.empty()) return refused(problem);
  rec::Record record;
  ToProto(frame, record.mutable_frame());
  auto bytes = EncodeRecord(record, options_);
  if (!bytes.ok()) return refused(bytes.status().message());
  if (Status s = WriteRecord(*bytes); !s.ok()) return s;
  ++frames_written_;
  return Status::Ok();
}

Status RecordingWriter::Close() {
  if (closed_) return Status::InvalidArgument(StrCat(path_, ": recording closed twice"));
  closed_ = true;
  if (!failed_.ok()) {
    file_.close();
    return failed_;
  }
  rec::Record record;
  record.mutable_end()->set_frame_count(frames_written_);
  auto bytes = EncodeRecord(record, options_);
  assert(bytes.ok());  // A few bytes: cannot exceed a limit.
  if (Status s = WriteRecord(*bytes); !s.ok()) return s;
  file_.close();
  if (file_.fail()) {
    failed_ = Status::IoError(StrCat(path_, ": closing the recording failed after ", offset_,
                                     " bytes: ", std::strerror(errno)));
    return failed_;
  }
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// RecordingReader.

RecordingReader::RecordingReader(std::string path, std::ifstream file, uint64_t file_size)
    : path_(std::move(path)), file_(std::move(file)), file_size_(file_size) {}

Result<RecordingReader> RecordingReader::Open(const std::string& path) {
  std::error_code ec;
  const std::filesystem::file_status st = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(st)) {
    return Status::NotFound(StrCat(path, ": cannot open recording: no such file"));
  }
  if (!std::filesystem::is_regular_file(st)) {
    return Status::IoError(StrCat(path, ": cannot open recording: not a regular file"));
  }
  const uint64_t size = std::filesystem::file_size(path, ec);
  if (ec) return Status::IoError(StrCat(path, ": cannot read the size: ", ec.message()));
  std::ifstream file(path, std::ios::binary);
  if (!file) {
    return Status::IoError(StrCat(path, ": cannot open recording: ", std::strerror(errno)));
  }
  if (size == 0) {
    return Status::Corruption(StrCat(path,
                                     ": not an FLS recording at byte offset 0: the file is "
                                     "empty (a recording starts with a ",
                                     kRecordingPreambleBytes, "-byte preamble)"));
  }

  std::vector<uint8_t> head(std::min<uint64_t>(size, kRecordingPreambleBytes));
  if (!file.read(reinterpret_cast<char*>(head.data()), static_cast<std::streamsize>(head.size()))) {
    return Status::IoError(StrCat(path, ": read failed at byte offset 0"));
  }
  const RecordingPreambleParse pre = ParseRecordingPreamble(head);
  switch (pre.kind) {
    case RecordingPreambleParse::Kind::kGood:
      break;
    case RecordingPreambleParse::Kind::kBad:
      return Status::Corruption(
          StrCat(path, ": unreadable recording at byte offset 0: ", pre.reason));
    case RecordingPreambleParse::Kind::kUnsupportedVersion:
      return Status::InvalidArgument(
          StrCat(path, ": unsupported recording at byte offset 8: ", pre.reason));
    case RecordingPreambleParse::Kind::kNeedMore:
      return Status::Corruption(
          StrCat(path, ": truncated recording at byte offset 0: the file has ", size,
                 " bytes, fewer than its ", kRecordingPreambleBytes, "-byte preamble"));
  }

  RecordingReader reader(path, std::move(file), size);
  reader.preamble_ = pre.preamble;
  reader.offset_ = kRecordingPreambleBytes;
  if (size == kRecordingPreambleBytes) {
    return Status::Corruption(StrCat(path, ": truncated recording at byte offset ", size,
                                     ": the file ends before its Header record"));
  }
  RecordParse p;
  if (Status s = reader.ReadRecord(&p); !s.ok()) return s;
  if (p.type != RecordParse::Type::kHeader) {
    return Status::Corruption(StrCat(path, ": the first record, at byte offset ", reader.offset_,
                                     ", is a", p.type == RecordParse::Type::kUnknown ? "n " : " ",
                                     TypeName(p.type), " record, not the Header record"));
  }
  reader.header_ = std::move(p.header);
  reader.offset_ += p.consumed;
  return reader;
}

Status RecordingReader::ReadRecord(RecordParse* parse) {
  assert(offset_ < file_size_);
  const uint64_t remain = file_size_ - offset_;
  if (remain < kRecordingRecordHeaderBytes) {
    return Status::Corruption(StrCat(path_, ": truncated record at byte offset ", offset_, ": ",
                                     remain, " bytes remain, fewer than its ",
                                     kRecordingRecordHeaderBytes, "-byte header"));
  }
  auto read = [&](size_t from, size_t count) {
    buffer_.resize(from + count);
    return static_cast<bool>(file_.read(reinterpret_cast<char*>(buffer_.data() + from),
                                        static_cast<std::streamsize>(count)));
  };
  file_.clear();
  file_.seekg(static_cast<std::streamoff>(offset_));
  if (!read(0, kRecordingRecordHeaderBytes)) {
    return Status::IoError(StrCat(path_, ": read failed at byte offset ", offset_));
  }
  *parse = ParseRecord(buffer_);
  if (parse->kind == RecordParse::Kind::kNeedMore) {
    assert(parse->needed > kRecordingRecordHeaderBytes);
    if (parse->needed > remain) {
      return Status::Corruption(StrCat(
          path_, ": truncated record at byte offset ", offset_, ": its length field says ",
          parse->needed - kRecordingRecordHeaderBytes, " bytes, ",
          remain - kRecordingRecordHeaderBytes, " remain after its ", kRecordingRecordHeaderBytes,
          "-byte header (the file was cut short, or the length is damaged)"));
    }
    if (!read(kRecordingRecordHeaderBytes, parse->needed - kRecordingRecordHeaderBytes)) {
      return Status::IoError(StrCat(path_, ": read failed in the record at byte offset ", offset_));
    }
    *parse = ParseRecord(buffer_);
    assert(parse->kind != RecordParse::Kind::kNeedMore);
  }
  if (parse->kind != RecordParse::Kind::kGood) {
    return Status::Corruption(
        StrCat(path_, ": corrupt record at byte offset ", offset_, ": ", parse->reason));
  }
  return Status::Ok();
}

std::optional<SonarFrame> RecordingReader::Fail(Status status) {
  status_ = std::move(status);
  done_ = true;
  buffer_.clear();
  buffer_.shrink_to_fit();
  return std::nullopt;
}

std::optional<SonarFrame> RecordingReader::Next() {
  while (!done_) {
    if (offset_ >= file_size_) {
      return Fail(Status::Corruption(
          StrCat(path_, ": truncated recording at byte offset ", offset_, ": the file ends after ",
                 frames_read_,
                 " frames without an End record (the writer crashed or was not closed, or "
                 "the file was cut short)")));
    }
    RecordParse p;
    if (Status s = ReadRecord(&p); !s.ok()) return Fail(std::move(s));
    switch (p.type) {
      case RecordParse::Type::kFrame:
        offset_ += p.consumed;
        ++frames_read_;
        return std::move(p.frame);
      case RecordParse::Type::kUnknown:  // From a newer minor version: skipped.
        offset_ += p.consumed;
        break;
      case RecordParse::Type::kHeader:
        return Fail(Status::Corruption(
            StrCat(path_, ": corrupt recording at byte offset ", offset_,
                   ": a second Header record (a recording has one, at byte offset ",
                   kRecordingPreambleBytes, ")")));
      case RecordParse::Type::kEnd:
        if (p.end_frame_count != frames_read_) {
          return Fail(Status::Corruption(StrCat(
              path_, ": corrupt recording at byte offset ", offset_, ": the End record counts ",
              p.end_frame_count, " frames, ", frames_read_, " were read")));
        }
        if (offset_ + p.consumed != file_size_) {
          return Fail(Status::Corruption(StrCat(
              path_, ": corrupt recording at byte offset ", offset_ + p.consumed, ": ",
              file_size_ - offset_ - p.consumed, " bytes follow the End record (nothing may)")));
        }
        offset_ += p.consumed;
        done_ = true;
        break;
    }
  }
  return std::nullopt;
}

}  // namespace fls
