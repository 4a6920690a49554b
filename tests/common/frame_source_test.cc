#include "fls/common/frame_source.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "fls/common/recording.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// A small valid frame with navigation; `i` makes each one different.
SonarFrame MakeFrame(int i) {
  SonarFrame f;
  f.ping_id = 100 + i;
  f.timestamp_s = 10.0 + 0.25 * i;
  f.image = cv::Mat(40, 16, CV_8UC1);
  for (int r = 0; r < f.image.rows; ++r) {
    for (int c = 0; c < f.image.cols; ++c) f.image.at<uint8_t>(r, c) = (r * 7 + c * 3 + i) % 256;
  }
  for (int b = 0; b < f.image.cols; ++b) f.bearings_deg.push_back(-22.5 + 3.0 * b);
  f.range_start_m = 0.5;
  f.range_resolution_m = 0.05;
  f.sound_speed_mps = 1492.5;
  f.settings.range_m = 2.5;
  f.settings.gain_pct = 40.0;
  f.settings.tilt_deg = 15.0;
  f.sonar_model = "test-sonar";
  NavSample nav;
  nav.lat_deg = 43.1234567890123 + 1e-5 * i;
  nav.lon_deg = 5.9876543210987 - 1e-5 * i;
  nav.x_m = 1.5 * i;
  nav.y_m = -2.25 * i;
  nav.heading_deg = 87.5;
  nav.source = NavSource::kIns;
  f.nav = nav;
  return f;
}

// Writes `n` frames (MakeFrame(0..n-1)) to `path`; with `close` false, no End record.
void WriteRecording(const std::string& path, int n, bool close = true) {
  RecordingHeader header;
  header.writer = "frame_source_test";
  header.sonar_model = "test-sonar";
  Result<RecordingWriter> writer = RecordingWriter::Create(path, header);
  ASSERT_OK(writer);
  for (int i = 0; i < n; ++i) ASSERT_OK(writer->Append(MakeFrame(i)));
  if (close) ASSERT_OK(writer->Close());
}

std::vector<SonarFrame> ReadAll(FrameSource& source) {
  std::vector<SonarFrame> frames;
  while (std::optional<SonarFrame> f = source.Next()) frames.push_back(std::move(*f));
  EXPECT_FALSE(source.Next().has_value()) << "Next() must stay at the end";
  return frames;
}

TEST(OpenRecordedSource, ReadsARecordingWithItsNavigation) {
  const std::string path = test::TempDir("frame_source") + "/three.flsrec";
  WriteRecording(path, 3);
  Result<std::unique_ptr<FrameSource>> source = OpenRecordedSource(path);
  ASSERT_OK(source);
  EXPECT_EQ((*source)->Describe(), "recording " + path);
  const std::vector<SonarFrame> frames = ReadAll(**source);
  EXPECT_OK((*source)->status());
  ASSERT_EQ(frames.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    const SonarFrame want = MakeFrame(i);
    const SonarFrame& got = frames[i];
    EXPECT_EQ(got.ping_id, want.ping_id);
    EXPECT_EQ(got.timestamp_s, want.timestamp_s);
    EXPECT_EQ(got.bearings_deg, want.bearings_deg);
    EXPECT_EQ(got.range_resolution_m, want.range_resolution_m);
    ASSERT_EQ(got.image.size(), want.image.size());
    EXPECT_EQ(cv::norm(got.image, want.image, cv::NORM_INF), 0.0);
    ASSERT_TRUE(got.nav.has_value());
    EXPECT_EQ(got.nav->lat_deg, want.nav->lat_deg);
    EXPECT_EQ(got.nav->lon_deg, want.nav->lon_deg);
    EXPECT_EQ(got.nav->source, NavSource::kIns);
  }
}

TEST(OpenRecordedSource, RecordingWithoutEndDeliversFramesThenNamesTheFile) {
  const std::string path = test::TempDir("frame_source") + "/crashed.flsrec";
  WriteRecording(path, 2, /*close=*/false);
  Result<std::unique_ptr<FrameSource>> source = OpenRecordedSource(path);
  ASSERT_OK(source);
  EXPECT_EQ(ReadAll(**source).size(), 2u);
  const Status& status = (*source)->status();
  EXPECT_FALSE(status.ok());
  EXPECT_TRUE(Contains(status.message(), path)) << status.message();
  EXPECT_TRUE(Contains(status.message(), "byte offset")) << status.message();
}

TEST(OpenRecordedSource, ReadsTheRealOnePingOculusLog) {
  FLS_REAL_DATA_OR_SKIP(path, "one_ping_8bit.raw");
  Result<std::unique_ptr<FrameSource>> source = OpenRecordedSource(path);
  ASSERT_OK(source);
  EXPECT_EQ((*source)->Describe(), "Oculus log " + path);
  const std::vector<SonarFrame> frames = ReadAll(**source);
  EXPECT_OK((*source)->status());
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].ping_id, 415323u);
  EXPECT_EQ(frames[0].beams(), 256);
  EXPECT_EQ(frames[0].samples(), 703);
  EXPECT_EQ(frames[0].range_resolution_m, 0.0028421889710794315);
  EXPECT_FALSE(frames[0].nav.has_value());
}

TEST(OpenRecordedSource, ReadsTheRealThreePingOculusLogInOrder) {
  FLS_REAL_DATA_OR_SKIP(path, "three_pings_8bit.raw");
  Result<std::unique_ptr<FrameSource>> source = OpenRecordedSource(path);
  ASSERT_OK(source);
  const std::vector<SonarFrame> frames = ReadAll(**source);
  EXPECT_OK((*source)->status());
  ASSERT_EQ(frames.size(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(frames[i].ping_id, 415323u + i);
}

TEST(OpenRecordedSource, TruncatedOculusLogDeliversWholePingsThenNamesTheOffset) {
  FLS_REAL_DATA_OR_SKIP(real, "three_pings_8bit.raw");
  const std::string path = test::TempDir("frame_source") + "/cut.raw";
  WriteBytes(path, ReadBytes(real).substr(0, 182016 + 5000));
  Result<std::unique_ptr<FrameSource>> source = OpenRecordedSource(path);
  ASSERT_OK(source);
  EXPECT_EQ(ReadAll(**source).size(), 1u);
  const std::string& msg = (*source)->status().message();
  EXPECT_TRUE(Contains(msg, path + ": ")) << msg;
  EXPECT_TRUE(Contains(msg, "byte offset 182016:")) << msg;
}

TEST(OpenRecordedSource, RefusesForeignBytesAtOffsetZeroNamingThePath) {
  const std::string path = test::TempDir("frame_source") + "/notes.txt";
  WriteBytes(path, "These are not the pings you are looking for.\n");
  Result<std::unique_ptr<FrameSource>> source = OpenRecordedSource(path);
  ASSERT_FALSE(source.ok());
  EXPECT_EQ(source.status().code(), Status::Code::kCorruption);
  const std::string& msg = source.status().message();
  EXPECT_EQ(msg.rfind(path + ": not a recording or an Oculus log at byte offset 0: ", 0), 0u)
      << msg;
  // Says what the bytes were and what either format starts with.
  EXPECT_TRUE(Contains(msg, "54 68 65 73")) << msg;  // "Thes".
  EXPECT_TRUE(Contains(msg, "0x4f53")) << msg;
}

TEST(OpenRecordedSource, RefusesAnEmptyFileAtOffsetZero) {
  const std::string path = test::TempDir("frame_source") + "/empty.raw";
  WriteBytes(path, "");
  Result<std::unique_ptr<FrameSource>> source = OpenRecordedSource(path);
  ASSERT_FALSE(source.ok());
  EXPECT_EQ(source.status().message(),
            path + ": not a recording or an Oculus log at byte offset 0: the file is empty");
}

TEST(OpenRecordedSource, ShortPrefixOfARecordingIsReportedAsATruncatedRecording) {
  const std::string path = test::TempDir("frame_source") + "/short.flsrec";
  WriteBytes(path, std::string("\x89"
                               "FLS",
                               4));
  Result<std::unique_ptr<FrameSource>> source = OpenRecordedSource(path);
  ASSERT_FALSE(source.ok());
  EXPECT_TRUE(Contains(source.status().message(), path + ": truncated recording at byte offset 0"))
      << source.status().message();
}

TEST(OpenRecordedSource, MissingFileIsNotFoundNamingThePath) {
  const std::string path = test::TempDir("frame_source") + "/no_such.flsrec";
  Result<std::unique_ptr<FrameSource>> source = OpenRecordedSource(path);
  ASSERT_FALSE(source.ok());
  EXPECT_EQ(source.status().code(), Status::Code::kNotFound);
  EXPECT_TRUE(Contains(source.status().message(), path)) << source.status().message();
}

TEST(OpenRecordedSource, DirectoryIsRefusedNamingThePath) {
  const std::string dir = test::TempDir("frame_source");
  Result<std::unique_ptr<FrameSource>> source = OpenRecordedSource(dir);
  ASSERT_FALSE(source.ok());
  EXPECT_EQ(source.status().code(), Status::Code::kIoError);
  EXPECT_TRUE(Contains(source.status().message(), dir + ": ")) << source.status().message();
}

TEST(OpenRecordedSource, RecordedSourceRefusesToChangeRangeOrTiltWithAReason) {
  const std::string path = test::TempDir("frame_source") + "/one.flsrec";
  WriteRecording(path, 1);
  Result<std::unique_ptr<FrameSource>> source = OpenRecordedSource(path);
  ASSERT_OK(source);
  const Status range = (*source)->SetRange(10.0);
  EXPECT_EQ(range.code(), Status::Code::kUnavailable);
  EXPECT_EQ(range.message(), "recording " + path + " cannot change the sonar's range");
  const Status tilt = (*source)->SetTilt(20.0);
  EXPECT_EQ(tilt.code(), Status::Code::kUnavailable);
  EXPECT_TRUE(Contains(tilt.message(), "tilt")) << tilt.message();
  // Refusing changes nothing: the frame is still there.
  EXPECT_EQ(ReadAll(**source).size(), 1u);
}

}  // namespace
}  // namespace fls
