// fls-subsea killed (SIGKILL) while its partial mosaics are in transfer over the modem, and
// started again with the same command line and --state-dir: real processes over loopback. Two
// missions side by side, the same seed and config, one left alone: the killed one resumes
// where its pings stopped, and the vessel ends with the same global mosaic, byte for byte, the
// same detections, and every partial mosaic the vehicle published once.
#include <gtest/gtest.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>

#include "fls/common/files.h"
#include "fls/demo/child_process.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

using std::chrono::milliseconds;

bool FileHas(const std::string& path, const std::string& text) {
  return test::ReadText(path).find(text) != std::string::npos;
}

// The three daemons of one mission in `dir`: the modem at 5,400 bps, 50 times faster than the
// wall clock; 300 pings, a partial mosaic every 10 (about 6 kB each: the link falls behind, so
// partials are always in transfer).
struct Mission {
  explicit Mission(std::string d) : dir(std::move(d)) {}
  std::string dir;
  std::optional<demo::ChildProcess> link, topside, subsea;
  std::vector<std::string> subsea_args;

  void Start() {
    const std::string bin = test::BinDir();
    auto l = demo::ChildProcess::Start(bin + "/fls-link-sim",
                                       {"--subsea-port", "0", "--topside-port", "0", "--modem",
                                        "clean-5400", "--warp", "50", "--live-stats", "0"},
                                       dir + "/link.out", dir + "/link.log");
    ASSERT_OK(l);
    link.emplace(std::move(l).value());
    unsigned subsea_port = 0, topside_port = 0;
    ASSERT_OK(demo::ReadLinkSimPorts(dir + "/link.out", *link, &subsea_port, &topside_port));
    auto t =
        demo::ChildProcess::Start(bin + "/fls-topside",
                                  {"--link", "127.0.0.1:" + std::to_string(topside_port), "--out",
                                   dir + "/out", "--exit-when-complete", "--max-runtime-s", "3000",
                                   "--warp", "50", "--stats-json", dir + "/topside.json"},
                                  dir + "/topside.out", dir + "/topside.log");
    ASSERT_OK(t);
    topside.emplace(std::move(t).value());
    subsea_args = {"--link",           "127.0.0.1:" + std::to_string(subsea_port),
                   "--frames",         "300",
                   "--scenario",       "transect",
                   "--cell-m",         "0.2",
                   "--ping-rate-hz",   "10",
                   "--partial-every",  "10",
                   "--send-threshold", "0",
                   "--jpeg-quality",   "40",
                   "--warp",           "50",
                   "--state-dir",      dir + "/subsea_state",
                   "--snapshot-every", "5",
                   "--stats-json",     dir + "/subsea.json"};
    StartSubsea("subsea1");
  }

  void StartSubsea(const std::string& name) {
    subsea.reset();
    auto s = demo::ChildProcess::Start(test::BinDir() + "/fls-subsea", subsea_args,
                                       dir + "/" + name + ".out", dir + "/" + name + ".log");
    ASSERT_OK(s);
    subsea.emplace(std::move(s).value());
  }

  // Waits for the station to have everything; then stops the others.
  void Finish() {
    const auto code = topside->WaitFor(milliseconds(120000));
    ASSERT_TRUE(code.has_value()) << "the station did not finish; see " << dir;
    EXPECT_EQ(*code, 0) << "see " << dir << "/topside.log";
    EXPECT_EQ(subsea->Stop(milliseconds(5000)), 0) << "see " << dir;
    link->Stop(milliseconds(3000));
  }
};

TEST(SubseaRestart, AVehicleKilledMidTransferResumesAndTheVesselsMosaicIsTheUninterruptedOnes) {
  const std::string root = test::TempDir("subsea_restart");
  Mission alone(root + "/alone"), killed(root + "/killed");
  for (Mission* m : {&alone, &killed}) {
    std::filesystem::create_directories(m->dir);
    m->Start();
  }
  // Kill the vehicle once it has published its eleventh partial mosaic (ping 109): the link
  // is then sending the earlier ones. The line is logged before its ping's step reaches
  // mission.log, so the kill may take that step with it; the steps through ping 100 are
  // on disk by then (a slow machine, ASan, once caught the tenth partial's line with only 97).
  const std::string log1 = killed.dir + "/subsea1.log";
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (!FileHas(log1, "partial mosaic 11:") && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(milliseconds(10));
  }
  ASSERT_TRUE(FileHas(log1, "partial mosaic 11:")) << "see " << log1;
  killed.subsea->Signal(SIGKILL);
  ASSERT_TRUE(killed.subsea->WaitFor(milliseconds(5000)).has_value());
  killed.StartSubsea("subsea2");
  for (Mission* m : {&alone, &killed}) m->Finish();

  const auto ta = test::ReadJson(alone.dir + "/topside.json");
  const auto sa = test::ReadJson(alone.dir + "/subsea.json");
  const auto tk = test::ReadJson(killed.dir + "/topside.json");
  const auto sk = test::ReadJson(killed.dir + "/subsea.json");
  // The restarted vehicle was restored from its snapshot (one every 5 s of mission time, 50
  // pings) and replayed only the pings after it, and the link's journal gave back what was
  // still in transfer.
  EXPECT_EQ(sk["resumed"]["from_snapshot"], true) << sk.dump();
  EXPECT_GT(sk["resumed"]["snapshot_steps"].get<int>(), 0) << sk.dump();
  EXPECT_LE(sk["resumed"]["pings"].get<int>(), 51) << sk.dump();
  EXPECT_EQ(sk["resumed"]["snapshot_note"], "") << sk.dump();
  EXPECT_GT(sk["link"]["messages_restored"].get<int>(), 0) << sk.dump();
  EXPECT_EQ(sk["frames_processed"], 300);
  EXPECT_EQ(sk["frames_processed"], sa["frames_processed"]);
  // Every partial mosaic published, once.
  EXPECT_EQ(sa["partial_mosaics_sent"], 30);
  EXPECT_EQ(sk["partial_mosaics_sent"], sa["partial_mosaics_sent"]);
  EXPECT_EQ(tk["partial_mosaics_received"], sk["partial_mosaics_sent"]);
  EXPECT_EQ(ta["partial_mosaics_received"], sa["partial_mosaics_sent"]);
  EXPECT_EQ(tk["partial_mosaics_duplicate"], 0);
  EXPECT_EQ(tk["partial_mosaics_bad"], 0);
  EXPECT_EQ(tk["detections"], ta["detections"]);
  auto mosaic_alone = ReadFileBytes(alone.dir + "/out/global_mosaic.png");
  auto mosaic_killed = ReadFileBytes(killed.dir + "/out/global_mosaic.png");
  ASSERT_OK(mosaic_alone);
  ASSERT_OK(mosaic_killed);
  EXPECT_TRUE(*mosaic_killed == *mosaic_alone) << "the global mosaics differ; see " << root;
}

}  // namespace
}  // namespace fls
