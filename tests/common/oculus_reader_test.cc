#include "fls/common/oculus_reader.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "fls/testing/oculus_ping.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

using Kind = OculusParse::Kind;
using test::At;
using test::BuildOtherMessage;
using test::BuildSimplePing;
using test::Bytes;
using test::kV1At;
using test::Offsets;
using test::PingSpec;
using test::PutF64;
using test::PutU16;
using test::PutU32;
using test::PutU8;
using test::RowGainOf;
using test::SampleOf;

constexpr double kBearingTolDeg = 1e-9;  // Bearings are exact hundredths of a degree.
constexpr double kFieldTol = 1e-12;      // f64 fields are copied, not computed.

// ---------------------------------------------------------------------------------------------
// Minimal little-endian reads, written apart from the reader's, to check it (the writes and the
// builder of messages are in fls/testing/oculus_ping.h).

uint16_t GetU16(const Bytes& b, size_t at) {
  return static_cast<uint16_t>(b.at(at) | b.at(at + 1) << 8);
}
uint32_t GetU32(const Bytes& b, size_t at) {
  return static_cast<uint32_t>(GetU16(b, at)) | static_cast<uint32_t>(GetU16(b, at + 2)) << 16;
}
double GetF64(const Bytes& b, size_t at) {
  const uint64_t v = static_cast<uint64_t>(GetU32(b, at)) | static_cast<uint64_t>(GetU32(b, at + 4))
                                                                << 32;
  return std::bit_cast<double>(v);
}

Bytes Concat(const std::vector<Bytes>& parts) {
  Bytes out;
  for (const Bytes& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}

// ---------------------------------------------------------------------------------------------
// Files.

Bytes ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return Bytes(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

std::string WriteTemp(const std::string& name, const Bytes& bytes) {
  const std::string path =
      ::testing::TempDir() + "/oculus_reader_test_" + std::to_string(getpid()) + "_" + name;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
  return path;
}

struct ReadOutcome {
  Status open_status;  // Non-OK when Open refused the file.
  std::vector<SonarFrame> frames;
  Status status;  // The reader's status after the last Next().
  const Status& error() const { return open_status.ok() ? status : open_status; }
};

ReadOutcome ReadAll(const std::string& path) {
  ReadOutcome out;
  Result<OculusLogReader> reader = OculusLogReader::Open(path);
  if (!reader.ok()) {
    out.open_status = reader.status();
    return out;
  }
  while (std::optional<SonarFrame> f = reader->Next()) out.frames.push_back(std::move(*f));
  EXPECT_FALSE(reader->Next().has_value()) << "Next() must stay at the end";
  out.status = reader->status();
  return out;
}

// Mirrors the reader over bytes in memory: frames until the end or the first bad message.
struct MemoryOutcome {
  int frames = 0;
  bool damaged = false;
};
MemoryOutcome ParseAll(std::span<const uint8_t> log) {
  MemoryOutcome out;
  size_t at = 0;
  while (at < log.size()) {
    const OculusParse p = ParseOculusMessage(log.subspan(at));
    if (p.kind == Kind::kGood) {
      ++out.frames;
    } else if (p.kind != Kind::kSkip || p.consumed > log.size() - at) {
      out.damaged = true;
      return out;
    }
    at += p.consumed;
  }
  return out;
}

bool SameFrame(const SonarFrame& a, const SonarFrame& b) {
  return a.ping_id == b.ping_id && a.bearings_deg == b.bearings_deg &&
         a.range_resolution_m == b.range_resolution_m && a.sound_speed_mps == b.sound_speed_mps &&
         a.image.type() == b.image.type() && a.image.size() == b.image.size() &&
         cv::norm(a.image, b.image, cv::NORM_INF) == 0.0;
}

// ---------------------------------------------------------------------------------------------
// Real captures.

TEST(OculusReader, ReadsRealOnePingWithExactGeometry) {
  FLS_REAL_DATA_OR_SKIP(path, "one_ping_8bit.raw");
  const Bytes raw = ReadBytes(path);
  ASSERT_EQ(raw.size(), 182016u);
  EXPECT_TRUE(LooksLikeOculusLog(raw));

  // Independent read of the V1 layout; the figures in comments are from a hexdump.
  ASSERT_EQ(GetU16(raw, 6), 0x23);
  ASSERT_NE(GetU16(raw, 8), 2);                    // V1.
  const int rows = GetU16(raw, 106);               // 703
  const int beams = GetU16(raw, 108);              // 256
  const double resolution_m = GetF64(raw, 98);     // 0.0028421889710794315
  const double sound_speed = GetF64(raw, 85);      // 1490.658551265436
  const uint32_t image_offset = GetU32(raw, 110);  // 2048
  ASSERT_EQ(rows, 703);
  ASSERT_EQ(beams, 256);
  ASSERT_EQ(image_offset, 2048u);

  ReadOutcome out = ReadAll(path);
  ASSERT_TRUE(out.error().ok()) << out.error().ToString();
  ASSERT_EQ(out.frames.size(), 1u);
  const SonarFrame& f = out.frames[0];
  EXPECT_EQ(f.samples(), 703);
  EXPECT_EQ(f.beams(), 256);
  EXPECT_EQ(f.image.type(), CV_8UC1);
  EXPECT_EQ(f.ping_id, 415323u);
  EXPECT_NEAR(f.range_resolution_m, 0.0028421889710794315, kFieldTol);
  EXPECT_EQ(f.range_resolution_m, resolution_m);
  EXPECT_NEAR(f.sound_speed_mps, 1490.658551265436, kFieldTol);
  EXPECT_EQ(f.sound_speed_mps, sound_speed);
  EXPECT_EQ(f.range_start_m, 0.0);
  EXPECT_NEAR(f.range_max_m(), 703 * 0.0028421889710794315, kFieldTol);
  EXPECT_DOUBLE_EQ(f.settings.range_m, 2.0);  // Range demand in metres (flags bit 0).
  EXPECT_DOUBLE_EQ(f.settings.gain_pct, 50.0);
  EXPECT_EQ(f.sonar_model, "oculus");
  EXPECT_FALSE(f.nav.has_value());

  ASSERT_EQ(f.bearings_deg.size(), 256u);
  EXPECT_NEAR(f.bearings_deg.front(), -30.0, kBearingTolDeg);
  EXPECT_NEAR(f.bearings_deg.back(), 30.0, kBearingTolDeg);
  for (int b = 0; b < beams; ++b) {
    EXPECT_NEAR(f.bearings_deg[b], static_cast<int16_t>(GetU16(raw, 122 + 2 * b)) / 100.0,
                kBearingTolDeg);
  }
  // Uneven spacing, as the doc warns: 0.26 deg at the edges, 0.22 deg at the centre.
  EXPECT_NEAR(f.bearings_deg[1] - f.bearings_deg[0], 0.26, kBearingTolDeg);
  EXPECT_NEAR(f.bearings_deg[128] - f.bearings_deg[127], 0.22, kBearingTolDeg);

  int mismatches = 0;
  for (int r = 0; r < rows; ++r) {
    for (int b = 0; b < beams; ++b) {
      mismatches += f.image.at<uint8_t>(r, b) != raw[image_offset + r * beams + b];
    }
  }
  EXPECT_EQ(mismatches, 0);
}

TEST(OculusReader, ReadsThreeRealPingsAndFirstEqualsOnePing) {
  FLS_REAL_DATA_OR_SKIP(one, "one_ping_8bit.raw");
  FLS_REAL_DATA_OR_SKIP(three, "three_pings_8bit.raw");
  const ReadOutcome a = ReadAll(one);
  const ReadOutcome b = ReadAll(three);
  ASSERT_TRUE(b.error().ok()) << b.error().ToString();
  ASSERT_EQ(a.frames.size(), 1u);
  ASSERT_EQ(b.frames.size(), 3u);
  EXPECT_TRUE(SameFrame(a.frames[0], b.frames[0]));
  EXPECT_EQ(b.frames[0].ping_id, 415323u);
  EXPECT_EQ(b.frames[1].ping_id, 415324u);
  EXPECT_EQ(b.frames[2].ping_id, 415325u);
  EXPECT_FALSE(SameFrame(b.frames[0], b.frames[1])) << "consecutive pings should differ";
  for (const SonarFrame& f : b.frames) {
    EXPECT_EQ(f.bearings_deg, a.frames[0].bearings_deg);
    EXPECT_EQ(f.range_resolution_m, a.frames[0].range_resolution_m);
  }
}

TEST(OculusReader, TruncatedRealLogDeliversWholePingsAndNamesTheOffset) {
  FLS_REAL_DATA_OR_SKIP(path, "three_pings_8bit.raw");
  const Bytes raw = ReadBytes(path);
  constexpr size_t kMessage = 182016;
  ASSERT_EQ(raw.size(), 3 * kMessage);
  std::vector<size_t> cuts = {0,
                              1,
                              2,
                              15,
                              16,
                              17,
                              52,
                              121,
                              122,
                              633,
                              634,
                              2047,
                              2048,
                              2049,
                              kMessage - 1,
                              kMessage,
                              kMessage + 1,
                              kMessage + 16,
                              2 * kMessage + 100,
                              3 * kMessage - 1};
  std::mt19937 rng(7);
  for (int i = 0; i < 20; ++i) cuts.push_back(rng() % raw.size());
  for (size_t cut : cuts) {
    SCOPED_TRACE("cut at " + std::to_string(cut));
    const std::string tmp = WriteTemp("cut_real.raw", Bytes(raw.begin(), raw.begin() + cut));
    const ReadOutcome out = ReadAll(tmp);
    ASSERT_TRUE(out.open_status.ok()) << out.open_status.ToString();
    EXPECT_EQ(out.frames.size(), cut / kMessage);
    if (cut % kMessage == 0) {
      EXPECT_TRUE(out.status.ok()) << out.status.ToString();
    } else {
      const std::string& msg = out.status.message();
      EXPECT_EQ(out.status.code(), Status::Code::kCorruption);
      EXPECT_NE(msg.find(tmp), std::string::npos) << msg;
      EXPECT_NE(msg.find("truncated message at byte offset " +
                         std::to_string(cut / kMessage * kMessage) + ":"),
                std::string::npos)
          << msg;
    }
    std::filesystem::remove(tmp);
  }
}

TEST(OculusReader, TruncationMessageGivesPayloadAndRemainingBytes) {
  FLS_REAL_DATA_OR_SKIP(path, "three_pings_8bit.raw");
  const Bytes raw = ReadBytes(path);
  const std::string tmp = WriteTemp("cut_msg.raw", Bytes(raw.begin(), raw.begin() + 182016 + 136));
  const ReadOutcome out = ReadAll(tmp);
  EXPECT_EQ(out.frames.size(), 1u);
  EXPECT_EQ(out.status.message(), tmp +
                                      ": truncated message at byte offset 182016: header says "
                                      "182000 payload bytes, 120 remain after the header");
  std::filesystem::remove(tmp);
}

TEST(OculusReader, RandomlyMutatedRealLogNeverCrashesAndReportsAnOffset) {
  FLS_REAL_DATA_OR_SKIP(path, "three_pings_8bit.raw");
  const Bytes raw = ReadBytes(path);
  constexpr size_t kMessage = 182016;
  std::mt19937 rng(1234);
  int damaged = 0;
  for (int i = 0; i < 400; ++i) {
    Bytes log = raw;
    const int n = 1 + static_cast<int>(rng() % 8);
    for (int k = 0; k < n; ++k) {
      // Half the mutations land in a header or bearing table, where they matter most.
      const size_t pos = (rng() % 2) ? (rng() % 3) * kMessage + rng() % 640 : rng() % log.size();
      log[pos] = static_cast<uint8_t>(rng());
    }
    if (i % 40 == 0) {
      const std::string tmp = WriteTemp("mutated.raw", log);
      const ReadOutcome out = ReadAll(tmp);
      EXPECT_LE(out.frames.size(), 3u);
      if (!out.error().ok()) {
        EXPECT_NE(out.error().message().find(tmp), std::string::npos);
        EXPECT_NE(out.error().message().find("byte offset "), std::string::npos)
            << out.error().message();
      }
      std::filesystem::remove(tmp);
    }
    const MemoryOutcome mem = ParseAll(log);
    EXPECT_LE(mem.frames, 3);
    damaged += mem.damaged;
  }
  EXPECT_GT(damaged, 0) << "some header mutations should be detected";
}

// ---------------------------------------------------------------------------------------------
// Synthetic messages: every version, sample size and gain option.

class OculusSyntheticPing : public testing::TestWithParam<std::tuple<int, int, bool>> {};

TEST_P(OculusSyntheticPing, DecodesExactly) {
  PingSpec s;
  std::tie(s.version, s.bytes_per_sample, s.gain_sent) = GetParam();
  s.rows = 9;
  s.beams = 6;
  s.bearings = {-6500, -6000, -10, 0, 3333, 6500};
  const Bytes m = BuildSimplePing(s);
  EXPECT_TRUE(LooksLikeOculusLog(m));

  const OculusParse p = ParseOculusMessage(m);
  ASSERT_EQ(p.kind, Kind::kGood) << p.reason;
  EXPECT_EQ(p.consumed, m.size());
  EXPECT_EQ(p.message_id, 0x23);
  EXPECT_EQ(p.version, s.version == 2 ? 2 : 1);
  const SonarFrame& f = p.frame;
  ASSERT_EQ(f.samples(), s.rows);
  ASSERT_EQ(f.beams(), s.beams);
  EXPECT_EQ(f.image.type(), s.bytes_per_sample == 1 ? CV_8UC1 : CV_16UC1);
  for (int r = 0; r < s.rows; ++r) {
    for (int b = 0; b < s.beams; ++b) {
      const int got =
          s.bytes_per_sample == 1 ? f.image.at<uint8_t>(r, b) : f.image.at<uint16_t>(r, b);
      ASSERT_EQ(got, SampleOf(s, r, b)) << "row " << r << " beam " << b;
    }
  }
  ASSERT_EQ(f.bearings_deg.size(), 6u);
  const double expected_bearings[] = {-65.0, -60.0, -0.1, 0.0, 33.33, 65.0};
  for (int b = 0; b < 6; ++b) EXPECT_NEAR(f.bearings_deg[b], expected_bearings[b], kBearingTolDeg);
  EXPECT_EQ(f.ping_id, s.ping_id);
  EXPECT_EQ(f.range_resolution_m, s.range_resolution_m);
  EXPECT_EQ(f.sound_speed_mps, s.sound_speed_mps);
  EXPECT_EQ(f.range_start_m, 0.0);
  EXPECT_EQ(f.settings.gain_pct, s.gain_demand_pct);
  if (s.version == 2) {
    EXPECT_EQ(f.timestamp_s, s.ping_start_time_s);
    EXPECT_NEAR(f.settings.range_m, s.rows * s.range_resolution_m, kFieldTol);  // V2: percent.
  } else {
    EXPECT_EQ(f.timestamp_s, 0.0);  // V1's u32 start time has no documented unit.
    EXPECT_EQ(f.settings.range_m, s.range_demand);
  }
  if (s.gain_sent) {
    ASSERT_EQ(p.row_gains.size(), static_cast<size_t>(s.rows));
    for (int r = 0; r < s.rows; ++r) EXPECT_EQ(p.row_gains[r], RowGainOf(r));
  } else {
    EXPECT_TRUE(p.row_gains.empty());
  }

  // Every strict prefix asks for more bytes; none is taken as a frame or as corrupt.
  for (size_t n = 0; n < m.size(); ++n) {
    const OculusParse q = ParseOculusMessage(std::span(m).first(n));
    ASSERT_EQ(q.kind, Kind::kNeedMore) << "prefix of " << n << " bytes: " << q.reason;
    ASSERT_GT(q.needed, n);
  }
}

INSTANTIATE_TEST_SUITE_P(AllLayouts, OculusSyntheticPing,
                         testing::Combine(testing::Values(1, 2), testing::Values(1, 2),
                                          testing::Bool()),
                         [](const testing::TestParamInfo<std::tuple<int, int, bool>>& info) {
                           return "V" + std::to_string(std::get<0>(info.param)) + "_" +
                                  std::to_string(8 * std::get<1>(info.param)) + "bit_" +
                                  (std::get<2>(info.param) ? "WithGain" : "NoGain");
                         });

TEST(OculusReader, TruncatedSyntheticLogAtEveryByteDeliversWholeMessages) {
  PingSpec a;
  a.version = 2;
  a.bytes_per_sample = 2;
  a.gain_sent = true;
  PingSpec b;
  b.ping_id = 4243;
  const std::vector<Bytes> parts = {BuildSimplePing(a), BuildOtherMessage(0x80, 11),
                                    BuildSimplePing(b)};
  const Bytes log = Concat(parts);
  const size_t end0 = parts[0].size();
  const size_t end1 = end0 + parts[1].size();
  std::string tmp;
  for (size_t cut = 0; cut <= log.size(); ++cut) {
    SCOPED_TRACE("cut at " + std::to_string(cut));
    tmp = WriteTemp("cut_synthetic.raw", Bytes(log.begin(), log.begin() + cut));
    const ReadOutcome out = ReadAll(tmp);
    ASSERT_TRUE(out.open_status.ok()) << out.open_status.ToString();
    const size_t whole = cut < end0 ? 0 : cut < log.size() ? 1 : 2;
    ASSERT_EQ(out.frames.size(), whole);
    const bool at_boundary = cut == 0 || cut == end0 || cut == end1 || cut == log.size();
    if (at_boundary) {
      EXPECT_TRUE(out.status.ok()) << out.status.ToString();
    } else {
      const size_t damaged_at = cut < end0 ? 0 : cut < end1 ? end0 : end1;
      EXPECT_NE(out.status.message().find("byte offset " + std::to_string(damaged_at) + ":"),
                std::string::npos)
          << out.status.message();
    }
  }
  std::filesystem::remove(tmp);
}

TEST(OculusReader, SkipsMessagesWithOtherIds) {
  const OculusParse skip = ParseOculusMessage(BuildOtherMessage(0x80, 37));
  EXPECT_EQ(skip.kind, Kind::kSkip);
  EXPECT_EQ(skip.consumed, 16u + 37u);
  EXPECT_EQ(skip.message_id, 0x80);
  // Only the header is needed to skip.
  const Bytes big = BuildOtherMessage(0x22, 100000);
  EXPECT_EQ(ParseOculusMessage(std::span(big).first(16)).consumed, 100016u);

  PingSpec a;
  PingSpec b;
  b.version = 2;
  b.ping_id = 99;
  const Bytes log =
      Concat({BuildOtherMessage(0x80, 37), BuildSimplePing(a), BuildOtherMessage(0xff, 0),
              BuildOtherMessage(0x15, 61), BuildSimplePing(b), BuildOtherMessage(0x22, 5)});
  EXPECT_TRUE(LooksLikeOculusLog(log));
  const std::string tmp = WriteTemp("skip.raw", log);
  const ReadOutcome out = ReadAll(tmp);
  ASSERT_TRUE(out.error().ok()) << out.error().ToString();
  ASSERT_EQ(out.frames.size(), 2u);
  EXPECT_EQ(out.frames[0].ping_id, a.ping_id);
  EXPECT_EQ(out.frames[1].ping_id, 99u);
  std::filesystem::remove(tmp);
}

TEST(OculusReader, SkippedMessageRunningPastTheEndIsTruncation) {
  PingSpec a;
  Bytes log = Concat({BuildSimplePing(a), BuildOtherMessage(0x80, 50)});
  log.erase(log.end() - 10, log.end());
  const std::string tmp = WriteTemp("skip_cut.raw", log);
  const ReadOutcome out = ReadAll(tmp);
  EXPECT_EQ(out.frames.size(), 1u);
  EXPECT_NE(out.status.message().find("byte offset " + std::to_string(BuildSimplePing(a).size())),
            std::string::npos)
      << out.status.message();
  EXPECT_NE(out.status.message().find("50 payload bytes, 40 remain"), std::string::npos)
      << out.status.message();
  std::filesystem::remove(tmp);
}

TEST(OculusReader, DescendingBearingTableIsReversedToAscending) {
  PingSpec s;
  s.beams = 3;
  s.rows = 2;
  s.bearings = {1000, 0, -1000};
  const OculusParse p = ParseOculusMessage(BuildSimplePing(s));
  ASSERT_EQ(p.kind, Kind::kGood) << p.reason;
  EXPECT_EQ(p.frame.bearings_deg, (std::vector<double>{-10.0, 0.0, 10.0}));
  for (int r = 0; r < s.rows; ++r) {
    for (int b = 0; b < s.beams; ++b) {
      EXPECT_EQ(p.frame.image.at<uint8_t>(r, b), SampleOf(s, r, s.beams - 1 - b));
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Corrupt and foreign input.

TEST(OculusReader, RejectsInconsistentFieldsWithAReason) {
  struct Case {
    const char* name;
    int version;
    void (*mutate)(Bytes&, const Offsets&);
    const char* reason;
  };
  const Case cases[] = {
      {"image size one more", 1,
       [](Bytes& m, const Offsets& at) { PutU32(m, at.image_size, GetU32(m, at.image_size) + 1); },
       "image size"},
      {"image size one less", 2,
       [](Bytes& m, const Offsets& at) { PutU32(m, at.image_size, GetU32(m, at.image_size) - 1); },
       "image size"},
      {"image over bearings", 1,
       [](Bytes& m, const Offsets& at) { PutU32(m, at.image_offset, 100); }, "overlaps"},
      {"image past end", 2,
       [](Bytes& m, const Offsets& at) { PutU32(m, at.image_offset, 0xfffffff0u); }, "runs past"},
      {"zero beams", 1, [](Bytes& m, const Offsets& at) { PutU16(m, at.beams, 0); }, "beam count"},
      {"too many beams", 2, [](Bytes& m, const Offsets& at) { PutU16(m, at.beams, 60000); },
       "beam count"},
      {"zero rows", 1, [](Bytes& m, const Offsets& at) { PutU16(m, at.rows, 0); },
       "zero range rows"},
      {"more rows", 2,
       [](Bytes& m, const Offsets& at) { PutU16(m, at.rows, GetU16(m, at.rows) + 1); },
       "image size"},
      {"24-bit", 1, [](Bytes& m, const Offsets& at) { PutU8(m, at.data_size, 2); },
       "not supported"},
      {"bad data size", 2, [](Bytes& m, const Offsets& at) { PutU8(m, at.data_size, 9); },
       "invalid data size"},
      {"16-bit claimed", 1, [](Bytes& m, const Offsets& at) { PutU8(m, at.data_size, 1); },
       "image size"},
      {"gain flag set", 1, [](Bytes& m, const Offsets&) { PutU8(m, 20, m[20] | 4); }, "image size"},
      {"message size", 2, [](Bytes& m, const Offsets& at) { PutU32(m, at.message_size, 5); },
       "total message size"},
      {"zero resolution", 1, [](Bytes& m, const Offsets& at) { PutF64(m, at.resolution, 0.0); },
       "range resolution"},
      {"nan resolution", 2,
       [](Bytes& m, const Offsets& at) { PutF64(m, at.resolution, std::nan("")); },
       "range resolution"},
      {"zero sound speed", 1, [](Bytes& m, const Offsets& at) { PutF64(m, at.sound_speed, 0.0); },
       "speed of sound"},
      {"nan start time", 2,
       [](Bytes& m, const Offsets& at) { PutF64(m, at.start_time, std::nan("")); }, "start time"},
      {"bearing repeated", 1,
       [](Bytes& m, const Offsets& at) { PutU16(m, at.bearings + 2, GetU16(m, at.bearings)); },
       "not monotonic"},
      {"bearing out of range", 2,
       [](Bytes& m, const Offsets& at) { PutU16(m, at.bearings, static_cast<uint16_t>(-20000)); },
       "outside"},
      {"wrong magic", 1, [](Bytes& m, const Offsets&) { PutU16(m, 0, 0x4f54); },
       "not an Oculus message"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    PingSpec s;
    s.version = c.version;
    Bytes m = BuildSimplePing(s);
    c.mutate(m, At(c.version));
    const OculusParse p = ParseOculusMessage(m);
    ASSERT_EQ(p.kind, Kind::kBad);
    EXPECT_NE(p.reason.find(c.reason), std::string::npos) << p.reason;
  }
}

TEST(OculusReader, RejectsPayloadSizesThatCannotHoldAPing) {
  PingSpec s;
  Bytes m = BuildSimplePing(s);
  PutU32(m, 10, 50);  // V1 fixed fields alone need 106 bytes.
  OculusParse p = ParseOculusMessage(std::span(m).first(16));
  ASSERT_EQ(p.kind, Kind::kBad);
  EXPECT_NE(p.reason.find("shorter than"), std::string::npos) << p.reason;

  PutU32(m, 10, 0xffffffffu);  // Rejected from the header alone, before any allocation.
  p = ParseOculusMessage(std::span(m).first(16));
  ASSERT_EQ(p.kind, Kind::kBad);
  EXPECT_NE(p.reason.find("implausible"), std::string::npos) << p.reason;

  // A payload size smaller than the message really is: the sizes disagree.
  m = BuildSimplePing(s);
  PutU32(m, 10, static_cast<uint32_t>(m.size() - 16 - 3));
  p = ParseOculusMessage(m);
  ASSERT_EQ(p.kind, Kind::kBad);
  EXPECT_NE(p.reason.find("total message size"), std::string::npos) << p.reason;
}

TEST(OculusReader, CorruptMessageAfterGoodOnesStopsWithItsOffset) {
  PingSpec s;
  Bytes bad = BuildSimplePing(s);
  PutU16(bad, kV1At.beams, 0);
  const Bytes good = BuildSimplePing(s);
  const std::string tmp = WriteTemp("corrupt_third.raw", Concat({good, good, bad, good}));
  const ReadOutcome out = ReadAll(tmp);
  EXPECT_EQ(out.frames.size(), 2u);
  EXPECT_EQ(out.status.code(), Status::Code::kCorruption);
  EXPECT_NE(out.status.message().find(tmp + ": corrupt message at byte offset " +
                                      std::to_string(2 * good.size()) + ": "),
            std::string::npos)
      << out.status.message();
  std::filesystem::remove(tmp);
}

TEST(OculusReader, RefusesForeignFileAtOffsetZero) {
  const Bytes png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 0, 0, 0, 13,
                     'I',  'H', 'D', 'R', 0,    0,    1,    0,    0, 0, 1, 0};
  EXPECT_FALSE(LooksLikeOculusLog(png));
  EXPECT_FALSE(LooksLikeOculusLog(std::span(png).first(4)));
  EXPECT_FALSE(ParseOculusMessage(png).reason.empty());
  const std::string tmp = WriteTemp("foreign.png", png);
  const ReadOutcome out = ReadAll(tmp);
  EXPECT_TRUE(out.frames.empty());
  EXPECT_EQ(out.error().code(), Status::Code::kCorruption);
  EXPECT_NE(out.error().message().find(tmp + ": not an Oculus log at byte offset 0"),
            std::string::npos)
      << out.error().message();
  std::filesystem::remove(tmp);
}

TEST(OculusReader, ShortInputIsNotTakenForALog) {
  const Bytes header_start = {0x53, 0x4f, 0, 0};
  EXPECT_FALSE(LooksLikeOculusLog(header_start));  // Needs a whole header to tell.
  EXPECT_EQ(ParseOculusMessage(header_start).kind, Kind::kNeedMore);
  EXPECT_FALSE(LooksLikeOculusLog({}));
}

TEST(OculusReader, RandomBytesNeverCrashAndGiveAClearError) {
  std::mt19937 rng(99);
  for (int i = 0; i < 3000; ++i) {
    Bytes b(rng() % 3000);
    for (uint8_t& x : b) x = static_cast<uint8_t>(rng());
    // Most cases get a valid-looking header so the deeper checks run on random fields.
    if (b.size() >= 16 && i % 4 != 0) {
      PutU16(b, 0, 0x4f53);
      PutU16(b, 6, i % 8 == 1 ? 0x80 : 0x23);
      PutU16(b, 8, static_cast<uint16_t>(i % 3));
      if (i % 2) PutU32(b, 10, static_cast<uint32_t>(b.size() - 16));
    }
    const OculusParse p = ParseOculusMessage(b);
    switch (p.kind) {
      case Kind::kBad:
        EXPECT_FALSE(p.reason.empty());
        break;
      case Kind::kNeedMore:
        EXPECT_GT(p.needed, b.size());
        break;
      case Kind::kSkip:
        EXPECT_GE(p.consumed, 16u);
        break;
      case Kind::kGood:
        EXPECT_LE(p.consumed, b.size());
        EXPECT_EQ(p.frame.bearings_deg.size(), static_cast<size_t>(p.frame.beams()));
        EXPECT_TRUE(std::is_sorted(p.frame.bearings_deg.begin(), p.frame.bearings_deg.end()));
        break;
    }
    (void)LooksLikeOculusLog(b);
  }
  for (int i = 0; i < 5; ++i) {
    Bytes b(1000 + rng() % 5000);
    for (uint8_t& x : b) x = static_cast<uint8_t>(rng());
    b[0] = 0x00;  // Never the magic.
    const std::string tmp = WriteTemp("random.raw", b);
    const ReadOutcome out = ReadAll(tmp);
    EXPECT_TRUE(out.frames.empty());
    EXPECT_NE(out.error().message().find("byte offset 0: oculus id"), std::string::npos)
        << out.error().message();
    std::filesystem::remove(tmp);
  }
}

TEST(OculusReader, EmptyFileHasNoFramesAndNoError) {
  const std::string tmp = WriteTemp("empty.raw", {});
  const ReadOutcome out = ReadAll(tmp);
  EXPECT_TRUE(out.frames.empty());
  EXPECT_TRUE(out.error().ok()) << out.error().ToString();
  std::filesystem::remove(tmp);
}

TEST(OculusReader, MissingFileIsNotFoundNamingThePath) {
  const Result<OculusLogReader> r = OculusLogReader::Open("/nonexistent/dir/ping.raw");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Status::Code::kNotFound);
  EXPECT_NE(r.status().message().find("/nonexistent/dir/ping.raw"), std::string::npos);
}

}  // namespace
}  // namespace fls
