// Hostile input through the real executables: values a flag, a config or a file can set that
// would make a daemon allocate without bound are refused where they enter, with the value and
// the bound named (docs/limits.md), and the process ends at once or goes on without them.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "fls/common/recording.h"
#include "fls/testing/oculus_ping.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

std::string Exe(const std::string& name) { return test::BinDir() + "/" + name; }

// Runs `command` (stdout and stderr together) under a 60 s guard, so that a hang or a runaway
// allocation fails the test instead of stalling the suite. (No address-space limit: the
// sanitizer builds reserve terabytes of shadow memory at start.)
int RunGuarded(const std::string& command, std::string* out) {
  return test::RunCommand("timeout -k 5 60 " + command + " </dev/null", out);
}

bool Has(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

SonarFrame Frame(uint64_t id) {
  SonarFrame f;
  f.ping_id = id;
  f.timestamp_s = 0.1 * static_cast<double>(id);
  f.image = cv::Mat(200, 64, CV_8UC1, cv::Scalar(90));
  for (int b = 0; b < f.image.cols; ++b) f.bearings_deg.push_back(-32.0 + b);
  f.range_start_m = 1.0;
  f.range_resolution_m = 0.05;
  return f;
}

std::string WriteRecording(const std::string& path, const std::vector<SonarFrame>& frames) {
  Result<RecordingWriter> writer = RecordingWriter::Create(path, RecordingHeader{});
  EXPECT_OK(writer);
  for (const SonarFrame& f : frames) EXPECT_OK(writer->Append(f));
  EXPECT_OK(writer->Close());
  return path;
}

TEST(HostileInput, ACellFarFinerThanTheSonarIsBadUsageNamingTheFinestThatWould) {
  const std::string dir = test::TempDir("hostile_cell");
  std::string out;
  EXPECT_EQ(
      RunGuarded(Exe("fls-subsea") + " --frames 20 --offline --out " + dir + " --cell-m 0.0001",
                 &out),
      2)
      << out;
  EXPECT_TRUE(Has(out, "mosaic.cell_m (--cell-m) 0.0001 m is finer than")) << out;
  EXPECT_TRUE(Has(out, "use at least")) << out;
  EXPECT_FALSE(std::filesystem::exists(dir + "/mosaic.png"));
}

TEST(HostileInput, AFrameWithAnAbsurdRangeIsRefusedAndTheRestAreMosaiced) {
  const std::string dir = test::TempDir("hostile_frame");
  std::vector<SonarFrame> frames = {Frame(1), Frame(2), Frame(3), Frame(4)};
  frames[1].range_resolution_m = 1000;
  frames[2].range_start_m = 1e7;
  const std::string rec = WriteRecording(dir + "/r.flsrec", frames);
  std::string out;
  ASSERT_EQ(
      RunGuarded(Exe("fls-subsea") + " --input " + rec + " --offline --out " + dir + "/out", &out),
      0)
      << out;
  EXPECT_TRUE(Has(out, "ping 2: range_resolution_m 1000 is outside (0, 1]")) << out;
  const nlohmann::json summary = test::ReadJson(dir + "/out/offline.json");
  EXPECT_EQ(summary.value("frames", 0), 2) << summary.dump();
  EXPECT_EQ(summary.value("frames_refused", 0), 2) << summary.dump();
}

TEST(HostileInput, AnOculusPingOfSixtyFiveThousandRowsEndsAtOnceAndLeavesNoSpill) {
  const std::string dir = test::TempDir("hostile_oculus");
  test::PingSpec spec;
  spec.rows = 65535;
  spec.beams = 2;
  spec.range_resolution_m = 10.0;
  const test::Bytes ping = test::BuildSimplePing(spec);
  {
    std::ofstream f(dir + "/long.raw", std::ios::binary);
    f.write(reinterpret_cast<const char*>(ping.data()), static_cast<std::streamsize>(ping.size()));
  }
  std::filesystem::create_directories(dir + "/tmp");
  std::string out;
  EXPECT_EQ(RunGuarded("env TMPDIR=" + dir + "/tmp " + Exe("fls-subsea") + " --input " + dir +
                           "/long.raw --offline --out " + dir + "/out",
                       &out),
            1)
      << out;
  EXPECT_TRUE(Has(out, "65535 range samples per beam, outside 1..16384")) << out;
  EXPECT_TRUE(std::filesystem::is_empty(dir + "/tmp"));
}

TEST(HostileInput, DevicesAsConfigsOrCommandFilesAreRefusedAtOnce) {
  const std::string dir = test::TempDir("hostile_config");
  for (const std::string device : {"/dev/zero", "/dev/urandom"}) {
    for (const std::string& command :
         {Exe("fls-subsea") + " --config " + device,
          Exe("fls-topside") + " --out " + dir + " --config " + device,
          Exe("fls-link-sim") + " --config " + device,
          Exe("fls-topside") + " --out " + dir + " --commands-file " + device}) {
      std::string out;
      EXPECT_EQ(RunGuarded(command, &out), 2) << command << "\n" << out;
      EXPECT_TRUE(Has(out, device + ": cannot open config file: it is a character device"))
          << command << "\n"
          << out;
    }
  }
}

TEST(HostileInput, NegativeCountsAreBadUsageRatherThanHugeNumbers) {
  for (const std::string flags : {"--seed -1", "--frames -1", "--frames=-5"}) {
    std::string out;
    EXPECT_EQ(RunGuarded(Exe("fls-subsea") + " --print-config " + flags, &out), 2) << flags << out;
    EXPECT_TRUE(Has(out, "a whole number >= 0 is needed")) << flags << "\n" << out;
  }
  std::string out;
  EXPECT_EQ(RunGuarded(Exe("fls-subsea") + " --print-config --seed 18446744073709551615", &out), 0)
      << out;
}

TEST(HostileInput, AnUnwritableStatsPathIsRefusedAtStartNotAtExit) {
  const std::string dir = test::TempDir("hostile_stats");
  for (const std::string& command :
       {Exe("fls-subsea") + " --link 127.0.0.1:1 --stats-json " + dir,
        Exe("fls-topside") + " --out " + dir + " --stats-json " + dir + "/missing/s.json",
        Exe("fls-link-sim") + " --subsea-port 0 --topside-port 0 --stats-json " + dir}) {
    std::string out;
    EXPECT_EQ(RunGuarded(command, &out), 2) << command << "\n" << out;
    EXPECT_TRUE(Has(out, "--stats-json: " + dir)) << command << "\n" << out;
  }
}

TEST(HostileInput, TheStationPrintsItsConfigWithoutAnOutputFolder) {
  std::string out;
  EXPECT_EQ(RunGuarded(Exe("fls-topside") + " --print-config", &out), 0) << out;
  EXPECT_TRUE(Has(out, "operating_area_radius_m: 5000")) << out;
}

}  // namespace
}  // namespace fls
