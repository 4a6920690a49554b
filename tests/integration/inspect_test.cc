// fls-inspect on real Oculus captures, damaged files and a recording: one JSON line per frame,
// exact figures, the frames before damage, then the file and byte offset on stderr.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "fls/common/recording.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

using Json = nlohmann::json;

constexpr double kBearingTolDeg = 0.01;
constexpr size_t kOculusPingBytes = 182016;  // Each message of the real captures.

const char* const kFrameKeys[] = {"ping_id",
                                  "beams",
                                  "samples",
                                  "range_start_m",
                                  "range_resolution_m",
                                  "range_max_m",
                                  "bearing_min_deg",
                                  "bearing_max_deg",
                                  "sound_speed_mps",
                                  "timestamp_s",
                                  "has_nav",
                                  "format",
                                  "bits",
                                  "sonar_model",
                                  "range_m",
                                  "gain_pct",
                                  "tilt_deg"};
const char* const kNavKeys[] = {"lat_deg", "lon_deg", "x_m", "y_m", "heading_deg", "nav_source"};

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

std::string Exe() { return test::BinDir() + "/fls-inspect"; }

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

// One run of fls-inspect, stdout and stderr apart.
struct InspectRun {
  int exit_code = -1;
  std::string out;
  std::string err;
  std::vector<Json> lines;  // stdout, one parsed JSON value per line (when asked for).
};

InspectRun Inspect(const std::string& args, const std::string& tmp_dir, bool parse_json = true) {
  InspectRun run;
  const std::string err_path = tmp_dir + "/stderr.txt";
  // RunCommand adds 2>&1 after the command: the subshell keeps stderr apart.
  run.exit_code = test::RunCommand("(" + Exe() + " " + args + " 2>'" + err_path + "')", &run.out);
  run.err = ReadBytes(err_path);
  if (!parse_json) return run;
  std::istringstream lines(run.out);
  for (std::string line; std::getline(lines, line);) {
    Json j = Json::parse(line, nullptr, /*allow_exceptions=*/false);
    EXPECT_FALSE(j.is_discarded()) << "not JSON: " << line;
    run.lines.push_back(std::move(j));
  }
  return run;
}

std::string Quote(const std::string& path) { return "'" + path + "'"; }

void ExpectFrameKeys(const Json& line) {
  ASSERT_TRUE(line.is_object()) << line;
  for (const char* key : kFrameKeys) EXPECT_TRUE(line.contains(key)) << key << " in " << line;
  for (const char* key : kNavKeys) {
    EXPECT_EQ(line.contains(key), line.value("has_nav", false)) << key << " in " << line;
  }
}

// A frame for the recording test; `i` makes each one different, odd ones are 16-bit.
SonarFrame MakeFrame(int i) {
  SonarFrame f;
  f.ping_id = 7000 + i;
  f.timestamp_s = 120.0 + 0.1 * i;
  f.image = cv::Mat(64, 24, i % 2 ? CV_16UC1 : CV_8UC1, cv::Scalar(10 + i));
  for (int b = 0; b < f.image.cols; ++b) f.bearings_deg.push_back(-23.0 + 2.0 * b);
  f.range_start_m = 1.0;
  f.range_resolution_m = 0.1;
  f.sound_speed_mps = 1501.25;
  f.settings.range_m = 7.4;
  f.settings.gain_pct = 60.0;
  f.settings.tilt_deg = 20.0;
  f.sonar_model = "sim";
  NavSample nav;
  nav.lat_deg = 48.38123456789012 + 1e-6 * i;
  nav.lon_deg = -4.49876543210987 + 1e-6 * i;
  nav.x_m = 0.1 * i;
  nav.y_m = 1.0 / 3.0 * i;
  nav.heading_deg = 271.5;
  nav.source = i == 0 ? NavSource::kDgps : NavSource::kUsbl;
  f.nav = nav;
  return f;
}

TEST(Inspect, RealOnePingIsOneLineWithExactFigures) {
  FLS_REAL_DATA_OR_SKIP(path, "one_ping_8bit.raw");
  const InspectRun run = Inspect(Quote(path), test::TempDir("inspect"));
  EXPECT_EQ(run.exit_code, 0) << run.err;
  EXPECT_EQ(run.err, "");
  ASSERT_EQ(run.lines.size(), 1u) << run.out;
  const Json& j = run.lines[0];
  ExpectFrameKeys(j);
  EXPECT_EQ(j["format"], "oculus");
  EXPECT_EQ(j["ping_id"], 415323);
  EXPECT_EQ(j["beams"], 256);
  EXPECT_EQ(j["samples"], 703);
  EXPECT_EQ(j["bits"], 8);
  EXPECT_EQ(j["has_nav"], false);
  EXPECT_EQ(j["sonar_model"], "oculus");
  // Exact: the doubles survive the text round trip bit for bit.
  EXPECT_EQ(j["range_resolution_m"].get<double>(), 0.0028421889710794315);
  EXPECT_EQ(j["sound_speed_mps"].get<double>(), 1490.658551265436);
  EXPECT_EQ(j["range_start_m"].get<double>(), 0.0);
  EXPECT_EQ(j["range_max_m"].get<double>(), 0.0028421889710794315 * 703);
  EXPECT_NEAR(j["bearing_min_deg"].get<double>(), -30.0, kBearingTolDeg);
  EXPECT_NEAR(j["bearing_max_deg"].get<double>(), 30.0, kBearingTolDeg);
  EXPECT_EQ(j["range_m"].get<double>(), 2.0);
  EXPECT_EQ(j["gain_pct"].get<double>(), 50.0);
}

TEST(Inspect, RealThreePingsAreThreeLinesInOrder) {
  FLS_REAL_DATA_OR_SKIP(path, "three_pings_8bit.raw");
  const InspectRun run = Inspect(Quote(path), test::TempDir("inspect"));
  EXPECT_EQ(run.exit_code, 0) << run.err;
  ASSERT_EQ(run.lines.size(), 3u) << run.out;
  for (int i = 0; i < 3; ++i) {
    ExpectFrameKeys(run.lines[i]);
    EXPECT_EQ(run.lines[i]["ping_id"], 415323 + i);
    EXPECT_EQ(run.lines[i]["beams"], 256);
    EXPECT_EQ(run.lines[i]["samples"], 703);
  }
}

TEST(Inspect, TruncatedLogPrintsTheWholePingsThenNamesFileAndOffset) {
  FLS_REAL_DATA_OR_SKIP(real, "three_pings_8bit.raw");
  const std::string dir = test::TempDir("inspect");
  const std::string path = dir + "/cut.raw";
  WriteBytes(path, ReadBytes(real).substr(0, kOculusPingBytes + kOculusPingBytes / 2));
  const InspectRun run = Inspect(Quote(path), dir);
  EXPECT_EQ(run.exit_code, 1);
  ASSERT_EQ(run.lines.size(), 1u) << run.out;
  EXPECT_EQ(run.lines[0]["ping_id"], 415323);
  // One line on stderr, naming the file and the offset of the cut message.
  EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
  EXPECT_EQ(run.err.rfind("fls-inspect: ", 0), 0u) << run.err;
  EXPECT_TRUE(Contains(run.err, path)) << run.err;
  EXPECT_TRUE(Contains(run.err, "byte offset 182016:")) << run.err;
}

TEST(Inspect, RandomBytesFailAtOffsetZeroWithNoLines) {
  const std::string dir = test::TempDir("inspect");
  const std::string path = dir + "/noise.bin";
  std::mt19937 rng(42);
  std::string bytes(4096, '\0');
  for (char& c : bytes) c = static_cast<char>(rng() & 0xff);
  bytes[0] = 'N';  // Neither format's first byte, whatever the seed gives.
  WriteBytes(path, bytes);
  const InspectRun run = Inspect(Quote(path), dir);
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_TRUE(run.lines.empty()) << run.out;
  EXPECT_TRUE(Contains(run.err, path + ": not a recording or an Oculus log at byte offset 0"))
      << run.err;
}

TEST(Inspect, MissingFileFailsNamingIt) {
  const std::string dir = test::TempDir("inspect");
  const InspectRun run = Inspect(Quote(dir + "/absent.flsrec"), dir);
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_TRUE(Contains(run.err, dir + "/absent.flsrec")) << run.err;
}

TEST(Inspect, RecordingGivesOneLinePerFrameWithExactNavigation) {
  const std::string dir = test::TempDir("inspect");
  const std::string path = dir + "/mission.flsrec";
  {
    RecordingHeader header;
    header.writer = "inspect_test";
    Result<RecordingWriter> writer = RecordingWriter::Create(path, header);
    ASSERT_OK(writer);
    for (int i = 0; i < 3; ++i) ASSERT_OK(writer->Append(MakeFrame(i)));
    ASSERT_OK(writer->Close());
  }
  const InspectRun run = Inspect(Quote(path), dir);
  EXPECT_EQ(run.exit_code, 0) << run.err;
  ASSERT_EQ(run.lines.size(), 3u) << run.out;
  for (int i = 0; i < 3; ++i) {
    SCOPED_TRACE("frame " + std::to_string(i));
    const SonarFrame want = MakeFrame(i);
    const Json& j = run.lines[i];
    ExpectFrameKeys(j);
    EXPECT_EQ(j["format"], "recording");
    EXPECT_EQ(j["ping_id"], want.ping_id);
    EXPECT_EQ(j["bits"], i % 2 ? 16 : 8);
    EXPECT_EQ(j["beams"], 24);
    EXPECT_EQ(j["samples"], 64);
    EXPECT_EQ(j["has_nav"], true);
    EXPECT_EQ(j["timestamp_s"].get<double>(), want.timestamp_s);
    EXPECT_EQ(j["range_max_m"].get<double>(), want.range_max_m());
    EXPECT_EQ(j["bearing_min_deg"].get<double>(), -23.0);
    EXPECT_EQ(j["bearing_max_deg"].get<double>(), 23.0);
    EXPECT_EQ(j["tilt_deg"].get<double>(), 20.0);
    EXPECT_EQ(j["lat_deg"].get<double>(), want.nav->lat_deg);
    EXPECT_EQ(j["lon_deg"].get<double>(), want.nav->lon_deg);
    EXPECT_EQ(j["y_m"].get<double>(), want.nav->y_m);
    EXPECT_EQ(j["heading_deg"].get<double>(), 271.5);
    EXPECT_EQ(j["nav_source"], i == 0 ? "dgps" : "usbl");
  }
}

TEST(Inspect, CutRecordingPrintsTheFramesBeforeTheCutThenNamesItsOffset) {
  const std::string dir = test::TempDir("inspect");
  const std::string whole = dir + "/whole.flsrec";
  uint64_t two_frames_end = 0;
  {
    Result<RecordingWriter> writer = RecordingWriter::Create(whole, RecordingHeader{});
    ASSERT_OK(writer);
    for (int i = 0; i < 2; ++i) ASSERT_OK(writer->Append(MakeFrame(i)));
    two_frames_end = writer->bytes_written();
    ASSERT_OK(writer->Append(MakeFrame(2)));
    ASSERT_OK(writer->Close());
  }
  const std::string path = dir + "/cut.flsrec";
  WriteBytes(path, ReadBytes(whole).substr(0, two_frames_end + 12));
  const InspectRun run = Inspect(Quote(path), dir);
  EXPECT_EQ(run.exit_code, 1);
  ASSERT_EQ(run.lines.size(), 2u) << run.out;
  EXPECT_EQ(run.lines[1]["ping_id"], 7001);
  EXPECT_TRUE(Contains(run.err, path)) << run.err;
  EXPECT_TRUE(Contains(run.err, "byte offset " + std::to_string(two_frames_end) + ":")) << run.err;
}

TEST(Inspect, SummaryIsOneObjectForTheWholeFile) {
  FLS_REAL_DATA_OR_SKIP(path, "three_pings_8bit.raw");
  const InspectRun run = Inspect("--summary " + Quote(path), test::TempDir("inspect"));
  EXPECT_EQ(run.exit_code, 0) << run.err;
  ASSERT_EQ(run.lines.size(), 1u) << run.out;
  const Json& j = run.lines[0];
  EXPECT_EQ(j["frames"], 3);
  EXPECT_EQ(j["format"], "oculus");
  EXPECT_EQ(j["complete"], true);
  EXPECT_EQ(j["beams"], 256);
  EXPECT_EQ(j["samples"], 703);
  EXPECT_EQ(j["first_ping_id"], 415323);
  EXPECT_EQ(j["last_ping_id"], 415325);
  EXPECT_TRUE(j.contains("duration_s"));
}

TEST(Inspect, UsageErrorsExitTwoWithAReason) {
  const std::string dir = test::TempDir("inspect");
  InspectRun run = Inspect("", dir);
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_TRUE(Contains(run.err, "FILE")) << run.err;
  run = Inspect("--no-such-flag x.raw", dir);
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_TRUE(Contains(run.err, "no-such-flag")) << run.err;
  run = Inspect("a.raw b.raw", dir);
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_FALSE(run.err.empty());
}

TEST(Inspect, AnswersHelpAndVersion) {
  const std::string dir = test::TempDir("inspect");
  InspectRun run = Inspect("--help", dir, /*parse_json=*/false);
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_TRUE(Contains(run.out, "Usage: fls-inspect")) << run.out;
  EXPECT_TRUE(Contains(run.out, "--summary")) << run.out;
  run = Inspect("--version", dir, /*parse_json=*/false);
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_EQ(run.out.rfind("fls-inspect ", 0), 0u) << run.out;
}

}  // namespace
}  // namespace fls
