#include "fls/common/recording.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "fls/common/crc32c.h"
#include "fls/proto/recording.pb.h"

namespace fls {
namespace {

using Bytes = std::vector<uint8_t>;
using Kind = RecordParse::Kind;

// ---------------------------------------------------------------------------------------------
// Helpers.

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// True when `message` says "byte offset <offset>" with no further digits.
bool NamesOffset(const std::string& message, uint64_t offset) {
  const std::string needle = "byte offset " + std::to_string(offset);
  for (size_t at = message.find(needle); at != std::string::npos;
       at = message.find(needle, at + 1)) {
    const size_t end = at + needle.size();
    if (end == message.size() || !std::isdigit(static_cast<unsigned char>(message[end]))) {
      return true;
    }
  }
  return false;
}

void PutU16(Bytes& b, size_t at, uint16_t v) {
  b.at(at) = v & 0xff;
  b.at(at + 1) = v >> 8;
}
void PutU32(Bytes& b, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) b.at(at + i) = static_cast<uint8_t>(v >> (8 * i));
}
uint32_t GetU32(const Bytes& b, size_t at) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(b.at(at + i)) << (8 * i);
  return v;
}

// Frames `body` (encoding byte + payload) as the format says, written apart from the writer.
Bytes FrameBody(const Bytes& body) {
  Bytes out(8);
  PutU32(out, 0, static_cast<uint32_t>(body.size()));
  out.insert(out.end(), body.begin(), body.end());
  const uint32_t crc = Crc32c(std::span(out).subspan(8), Crc32c(std::span(out).first(4)));
  PutU32(out, 4, crc);
  return out;
}

Bytes RawRecord(const std::string& serialized) {
  Bytes body{0};
  body.insert(body.end(), serialized.begin(), serialized.end());
  return FrameBody(body);
}

void FixPreambleCrc(Bytes& file) { PutU32(file, 16, Crc32c(std::span(file).first(16))); }

class TempDir {
 public:
  TempDir() {
    const auto* info = testing::UnitTest::GetInstance()->current_test_info();
    dir_ = std::filesystem::temp_directory_path() /
           ("fls_recording_test_" + std::to_string(::getpid()) + "_" + info->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

 private:
  std::filesystem::path dir_;
};

Bytes ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return Bytes(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void WriteBytes(const std::string& path, std::span<const uint8_t> bytes) {
  // Removed first: on ext4, closing a file truncated on open waits for its data to reach disk.
  std::filesystem::remove(path);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}

RecordingHeader TestHeader() {
  RecordingHeader h;
  h.writer = "fls-sim 0.4.0 (test, \u00e9 \u2192 \U0001d11e)";  // 2-, 3- and 4-byte UTF-8.
  h.sonar_model = "sim-fls-512";
  h.mission_origin = geo::LatLon{43.09876543210987, 5.912345678901234};
  h.metadata_json = R"({"scenario": "harbour", "seed": 42, "mines": [1, 2]})";
  return h;
}

// An 8-bit frame with uneven bearings, a non-continuous image (a ROI) and navigation.
SonarFrame Frame8(uint64_t ping_id) {
  SonarFrame f;
  f.ping_id = ping_id;
  f.timestamp_s = 1000.0 + 0.1 * static_cast<double>(ping_id);
  cv::Mat big(12, 11, CV_8UC1);
  for (int r = 0; r < big.rows; ++r) {
    for (int c = 0; c < big.cols; ++c) {
      big.at<uint8_t>(r, c) = static_cast<uint8_t>(r * 31 + c * 7 + ping_id);
    }
  }
  f.image = big(cv::Rect(2, 1, 5, 9));  // 9 samples x 5 beams.
  f.bearings_deg = {-65.0, -20.125, -0.0, 3.0000000000000004, 64.99};
  f.range_start_m = 0.75;
  f.range_resolution_m = 0.0123456789;
  f.sound_speed_mps = 1491.3;
  f.mount = {0.1, -0.2, 0.35, -0.0, 20.5};
  f.settings = {30.0, 55.5, 20.0};
  NavSample n;
  n.lat_deg = 43.1 + 1e-7 * static_cast<double>(ping_id);
  n.lon_deg = -5.9;
  n.x_m = 12.5;
  n.y_m = -3.25;
  n.heading_deg = 359.999;
  n.speed_mps = 1.5;
  n.depth_m = 4.2;
  n.altitude_m = 3.1;
  n.source = NavSource::kUsbl;
  n.position_stddev_m = 0.8;
  n.heading_stddev_deg = 0.25;
  f.nav = n;
  f.sonar_model = "sim-fls-512";
  return f;
}

// A 16-bit frame without navigation; samples that tell the byte order apart.
SonarFrame Frame16(uint64_t ping_id) {
  SonarFrame f;
  f.ping_id = ping_id;
  f.timestamp_s = -0.0;
  f.image.create(6, 4, CV_16UC1);
  const uint16_t values[] = {0, 1, 0x00ff, 0xff00, 0x1234, 0xfffe, 0xffff, 0x8000};
  for (int r = 0; r < f.image.rows; ++r) {
    for (int c = 0; c < f.image.cols; ++c) {
      f.image.at<uint16_t>(r, c) = values[(r * 4 + c + ping_id) % 8];
    }
  }
  f.bearings_deg = {-180.0, -1e-300, 1e-300, 180.0};
  f.range_start_m = 0.0;
  f.range_resolution_m = 1e-3;
  f.sound_speed_mps = 1500.0;
  f.sonar_model = "oculus";
  return f;
}

bool SameBits(double a, double b) {
  return std::bit_cast<uint64_t>(a) == std::bit_cast<uint64_t>(b);
}

#define EXPECT_SAME_DOUBLE(a, b) \
  EXPECT_TRUE(SameBits((a), (b))) << #a << " = " << (a) << " vs " << #b << " = " << (b)

void ExpectSameFrame(const SonarFrame& want, const SonarFrame& got) {
  EXPECT_EQ(want.ping_id, got.ping_id);
  EXPECT_SAME_DOUBLE(want.timestamp_s, got.timestamp_s);
  ASSERT_EQ(want.image.type(), got.image.type());
  ASSERT_EQ(want.image.rows, got.image.rows);
  ASSERT_EQ(want.image.cols, got.image.cols);
  for (int r = 0; r < want.image.rows; ++r) {
    EXPECT_EQ(0, std::memcmp(want.image.ptr(r), got.image.ptr(r),
                             want.image.cols * want.image.elemSize()))
        << "row " << r;
  }
  ASSERT_EQ(want.bearings_deg.size(), got.bearings_deg.size());
  for (size_t b = 0; b < want.bearings_deg.size(); ++b) {
    EXPECT_SAME_DOUBLE(want.bearings_deg[b], got.bearings_deg[b]);
  }
  EXPECT_SAME_DOUBLE(want.range_start_m, got.range_start_m);
  EXPECT_SAME_DOUBLE(want.range_resolution_m, got.range_resolution_m);
  EXPECT_SAME_DOUBLE(want.sound_speed_mps, got.sound_speed_mps);
  EXPECT_SAME_DOUBLE(want.mount.lever_x_m, got.mount.lever_x_m);
  EXPECT_SAME_DOUBLE(want.mount.lever_y_m, got.mount.lever_y_m);
  EXPECT_SAME_DOUBLE(want.mount.lever_z_m, got.mount.lever_z_m);
  EXPECT_SAME_DOUBLE(want.mount.pan_deg, got.mount.pan_deg);
  EXPECT_SAME_DOUBLE(want.mount.tilt_deg, got.mount.tilt_deg);
  EXPECT_SAME_DOUBLE(want.settings.range_m, got.settings.range_m);
  EXPECT_SAME_DOUBLE(want.settings.gain_pct, got.settings.gain_pct);
  EXPECT_SAME_DOUBLE(want.settings.tilt_deg, got.settings.tilt_deg);
  ASSERT_EQ(want.nav.has_value(), got.nav.has_value());
  if (want.nav) {
    const NavSample& a = *want.nav;
    const NavSample& b = *got.nav;
    EXPECT_SAME_DOUBLE(a.lat_deg, b.lat_deg);
    EXPECT_SAME_DOUBLE(a.lon_deg, b.lon_deg);
    EXPECT_SAME_DOUBLE(a.x_m, b.x_m);
    EXPECT_SAME_DOUBLE(a.y_m, b.y_m);
    EXPECT_SAME_DOUBLE(a.heading_deg, b.heading_deg);
    EXPECT_SAME_DOUBLE(a.speed_mps, b.speed_mps);
    EXPECT_SAME_DOUBLE(a.depth_m, b.depth_m);
    EXPECT_SAME_DOUBLE(a.altitude_m, b.altitude_m);
    EXPECT_EQ(a.source, b.source);
    EXPECT_SAME_DOUBLE(a.position_stddev_m, b.position_stddev_m);
    EXPECT_SAME_DOUBLE(a.heading_stddev_deg, b.heading_stddev_deg);
  }
  EXPECT_EQ(want.sonar_model, got.sonar_model);
}

void ExpectSameHeader(const RecordingHeader& want, const RecordingHeader& got) {
  EXPECT_EQ(want.writer, got.writer);
  EXPECT_EQ(want.sonar_model, got.sonar_model);
  ASSERT_EQ(want.mission_origin.has_value(), got.mission_origin.has_value());
  if (want.mission_origin) {
    EXPECT_SAME_DOUBLE(want.mission_origin->lat_deg, got.mission_origin->lat_deg);
    EXPECT_SAME_DOUBLE(want.mission_origin->lon_deg, got.mission_origin->lon_deg);
  }
  EXPECT_EQ(want.metadata_json, got.metadata_json);
}

std::vector<SonarFrame> TestFrames() {
  return {Frame8(1), Frame16(2), Frame8(3), Frame16(std::numeric_limits<uint64_t>::max())};
}

// Writes a recording; returns the byte offset where each record starts (Header, frames, End),
// then the file size.
std::vector<uint64_t> Write(const std::string& path, const RecordingHeader& header,
                            const std::vector<SonarFrame>& frames,
                            const RecordingWriterOptions& options = {}) {
  std::vector<uint64_t> starts{kRecordingPreambleBytes};
  auto writer = RecordingWriter::Create(path, header, options);
  EXPECT_TRUE(writer.ok()) << writer.status().ToString();
  if (!writer.ok()) return starts;
  starts.push_back(writer->bytes_written());
  for (const SonarFrame& f : frames) {
    const Status s = writer->Append(f);
    EXPECT_TRUE(s.ok()) << s.ToString();
    starts.push_back(writer->bytes_written());
  }
  const Status s = writer->Close();
  EXPECT_TRUE(s.ok()) << s.ToString();
  starts.push_back(writer->bytes_written());
  return starts;
}

struct ReadResult {
  Status open;  // The error of Open, if it failed.
  std::vector<SonarFrame> frames;
  Status status;  // The reader's status after the last frame.
};

ReadResult ReadAll(const std::string& path) {
  ReadResult out;
  auto reader = RecordingReader::Open(path);
  if (!reader.ok()) {
    out.open = reader.status();
    return out;
  }
  while (std::optional<SonarFrame> f = reader->Next()) out.frames.push_back(std::move(*f));
  EXPECT_FALSE(reader->Next().has_value()) << "Next() after the end must stay at the end";
  out.status = reader->status();
  return out;
}

// A valid Frame record, to be spoiled by the ParseRecord tests.
rec::Record ValidFrameRecord() {
  rec::Record record;
  rec::Frame* f = record.mutable_frame();
  f->set_ping_id(7);
  f->set_sample_bits(8);
  f->set_range_samples(3);
  f->set_beam_count(2);
  f->set_image(std::string(6, '\x11'));
  f->add_bearings_deg(-10.0);
  f->add_bearings_deg(10.0);
  f->set_range_resolution_m(0.01);
  f->set_sound_speed_mps(1500.0);
  return record;
}

RecordParse ParseSerialized(const rec::Record& record) {
  return ParseRecord(RawRecord(record.SerializeAsString()));
}

// ---------------------------------------------------------------------------------------------
// Round trip and determinism.

TEST(Recording, RoundTripsFramesExactly) {
  const TempDir dir;
  const std::vector<SonarFrame> frames = TestFrames();
  for (const bool compress : {true, false}) {
    SCOPED_TRACE(compress ? "zstd" : "raw");
    const std::string path = dir.Path(compress ? "zstd.flsrec" : "raw.flsrec");
    Write(path, TestHeader(), frames, {.compress = compress});

    auto reader = RecordingReader::Open(path);
    ASSERT_TRUE(reader.ok()) << reader.status().ToString();
    ExpectSameHeader(TestHeader(), reader->header());
    EXPECT_EQ(reader->preamble().version_major, kRecordingVersionMajor);
    EXPECT_EQ(reader->preamble().version_minor, kRecordingVersionMinor);
    for (const SonarFrame& want : frames) {
      std::optional<SonarFrame> got = reader->Next();
      ASSERT_TRUE(got.has_value()) << reader->status().ToString();
      ExpectSameFrame(want, *got);
    }
    EXPECT_FALSE(reader->Next().has_value());
    EXPECT_TRUE(reader->status().ok()) << reader->status().ToString();
    EXPECT_EQ(reader->frames_read(), frames.size());
  }
}

TEST(Recording, CompressesImages) {
  const TempDir dir;
  SonarFrame f = Frame8(1);
  f.image = cv::Mat(400, 256, CV_8UC1, cv::Scalar(17));
  f.bearings_deg.resize(256);
  for (int b = 0; b < 256; ++b) f.bearings_deg[b] = -64.0 + 0.5 * b;
  const auto zstd = Write(dir.Path("z.flsrec"), TestHeader(), {f});
  const auto raw = Write(dir.Path("r.flsrec"), TestHeader(), {f}, {.compress = false});
  EXPECT_LT(zstd.back() * 10, raw.back());
  EXPECT_GT(raw.back(), 400u * 256u);
}

TEST(Recording, WritesIdenticalBytesForIdenticalInput) {
  const TempDir dir;
  for (const bool compress : {true, false}) {
    Write(dir.Path("a.flsrec"), TestHeader(), TestFrames(), {.compress = compress});
    Write(dir.Path("b.flsrec"), TestHeader(), TestFrames(), {.compress = compress});
    const Bytes a = ReadBytes(dir.Path("a.flsrec"));
    EXPECT_GT(a.size(), kRecordingPreambleBytes);
    EXPECT_EQ(a, ReadBytes(dir.Path("b.flsrec")));
  }
}

TEST(Recording, EmptyRecordingYieldsNoFramesAndNoError) {
  const TempDir dir;
  const std::string path = dir.Path("empty.flsrec");
  RecordingHeader header;  // All defaults: no origin, no metadata.
  header.writer = "test";
  Write(path, header, {});
  auto reader = RecordingReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  ExpectSameHeader(header, reader->header());
  EXPECT_FALSE(reader->header().mission_origin.has_value());
  EXPECT_FALSE(reader->Next().has_value());
  EXPECT_TRUE(reader->status().ok()) << reader->status().ToString();
}

TEST(Recording, StartsWithTheDocumentedPreamble) {
  const TempDir dir;
  const std::string path = dir.Path("p.flsrec");
  Write(path, TestHeader(), {});
  const Bytes b = ReadBytes(path);
  ASSERT_GE(b.size(), 20u);
  const Bytes want{0x89, 'F', 'L', 'S', 'R', 'E', 'C', '\n', 1, 0, 0, 0, 0, 0, 0, 0};
  EXPECT_EQ(Bytes(b.begin(), b.begin() + 16), want);
  EXPECT_EQ(GetU32(b, 16), Crc32c(std::span(b).first(16)));
  EXPECT_TRUE(LooksLikeRecording(b));
}

TEST(Recording, FramesRecordsAsDocumented) {
  const TempDir dir;
  const std::string path = dir.Path("raw.flsrec");
  const std::vector<uint64_t> starts = Write(path, TestHeader(), {Frame16(3)}, {.compress = false});
  const Bytes b = ReadBytes(path);
  // Record 1 (the frame): u32 length, CRC-32C over the length and the body, body = encoding 0 +
  // the serialized Record.
  const Bytes record(b.begin() + starts[1], b.begin() + starts[2]);
  EXPECT_EQ(GetU32(record, 0), record.size() - 8);
  const Bytes body(record.begin() + 8, record.end());
  EXPECT_EQ(FrameBody(body), record);
  ASSERT_EQ(body[0], 0);
  rec::Record parsed;
  ASSERT_TRUE(parsed.ParseFromArray(body.data() + 1, static_cast<int>(body.size() - 1)));
  ASSERT_TRUE(parsed.has_frame());
  const rec::Frame& f = parsed.frame();
  EXPECT_EQ(f.sample_bits(), 16u);
  EXPECT_EQ(f.range_samples(), 6u);
  EXPECT_EQ(f.beam_count(), 4u);
  // 16-bit samples are little-endian whatever the host: samples (0, 1) and (0, 2) of ping 3
  // are 0x1234 and 0xfffe.
  ASSERT_EQ(f.image().size(), 6u * 4u * 2u);
  EXPECT_EQ(static_cast<uint8_t>(f.image()[2]), 0x34);
  EXPECT_EQ(static_cast<uint8_t>(f.image()[3]), 0x12);
  EXPECT_EQ(static_cast<uint8_t>(f.image()[4]), 0xfe);
  EXPECT_EQ(static_cast<uint8_t>(f.image()[5]), 0xff);
  // The End record counts the frames.
  const Bytes end(b.begin() + starts[2] + 9, b.end());
  ASSERT_TRUE(parsed.ParseFromArray(end.data(), static_cast<int>(end.size())));
  ASSERT_TRUE(parsed.has_end());
  EXPECT_EQ(parsed.end().frame_count(), 1u);
}

// ---------------------------------------------------------------------------------------------
// Damage.

TEST(Recording, TruncationDeliversTheFramesBeforeTheCutAndNamesItsOffset) {
  const TempDir dir;
  const std::string path = dir.Path("full.flsrec");
  const std::vector<SonarFrame> frames = TestFrames();
  const std::vector<uint64_t> starts = Write(path, TestHeader(), frames);
  const Bytes full = ReadBytes(path);
  ASSERT_EQ(full.size(), starts.back());
  const std::string cut_path = dir.Path("cut.flsrec");
  for (size_t cut = 0; cut < full.size(); ++cut) {
    SCOPED_TRACE("cut at " + std::to_string(cut));
    WriteBytes(cut_path, std::span(full).first(cut));
    const ReadResult r = ReadAll(cut_path);
    if (cut < starts[1]) {  // In the preamble or the Header record: Open refuses the file.
      ASSERT_FALSE(r.open.ok());
      EXPECT_EQ(r.open.code(), Status::Code::kCorruption);
      EXPECT_TRUE(NamesOffset(r.open.message(), cut < kRecordingPreambleBytes ? 0 : starts[0]))
          << r.open.message();
      EXPECT_TRUE(Contains(r.open.message(), cut_path)) << r.open.message();
      continue;
    }
    ASSERT_TRUE(r.open.ok()) << r.open.ToString();
    // Frame k is record k + 1 and ends where record k + 2 starts.
    size_t complete = 0;
    while (complete < frames.size() && starts[complete + 2] <= cut) ++complete;
    ASSERT_EQ(r.frames.size(), complete);
    for (size_t k = 0; k < complete; ++k) ExpectSameFrame(frames[k], r.frames[k]);
    const uint64_t damaged = *std::prev(std::upper_bound(starts.begin(), starts.end(), cut));
    EXPECT_EQ(r.status.code(), Status::Code::kCorruption);
    EXPECT_TRUE(NamesOffset(r.status.message(), damaged)) << r.status.message();
    EXPECT_TRUE(Contains(r.status.message(), "truncated")) << r.status.message();
  }
}

TEST(Recording, FlippedByteInARecordIsAChecksumErrorAtThatRecord) {
  const TempDir dir;
  const std::string path = dir.Path("r.flsrec");
  const std::vector<uint64_t> starts = Write(path, TestHeader(), TestFrames());
  Bytes b = ReadBytes(path);
  const uint64_t third = starts[3];  // Record 3 = frame 2.
  b.at(third + 8 + 5) ^= 0x40;       // A byte of its body.
  WriteBytes(path, b);
  const ReadResult r = ReadAll(path);
  ASSERT_TRUE(r.open.ok()) << r.open.ToString();
  ASSERT_EQ(r.frames.size(), 2u);
  ExpectSameFrame(TestFrames()[1], r.frames[1]);
  EXPECT_EQ(r.status.code(), Status::Code::kCorruption);
  EXPECT_TRUE(Contains(r.status.message(), "checksum mismatch")) << r.status.message();
  EXPECT_TRUE(NamesOffset(r.status.message(), third)) << r.status.message();
  EXPECT_TRUE(Contains(r.status.message(), path)) << r.status.message();
}

TEST(Recording, AnyFlippedByteStopsReadingAtTheRecordHoldingIt) {
  const TempDir dir;
  const std::string path = dir.Path("r.flsrec");
  const std::vector<SonarFrame> frames = TestFrames();
  const std::vector<uint64_t> starts = Write(path, TestHeader(), frames);
  const Bytes full = ReadBytes(path);
  const std::string bad_path = dir.Path("bad.flsrec");
  for (size_t at = 0; at < full.size(); ++at) {
    SCOPED_TRACE("byte " + std::to_string(at) + " flipped");
    Bytes b = full;
    b[at] ^= 0x01;
    WriteBytes(bad_path, b);
    const ReadResult r = ReadAll(bad_path);
    if (at < kRecordingPreambleBytes) {
      ASSERT_FALSE(r.open.ok());
      EXPECT_TRUE(NamesOffset(r.open.message(), 0) || NamesOffset(r.open.message(), 8))
          << r.open.message();
      continue;
    }
    if (at < starts[1]) {
      ASSERT_FALSE(r.open.ok());
      EXPECT_TRUE(NamesOffset(r.open.message(), starts[0])) << r.open.message();
      continue;
    }
    ASSERT_TRUE(r.open.ok()) << r.open.ToString();
    const size_t record = std::prev(std::upper_bound(starts.begin(), starts.end(), at)) -
                          starts.begin();  // 1 + frame index, or the End record.
    ASSERT_EQ(r.frames.size(), record - 1);
    EXPECT_EQ(r.status.code(), Status::Code::kCorruption);
    EXPECT_TRUE(NamesOffset(r.status.message(), starts[record])) << r.status.message();
  }
}

TEST(Recording, DroppedRecordIsCaughtByTheEndRecord) {
  const TempDir dir;
  const std::string path = dir.Path("r.flsrec");
  const std::vector<uint64_t> starts = Write(path, TestHeader(), TestFrames());
  Bytes b = ReadBytes(path);
  b.erase(b.begin() + starts[2], b.begin() + starts[3]);  // Frame 1.
  WriteBytes(path, b);
  const ReadResult r = ReadAll(path);
  EXPECT_EQ(r.frames.size(), 3u);
  EXPECT_EQ(r.status.code(), Status::Code::kCorruption);
  EXPECT_TRUE(Contains(r.status.message(), "End record counts 4 frames, 3 were read"))
      << r.status.message();
}

TEST(Recording, ReportsBytesAfterTheEndRecord) {
  const TempDir dir;
  const std::string path = dir.Path("r.flsrec");
  const std::vector<uint64_t> starts = Write(path, TestHeader(), TestFrames());
  Bytes b = ReadBytes(path);
  b.insert(b.end(), {1, 2, 3});
  WriteBytes(path, b);
  const ReadResult r = ReadAll(path);
  EXPECT_EQ(r.frames.size(), 4u);
  EXPECT_TRUE(NamesOffset(r.status.message(), starts.back())) << r.status.message();
  EXPECT_TRUE(Contains(r.status.message(), "3 bytes follow the End record")) << r.status.message();
}

TEST(Recording, UnclosedWriterLeavesFramesThatReadBackThenTruncation) {
  const TempDir dir;
  const std::string path = dir.Path("crash.flsrec");
  uint64_t size = 0;
  {
    auto writer = RecordingWriter::Create(path, TestHeader());
    ASSERT_TRUE(writer.ok());
    ASSERT_TRUE(writer->Append(Frame8(1)).ok());
    ASSERT_TRUE(writer->Append(Frame16(2)).ok());
    size = writer->bytes_written();
    // Each Append is flushed: a reader sees both frames while the writer is still open.
    const ReadResult live = ReadAll(path);
    EXPECT_EQ(live.frames.size(), 2u);
  }  // Destroyed without Close, as after a crash.
  const ReadResult r = ReadAll(path);
  ASSERT_EQ(r.frames.size(), 2u);
  ExpectSameFrame(Frame16(2), r.frames[1]);
  EXPECT_EQ(r.status.code(), Status::Code::kCorruption);
  EXPECT_TRUE(NamesOffset(r.status.message(), size)) << r.status.message();
  EXPECT_TRUE(Contains(r.status.message(), "without an End record")) << r.status.message();
}

// ---------------------------------------------------------------------------------------------
// Foreign files and versions.

TEST(Recording, RefusesRandomBytesAtOffsetZero) {
  const TempDir dir;
  std::mt19937 rng(1234);
  for (int trial = 0; trial < 20; ++trial) {
    Bytes b(1 + rng() % 5000);
    for (uint8_t& v : b) v = static_cast<uint8_t>(rng());
    if (b[0] == kRecordingMagic[0]) b[0] = 0;
    const std::string path = dir.Path("random.bin");
    WriteBytes(path, b);
    auto reader = RecordingReader::Open(path);
    ASSERT_FALSE(reader.ok());
    EXPECT_EQ(reader.status().code(), Status::Code::kCorruption);
    EXPECT_TRUE(NamesOffset(reader.status().message(), 0)) << reader.status().message();
    EXPECT_FALSE(LooksLikeRecording(b));
  }
}

TEST(Recording, RefusesForeignFilesAtOffsetZero) {
  const TempDir dir;
  // An Oculus simple ping header (id 0x4f53, message 0x23, version 2), a PNG, text, an empty
  // file and a lone first byte of the magic.
  const std::vector<std::pair<std::string, Bytes>> files = {
      {"oculus", {0x53, 0x4f, 0, 0, 0, 0, 0x23, 0, 2, 0, 0xb6, 0, 0, 0, 0, 0, 1, 2, 3, 4, 5, 6}},
      {"png", {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 0, 0, 0, 13, 'I', 'H', 'D', 'R'}},
      {"text", {'F', 'L', 'S', 'R', 'E', 'C', ' ', 'v', '1', '\n'}},
      {"empty", {}},
      {"prefix", {0x89}},
  };
  for (const auto& [name, bytes] : files) {
    SCOPED_TRACE(name);
    const std::string path = dir.Path(name);
    WriteBytes(path, bytes);
    auto reader = RecordingReader::Open(path);
    ASSERT_FALSE(reader.ok());
    EXPECT_EQ(reader.status().code(), Status::Code::kCorruption);
    EXPECT_TRUE(NamesOffset(reader.status().message(), 0)) << reader.status().message();
    EXPECT_TRUE(Contains(reader.status().message(), path)) << reader.status().message();
    EXPECT_FALSE(LooksLikeRecording(bytes));
  }
}

TEST(Recording, OpenOfAMissingFileIsNotFound) {
  const TempDir dir;
  auto reader = RecordingReader::Open(dir.Path("nope.flsrec"));
  ASSERT_FALSE(reader.ok());
  EXPECT_EQ(reader.status().code(), Status::Code::kNotFound);
}

TEST(Recording, LooksLikeRecordingNeedsTheWholeMagic) {
  const Bytes magic(std::begin(kRecordingMagic), std::end(kRecordingMagic));
  EXPECT_TRUE(LooksLikeRecording(magic));
  EXPECT_FALSE(LooksLikeRecording(std::span(magic).first(7)));
  Bytes future = magic;
  future.insert(future.end(), {9, 0, 0, 0});  // Major version 9: still a recording.
  EXPECT_TRUE(LooksLikeRecording(future));
}

TEST(Recording, RefusesANewerMajorVersionClearly) {
  const TempDir dir;
  const std::string path = dir.Path("v2.flsrec");
  Write(path, TestHeader(), TestFrames());
  Bytes b = ReadBytes(path);
  PutU16(b, 8, 2);  // Major 2; the preamble CRC is left stale: the version is checked first.
  WriteBytes(path, b);
  auto reader = RecordingReader::Open(path);
  ASSERT_FALSE(reader.ok());
  EXPECT_EQ(reader.status().code(), Status::Code::kInvalidArgument);
  const std::string& m = reader.status().message();
  EXPECT_TRUE(Contains(m, "version 2.0")) << m;
  EXPECT_TRUE(Contains(m, "newer than this reader, which reads versions 1.x")) << m;
  EXPECT_TRUE(NamesOffset(m, 8)) << m;

  const RecordingPreambleParse p = ParseRecordingPreamble(std::span(b).first(12));
  EXPECT_EQ(p.kind, RecordingPreambleParse::Kind::kUnsupportedVersion);
  EXPECT_EQ(p.preamble.version_major, 2);
}

TEST(Recording, ReadsANewerMinorVersionSkippingWhatItDoesNotKnow) {
  const TempDir dir;
  const std::string path = dir.Path("v1_7.flsrec");
  const std::vector<uint64_t> starts = Write(path, TestHeader(), TestFrames(), {.compress = false});
  Bytes b = ReadBytes(path);
  PutU16(b, 10, 7);            // Minor 7.
  PutU32(b, 12, 0x00010000u);  // A flag this reader does not know.
  FixPreambleCrc(b);
  // An unknown field (number 1000) appended to frame 0's Record, and a Record of an unknown
  // kind (field 99) after it.
  const std::string unknown_field = "\xc2\x3e\x03xyz";  // Tag 1000, length-delimited, 3 bytes.
  const std::string unknown_kind = "\x9a\x06\x02hi";    // Tag 99, length-delimited, 2 bytes.
  const std::string frame0(b.begin() + starts[1] + 9, b.begin() + starts[2]);
  Bytes spliced(b.begin(), b.begin() + starts[1]);
  const Bytes frame0_plus = RawRecord(frame0 + unknown_field);
  const Bytes new_kind = RawRecord(unknown_kind);
  spliced.insert(spliced.end(), frame0_plus.begin(), frame0_plus.end());
  spliced.insert(spliced.end(), new_kind.begin(), new_kind.end());
  spliced.insert(spliced.end(), b.begin() + starts[2], b.end());
  WriteBytes(path, spliced);

  auto reader = RecordingReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  EXPECT_EQ(reader->preamble().version_minor, 7);
  EXPECT_EQ(reader->preamble().flags, 0x00010000u);
  std::vector<SonarFrame> got;
  while (auto f = reader->Next()) got.push_back(std::move(*f));
  EXPECT_TRUE(reader->status().ok()) << reader->status().ToString();
  ASSERT_EQ(got.size(), 4u);
  for (size_t k = 0; k < got.size(); ++k) ExpectSameFrame(TestFrames()[k], got[k]);
}

// ---------------------------------------------------------------------------------------------
// The writer's checks.

TEST(RecordingWriter, RefusesInvalidFramesWithoutWritingThem) {
  const TempDir dir;
  const std::string path = dir.Path("w.flsrec");
  auto writer = RecordingWriter::Create(path, TestHeader());
  ASSERT_TRUE(writer.ok()) << writer.status().ToString();
  const uint64_t before = writer->bytes_written();

  struct Case {
    const char* field;
    void (*spoil)(SonarFrame&);
  };
  const Case cases[] = {
      {"bearings_deg holds 4 bearings for 5 beams",
       [](SonarFrame& f) { f.bearings_deg.pop_back(); }},
      {"bearings_deg[2]", [](SonarFrame& f) { f.bearings_deg[2] = -30.0; }},
      {"bearings_deg[4] = 181", [](SonarFrame& f) { f.bearings_deg[4] = 181.0; }},
      {"image type", [](SonarFrame& f) { f.image = cv::Mat(9, 5, CV_32FC1, cv::Scalar(0)); }},
      {"image is empty", [](SonarFrame& f) { f.image = cv::Mat(); }},
      {"range_resolution_m", [](SonarFrame& f) { f.range_resolution_m = 0.0; }},
      {"sound_speed_mps", [](SonarFrame& f) { f.sound_speed_mps = -1.0; }},
      {"timestamp_s = nan", [](SonarFrame& f) { f.timestamp_s = std::nan(""); }},
      {"mount.tilt_deg", [](SonarFrame& f) { f.mount.tilt_deg = INFINITY; }},
      {"nav.lat_deg", [](SonarFrame& f) { f.nav->lat_deg = 91.0; }},
      {"nav.source", [](SonarFrame& f) { f.nav->source = static_cast<NavSource>(9); }},
      {"nav.position_stddev_m", [](SonarFrame& f) { f.nav->position_stddev_m = -0.1; }},
      {"sonar_model (4 bytes) is not UTF-8", [](SonarFrame& f) { f.sonar_model = "ab\xe2\x82"; }},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.field);
    SonarFrame f = Frame8(5);
    c.spoil(f);
    const Status s = writer->Append(f);
    EXPECT_EQ(s.code(), Status::Code::kInvalidArgument);
    EXPECT_TRUE(Contains(s.message(), c.field)) << s.message();
    EXPECT_TRUE(Contains(s.message(), "ping id 5")) << s.message();
    EXPECT_EQ(ValidateRecordingFrame(f).code(), Status::Code::kInvalidArgument);
    EXPECT_EQ(writer->bytes_written(), before);
  }
  SonarFrame huge = Frame8(5);  // 8192 x 4096 x 2 bytes = 64 MiB: over the record limit.
  huge.image = cv::Mat(8192, 4096, CV_16UC1, cv::Scalar(0));
  huge.bearings_deg.resize(4096);
  for (int b = 0; b < 4096; ++b) huge.bearings_deg[b] = -64.0 + b / 32.0;
  const Status too_big = writer->Append(huge);
  EXPECT_EQ(too_big.code(), Status::Code::kInvalidArgument);
  EXPECT_TRUE(Contains(too_big.message(), "beyond the record limit")) << too_big.message();
  EXPECT_EQ(writer->bytes_written(), before);

  ASSERT_TRUE(writer->Append(Frame8(6)).ok());
  ASSERT_TRUE(writer->Close().ok());
  EXPECT_FALSE(writer->Append(Frame8(7)).ok());
  EXPECT_FALSE(writer->Close().ok());

  const ReadResult r = ReadAll(path);
  ASSERT_EQ(r.frames.size(), 1u);
  ExpectSameFrame(Frame8(6), r.frames[0]);
  EXPECT_TRUE(r.status.ok()) << r.status.ToString();
}

TEST(RecordingWriter, RefusesAnInvalidHeaderOrPath) {
  const TempDir dir;
  RecordingHeader h = TestHeader();
  h.metadata_json = "[1, 2]";
  EXPECT_EQ(RecordingWriter::Create(dir.Path("a"), h).status().code(),
            Status::Code::kInvalidArgument);
  h.metadata_json = "{\"unterminated\": ";
  EXPECT_EQ(RecordingWriter::Create(dir.Path("a"), h).status().code(),
            Status::Code::kInvalidArgument);
  h = TestHeader();
  h.mission_origin->lon_deg = 200.0;
  const Status s = RecordingWriter::Create(dir.Path("a"), h).status();
  EXPECT_EQ(s.code(), Status::Code::kInvalidArgument);
  EXPECT_TRUE(Contains(s.message(), "mission_origin.lon_deg")) << s.message();
  const Status io =
      RecordingWriter::Create(dir.Path("no/such/dir/a.flsrec"), TestHeader()).status();
  EXPECT_EQ(io.code(), Status::Code::kIoError);
  EXPECT_TRUE(Contains(io.message(), "no/such/dir/a.flsrec")) << io.message();
}

// ---------------------------------------------------------------------------------------------
// The pure parser.

TEST(ParseRecord, RefusesAnOversizedLengthFromItsHeaderAlone) {
  Bytes head(8, 0);
  PutU32(head, 0, kRecordingMaxRecordBytes + 1);
  const RecordParse p = ParseRecord(head);
  EXPECT_EQ(p.kind, Kind::kBad);
  EXPECT_TRUE(Contains(p.reason, "beyond the limit")) << p.reason;
  PutU32(head, 0, 0);
  EXPECT_EQ(ParseRecord(head).kind, Kind::kBad);
}

TEST(ParseRecord, AsksForTheWholeRecord) {
  const Bytes record = RawRecord(ValidFrameRecord().SerializeAsString());
  for (size_t n = 0; n < record.size(); ++n) {
    const RecordParse p = ParseRecord(std::span(record).first(n));
    ASSERT_EQ(p.kind, Kind::kNeedMore) << n;
    EXPECT_EQ(p.needed, n < 8 ? 8 : record.size()) << n;
  }
  const RecordParse p = ParseRecord(record);
  ASSERT_EQ(p.kind, Kind::kGood) << p.reason;
  EXPECT_EQ(p.type, RecordParse::Type::kFrame);
  EXPECT_EQ(p.consumed, record.size());
  EXPECT_EQ(p.frame.ping_id, 7u);
}

TEST(ParseRecord, RefusesInvalidFieldsBehindAValidChecksum) {
  struct Case {
    const char* reason;
    void (*spoil)(rec::Frame&);
  };
  const Case cases[] = {
      {"sample_bits = 12", [](rec::Frame& f) { f.set_sample_bits(12); }},
      {"range_samples = 0", [](rec::Frame& f) { f.set_range_samples(0); }},
      {"range_samples = 70000", [](rec::Frame& f) { f.set_range_samples(70000); }},
      {"beam_count = 5000", [](rec::Frame& f) { f.set_beam_count(5000); }},
      {"image holds 5 bytes", [](rec::Frame& f) { f.mutable_image()->pop_back(); }},
      {"holds 3 bearings", [](rec::Frame& f) { f.add_bearings_deg(20.0); }},
      {"bearings_deg[1]", [](rec::Frame& f) { f.set_bearings_deg(1, -20.0); }},
      {"range_resolution_m", [](rec::Frame& f) { f.set_range_resolution_m(std::nan("")); }},
      {"nav.source = 7", [](rec::Frame& f) { f.mutable_nav()->set_source(rec::NavSource(7)); }},
      {"nav.lon_deg", [](rec::Frame& f) { f.mutable_nav()->set_lon_deg(-181.0); }},
      // The same bytes read as 16-bit samples are too few.
      {"image holds 6 bytes", [](rec::Frame& f) { f.set_sample_bits(16); }},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.reason);
    rec::Record record = ValidFrameRecord();
    c.spoil(*record.mutable_frame());
    const RecordParse p = ParseSerialized(record);
    EXPECT_EQ(p.kind, Kind::kBad);
    EXPECT_TRUE(Contains(p.reason, c.reason)) << p.reason;
  }

  rec::Record header;
  header.mutable_header()->set_metadata_json("not json");
  EXPECT_TRUE(Contains(ParseSerialized(header).reason, "metadata_json")) << "header";
  header.mutable_header()->set_metadata_json("");
  for (const char* not_utf8 : {"\xc0\xaf", "\xed\xa0\x80", "\xf4\x90\x80\x80", "a\x80"}) {
    header.mutable_header()->set_writer(not_utf8);
    const RecordParse p = ParseSerialized(header);
    EXPECT_EQ(p.kind, Kind::kBad);
    EXPECT_TRUE(Contains(p.reason, "header writer")) << p.reason;
  }

  const RecordParse junk = ParseRecord(RawRecord("\xff\xff\xff"));
  EXPECT_EQ(junk.kind, Kind::kBad);
  EXPECT_TRUE(Contains(junk.reason, "not a valid fls.rec.Record")) << junk.reason;

  const RecordParse encoding = ParseRecord(FrameBody({7, 1, 2}));
  EXPECT_EQ(encoding.kind, Kind::kBad);
  EXPECT_TRUE(Contains(encoding.reason, "unknown body encoding 7")) << encoding.reason;

  const RecordParse zstd = ParseRecord(FrameBody({1, 1, 2, 3, 4, 5}));
  EXPECT_EQ(zstd.kind, Kind::kBad);
  EXPECT_TRUE(Contains(zstd.reason, "zstd")) << zstd.reason;

  // A zstd frame header that claims 1 GiB of content: refused before anything is allocated.
  const Bytes bomb{1, 0x28, 0xb5, 0x2f, 0xfd, 0xe0, 0, 0, 0, 0x40, 0, 0, 0, 0, 0, 0, 0};
  const RecordParse big = ParseRecord(FrameBody(bomb));
  EXPECT_EQ(big.kind, Kind::kBad);
  EXPECT_TRUE(Contains(big.reason, "limit")) << big.reason;
}

TEST(ParseRecord, AnswersAnyInputWithoutCrashing) {
  std::mt19937 rng(99);
  // Valid records of every kind, raw and zstd, mutated behind a recomputed checksum so that the
  // mutations reach zstd, protobuf and the field checks.
  std::vector<Bytes> bodies;
  for (const bool compress : {false, true}) {
    const TempDir dir;
    const std::string path = dir.Path("seed.flsrec");
    const auto starts = Write(path, TestHeader(), TestFrames(), {.compress = compress});
    const Bytes file = ReadBytes(path);
    for (size_t k = 0; k + 1 < starts.size(); ++k) {
      bodies.emplace_back(file.begin() + starts[k] + 8, file.begin() + starts[k + 1]);
    }
  }
  int good = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    Bytes body = bodies[rng() % bodies.size()];
    const int flips = 1 + rng() % 4;
    for (int i = 0; i < flips; ++i) body[rng() % body.size()] = static_cast<uint8_t>(rng());
    if (rng() % 4 == 0) body.resize(1 + rng() % body.size());
    const RecordParse p = ParseRecord(FrameBody(body));
    ASSERT_NE(p.kind, Kind::kNeedMore);
    if (p.kind == Kind::kGood) {
      ++good;
      if (p.type == RecordParse::Type::kFrame) {
        EXPECT_TRUE(ValidateRecordingFrame(p.frame).ok());
      }
    } else {
      EXPECT_FALSE(p.reason.empty());
    }
  }
  EXPECT_GT(good, 0);  // Some mutations (image bytes) leave a valid record.
  for (int trial = 0; trial < 2000; ++trial) {
    Bytes b(rng() % 64);
    for (uint8_t& v : b) v = static_cast<uint8_t>(rng());
    const RecordParse p = ParseRecord(b);
    if (p.kind == Kind::kNeedMore) {
      EXPECT_GT(p.needed, b.size());
    }
    const RecordingPreambleParse q = ParseRecordingPreamble(b);
    if (q.kind == RecordingPreambleParse::Kind::kNeedMore) {
      EXPECT_GT(q.needed, b.size());
    }
  }
}

}  // namespace
}  // namespace fls
