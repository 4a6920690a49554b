// fls-sim end to end: recordings are byte-identical for a seed, differ for another, and are
// read back by fls-inspect; the truth and the preview are written.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "fls/testing/test_support.h"

namespace fls {
namespace {

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string Sim(const std::string& args) { return test::BinDir() + "/fls-sim --quiet " + args; }

TEST(FlsSim, SameFlagsGiveIdenticalBytesAndAnotherSeedDiffers) {
  const std::string dir = test::TempDir("fls_sim");
  const std::string common =
      " --scenario circle --sonar reson-7128 --frames 12 --beams 128 --samples 400 --echosounder";
  std::string out;
  ASSERT_EQ(
      test::RunCommand(
          Sim(common + " --seed 4 --out " + dir + "/a.flsrec --truth " + dir + "/a.json"), &out),
      0)
      << out;
  ASSERT_EQ(
      test::RunCommand(
          Sim(common + " --seed 4 --out " + dir + "/b.flsrec --truth " + dir + "/b.json"), &out),
      0)
      << out;
  ASSERT_EQ(test::RunCommand(Sim(common + " --seed 5 --out " + dir + "/c.flsrec"), &out), 0) << out;
  const std::string a = Slurp(dir + "/a.flsrec");
  EXPECT_GT(a.size(), 10000u);
  EXPECT_EQ(a, Slurp(dir + "/b.flsrec"));
  EXPECT_NE(a, Slurp(dir + "/c.flsrec"));
  EXPECT_EQ(Slurp(dir + "/a.json"), Slurp(dir + "/b.json"));
  const auto truth = nlohmann::json::parse(Slurp(dir + "/a.json"));
  EXPECT_EQ(truth["targets"].size(), 5u);
  EXPECT_EQ(truth["frames"].size(), 12u);
}

TEST(FlsSim, InspectReadsEveryFrameWithNavigation) {
  const std::string dir = test::TempDir("fls_sim");
  std::string out;
  ASSERT_EQ(test::RunCommand(
                Sim("--scenario lawnmower --frames 7 --beams 64 --samples 128 --seed 2 --out " +
                    dir + "/m.flsrec"),
                &out),
            0)
      << out;
  ASSERT_EQ(
      test::RunCommand(test::BinDir() + "/fls-inspect " + dir + "/m.flsrec 2>/dev/null", &out), 0)
      << out;
  std::istringstream lines(out);
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) {
    const auto j = nlohmann::json::parse(line);
    EXPECT_EQ(j["ping_id"], n);
    EXPECT_EQ(j["beams"], 64);
    EXPECT_EQ(j["samples"], 128);
    EXPECT_EQ(j["has_nav"], true);
    EXPECT_NEAR(j["bearing_min_deg"].get<double>(), -65.0, 1e-9);
    ++n;
  }
  EXPECT_EQ(n, 7);
}

TEST(FlsSim, PreviewIsAPictureOfBothViews) {
  const std::string dir = test::TempDir("fls_sim");
  std::string out;
  ASSERT_EQ(test::RunCommand(Sim("--scenario static --frames 3 --beams 128 --samples 300 --out " +
                                 dir + "/s.flsrec --preview " + dir + "/p.png"),
                             &out),
            0)
      << out;
  const cv::Mat png = cv::imread(dir + "/p.png", cv::IMREAD_COLOR);
  ASSERT_FALSE(png.empty());
  EXPECT_GT(png.cols, png.rows);  // Two panels side by side.
}

TEST(FlsSim, RefusesUnknownScenarioAndSonarNamingThem) {
  std::string out;
  EXPECT_EQ(test::RunCommand(Sim("--scenario spiral --out /tmp/x.flsrec"), &out), 2);
  EXPECT_NE(out.find("spiral"), std::string::npos) << out;
  EXPECT_EQ(test::RunCommand(Sim("--sonar sidescan --out /tmp/x.flsrec"), &out), 2);
  EXPECT_NE(out.find("sidescan"), std::string::npos) << out;
  EXPECT_EQ(test::RunCommand(Sim("--frames 3"), &out), 2);
  EXPECT_NE(out.find("--out"), std::string::npos) << out;
}

}  // namespace
}  // namespace fls
