// fls-topside killed (SIGKILL) in the middle of a mission and started again on the same --out:
// real processes over loopback, the modem medium between them. Nothing received before the
// kill is lost, nothing the vehicle sent meanwhile is lost, and the mission completes.
#include <gtest/gtest.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "fls/demo/child_process.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

using std::chrono::milliseconds;

TEST(TopsideRestart, AKilledStationComesBackWithEverythingAndTheMissionCompletes) {
  const std::string dir = test::TempDir("topside_restart");
  const std::string out = dir + "/out";
  const std::string bin = test::BinDir();
  auto link = demo::ChildProcess::Start(
      bin + "/fls-link-sim",
      {"--subsea-port", "0", "--topside-port", "0", "--modem", "optical", "--live-stats", "0"},
      dir + "/link.out", dir + "/link.log");
  ASSERT_TRUE(link.ok()) << link.status().ToString();
  unsigned subsea_port = 0, topside_port = 0;
  ASSERT_TRUE(demo::ReadLinkSimPorts(dir + "/link.out", *link, &subsea_port, &topside_port).ok());
  const std::vector<std::string> topside_args = {"--link",
                                                 "127.0.0.1:" + std::to_string(topside_port),
                                                 "--out",
                                                 out,
                                                 "--exit-when-complete",
                                                 "--max-runtime-s",
                                                 "120",
                                                 "--stats-json",
                                                 dir + "/topside.json"};
  auto topside = demo::ChildProcess::Start(bin + "/fls-topside", topside_args,
                                           dir + "/topside1.out", dir + "/topside1.log");
  ASSERT_TRUE(topside.ok());
  auto subsea = demo::ChildProcess::Start(
      bin + "/fls-subsea",
      {"--link", "127.0.0.1:" + std::to_string(subsea_port), "--frames", "150", "--scenario",
       "transect", "--cell-m", "0.2", "--ping-rate-hz", "10", "--partial-every", "10",
       "--send-threshold", "0", "--stats-json", dir + "/subsea.json", "--state-dir",
       dir + "/subsea_state"},
      dir + "/subsea.out", dir + "/subsea.log");
  ASSERT_TRUE(subsea.ok());

  // Once the first partial mosaic is in (the station exports at once), kill the station.
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (!std::filesystem::exists(out + "/global_mosaic.png") &&
         std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(milliseconds(20));
  }
  ASSERT_TRUE(std::filesystem::exists(out + "/global_mosaic.png")) << "see " << dir;
  topside->Signal(SIGKILL);
  ASSERT_TRUE(topside->WaitFor(milliseconds(5000)).has_value());
  std::this_thread::sleep_for(milliseconds(1500));  // The vehicle goes on publishing meanwhile.

  auto again = demo::ChildProcess::Start(bin + "/fls-topside", topside_args, dir + "/topside2.out",
                                         dir + "/topside2.log");
  ASSERT_TRUE(again.ok());
  const auto code = again->WaitFor(milliseconds(90000));
  ASSERT_TRUE(code.has_value()) << "the restarted station did not finish; see " << dir;
  EXPECT_EQ(*code, 0) << "see " << dir << "/topside2.log";
  EXPECT_EQ(subsea->Stop(milliseconds(5000)), 0);
  link->Stop(milliseconds(3000));

  const auto t = test::ReadJson(dir + "/topside.json");
  const auto s = test::ReadJson(dir + "/subsea.json");
  EXPECT_GT(t["messages_restored"].get<int>(), 0);  // What the first station had received.
  EXPECT_GE(s["partial_mosaics_sent"].get<int>(), 10);
  EXPECT_EQ(t["partial_mosaics_received"], s["partial_mosaics_sent"]);
  EXPECT_EQ(t["partial_mosaics_bad"], 0);
  EXPECT_TRUE(std::filesystem::exists(out + "/global_mosaic.tif"));
}

}  // namespace
}  // namespace fls
