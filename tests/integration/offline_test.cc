// fls-subsea --offline end to end: real Oculus captures and simulated recordings to mosaics
// with world files.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "fls/testing/test_support.h"

namespace fls {
namespace {

constexpr double kFanToleranceM = 0.02;

std::vector<double> WorldFile(const std::string& path) {
  std::ifstream in(path);
  std::vector<double> v(6, NAN);
  for (double& x : v) in >> x;
  return v;
}

std::string Subsea(const std::string& args) {
  return test::BinDir() + "/fls-subsea --log-level warn " + args;
}

TEST(Offline, RealOculusCaptureGivesAFanOfTheRightSizeInTheLocalFrame) {
  const std::string capture = test::SourceDir() + "/tests/data/oculus/three_pings_8bit.raw";
  if (!std::filesystem::exists(capture)) GTEST_SKIP() << "no capture at " << capture;
  const std::string dir = test::TempDir("offline");
  std::string out;
  ASSERT_EQ(
      test::RunCommand(Subsea("--input " + capture + " --offline --full-fov --out " + dir), &out),
      0)
      << out;
  const cv::Mat png = cv::imread(dir + "/mosaic.png", cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(png.empty());
  ASSERT_EQ(png.channels(), 4);
  const auto w = WorldFile(dir + "/mosaic.pgw");
  const double cell = w[0];
  // The capture: 2 m range, bearings -30..+30 deg, a static sonar at the origin heading north.
  EXPECT_NEAR(png.cols * cell, 2 * 2.0 * std::sin(30.0 * M_PI / 180), kFanToleranceM);
  EXPECT_NEAR(png.rows * cell, 2.0, kFanToleranceM);
  EXPECT_NEAR(w[4] - cell / 2, -1.0, kFanToleranceM);  // Left edge, metres east of the origin.
  EXPECT_NEAR(w[5] + cell / 2, 2.0, kFanToleranceM);   // Top edge, metres north.
  const auto summary = nlohmann::json::parse(std::ifstream(dir + "/offline.json"));
  EXPECT_EQ(summary["frames"], 3);
  EXPECT_EQ(summary["world_file_frame"], "local");
  EXPECT_TRUE(std::filesystem::exists(dir + "/partials/partial_0001.png"));
}

TEST(Offline, RecordsHowEachPingWasPlacedAndWhy) {
  const std::string dir = test::TempDir("offline");
  std::string out;
  ASSERT_EQ(test::RunCommand(test::BinDir() +
                                 "/fls-sim --quiet --scenario transect --frames 20 --beams 128 "
                                 "--samples 256 --out " +
                                 dir + "/t.flsrec",
                             &out),
            0)
      << out;
  ASSERT_EQ(test::RunCommand(Subsea("--input " + dir +
                                    "/t.flsrec --offline --registration auto "
                                    "--out " +
                                    dir + "/m"),
                             &out),
            0)
      << out;
  std::ifstream in(dir + "/m/registration.jsonl");
  std::string line;
  int lines = 0, attempted = 0;
  while (std::getline(in, line)) {
    const auto r = nlohmann::json::parse(line);
    EXPECT_EQ(r["ping_id"], lines);
    EXPECT_EQ(r["method"], "auto");
    const std::string mode = r["mode"];
    EXPECT_TRUE(mode == "navigation" || mode == "correlation") << line;
    if (mode == "navigation") {
      EXPECT_FALSE(r["why"].get<std::string>().empty()) << line;
    }
    attempted += r["attempted"].get<bool>();
    ++lines;
  }
  EXPECT_EQ(lines, 20);
  EXPECT_EQ(attempted, 19);  // All but the first, which has no mosaic to match.
}

TEST(Offline, SimulatedRecordingMosaicsInUtmWithItsPartials) {
  const std::string dir = test::TempDir("offline");
  std::string out;
  ASSERT_EQ(
      test::RunCommand(
          test::BinDir() +
              "/fls-sim --quiet --scenario transect --frames 25 --beams 128 --samples 256 --out " +
              dir + "/t.flsrec",
          &out),
      0)
      << out;
  ASSERT_EQ(
      test::RunCommand(Subsea("--input " + dir + "/t.flsrec --offline --out " + dir + "/m"), &out),
      0)
      << out;
  const auto w = WorldFile(dir + "/m/mosaic.pgw");
  EXPECT_GT(w[4], 160000);  // A UTM easting (zone 31).
  EXPECT_GT(w[5], 4e6);     // A UTM northing at 43 N.
  int partials = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir + "/m/partials"))
    partials += e.path().extension() == ".png";
  EXPECT_EQ(partials, 3);  // Every 10 frames, and the last 5.
}

TEST(Offline, DamagedInputIsAFailureAfterMosaickingWhatCameBefore) {
  const std::string capture = test::SourceDir() + "/tests/data/oculus/three_pings_8bit.raw";
  if (!std::filesystem::exists(capture)) GTEST_SKIP() << "no capture at " << capture;
  const std::string dir = test::TempDir("offline");
  std::filesystem::copy_file(capture, dir + "/cut.raw");
  std::filesystem::resize_file(dir + "/cut.raw", 182016 + 1000);  // Mid second ping.
  std::string out;
  EXPECT_EQ(
      test::RunCommand(Subsea("--input " + dir + "/cut.raw --offline --out " + dir + "/m"), &out),
      1);
  EXPECT_NE(out.find("182016"), std::string::npos) << out;
  EXPECT_TRUE(std::filesystem::exists(dir + "/m/mosaic.png"));
}

TEST(Offline, OfflineNeedsAnOutputDirectory) {
  std::string out;
  EXPECT_EQ(test::RunCommand(Subsea("--offline"), &out), 2);
  EXPECT_NE(out.find("--out"), std::string::npos) << out;
}

}  // namespace
}  // namespace fls
