// The sealed link with real processes over loopback (issue 8, items 1 and 2): fls-link-sim's
// attacker forges commands, replays captured packets and flips bits while a mission runs;
// nothing it sends is acted upon, and the mission completes. Key files others could read stop
// the daemons before they start.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>

#include "fls/common/link/key_store.h"
#include "fls/demo/child_process.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

using std::chrono::milliseconds;

TEST(LinkSecurity, AnAttackerOnTheChannelHasNothingActedUponAndTheMissionCompletes) {
  const std::string dir = test::TempDir("link_security_attack");
  const std::string bin = test::BinDir();
  const std::string key = dir + "/vehicle.key";
  ASSERT_TRUE(link::CreateKeyFile(key).ok());
  {
    std::ofstream(dir + "/commands.pb.txt") << "command { set_range { range_m: 40 } }\n"
                                               "command { set_tilt { tilt_deg: 12 } }\n";
  }
  auto link =
      demo::ChildProcess::Start(bin + "/fls-link-sim", {"--subsea-port",    "0",
                                                        "--topside-port",   "0",
                                                        "--modem",          "clean-5400",
                                                        "--warp",           "20",
                                                        "--live-stats",     "0",
                                                        "--inject",         "forged:20",
                                                        "--inject",         "replay:20",
                                                        "--inject",         "corrupt:0.02",
                                                        "--inject-start-s", "3",
                                                        "--inject-every-s", "1",
                                                        "--stats-json",     dir + "/link.json"},
                                dir + "/link.out", dir + "/link.log");
  ASSERT_TRUE(link.ok()) << link.status().ToString();
  unsigned subsea_port = 0, topside_port = 0;
  ASSERT_TRUE(demo::ReadLinkSimPorts(dir + "/link.out", *link, &subsea_port, &topside_port).ok());
  auto topside = demo::ChildProcess::Start(
      bin + "/fls-topside",
      {"--link", "127.0.0.1:" + std::to_string(topside_port), "--out", dir + "/out",
       "--commands-file", dir + "/commands.pb.txt", "--exit-when-complete", "--max-runtime-s",
       "900", "--warp", "20", "--stats-json", dir + "/topside.json", "--key-file", key},
      dir + "/topside.out", dir + "/topside.log");
  ASSERT_TRUE(topside.ok());
  auto subsea = demo::ChildProcess::Start(
      bin + "/fls-subsea", {"--link",           "127.0.0.1:" + std::to_string(subsea_port),
                            "--frames",         "600",
                            "--scenario",       "transect",
                            "--cell-m",         "0.2",
                            "--ping-rate-hz",   "10",
                            "--partial-every",  "60",
                            "--send-threshold", "0",
                            "--warp",           "20",
                            "--stats-json",     dir + "/subsea.json",
                            "--state-dir",      dir + "/subsea_state",
                            "--key-file",       key},
      dir + "/subsea.out", dir + "/subsea.log");
  ASSERT_TRUE(subsea.ok());

  const auto code = topside->WaitFor(milliseconds(60000));
  ASSERT_TRUE(code.has_value()) << "the mission did not complete; see " << dir;
  EXPECT_EQ(*code, 0) << "see " << dir << "/topside.log";
  EXPECT_EQ(subsea->Stop(milliseconds(5000)), 0);
  link->Stop(milliseconds(3000));

  const auto l = test::ReadJson(dir + "/link.json");
  const auto t = test::ReadJson(dir + "/topside.json");
  const auto s = test::ReadJson(dir + "/subsea.json");
  ASSERT_TRUE(l.contains("inject")) << l.dump();
  EXPECT_EQ(l["inject"]["forged_sent"], 20);
  EXPECT_EQ(l["inject"]["replayed_sent"], 20);
  const auto& vs = s["link"]["security"];
  const auto& ts = t["link"]["security"];
  EXPECT_EQ(vs["sealed"], true);
  EXPECT_EQ(ts["sealed"], true);
  EXPECT_EQ(vs["key_fingerprint"], ts["key_fingerprint"]);
  // Every forgery went to the vehicle: half plaintext, half altered ciphertexts (which, with
  // the corrupted packets, are refused as failed authentication).
  EXPECT_EQ(vs["refused_plain"], 10);
  EXPECT_GE(vs["refused_forged"].get<int>(), 10);
  // Every replay of a packet that had arrived intact is refused by whichever end it went to.
  EXPECT_EQ(vs["refused_replayed"].get<int>() + ts["refused_replayed"].get<int>(), 20);
  // No forged command reached the vehicle's command handling: only the vessel's two were seen.
  EXPECT_EQ(s["commands_received"], 2);
  EXPECT_EQ(s["commands_executed"], 2);
  const std::string subsea_log = test::ReadText(dir + "/subsea.log");
  EXPECT_FALSE(std::regex_search(subsea_log, std::regex("command 1729382256910270")))
      << "a forged command id (0xF0 << 56 up) appears in the vehicle's log";
  EXPECT_NE(subsea_log.find("refused"), std::string::npos);  // Logged, not silent.
  EXPECT_NE(subsea_log.find("authenticated and encrypted"), std::string::npos);
  // The mission itself lost nothing.
  EXPECT_EQ(t["partial_mosaics_received"], s["partial_mosaics_sent"]);
  EXPECT_EQ(t["commands_acked"], 2);
  EXPECT_EQ(t["messages_bad"], 0);
}

TEST(LinkSecurity, ADaemonRefusesAKeyFileOthersCanReadAndAKeyWithoutAStateDirectory) {
  const std::string dir = test::TempDir("link_security_key_file");
  const std::string bin = test::BinDir();
  const std::string key = dir + "/vehicle.key";
  // fls-key makes a private key and prints its fingerprint, never the key.
  auto gen = demo::ChildProcess::Start(bin + "/fls-key", {"generate", key}, dir + "/gen.out",
                                       dir + "/gen.err");
  ASSERT_TRUE(gen.ok());
  ASSERT_EQ(gen->WaitFor(milliseconds(10000)), 0);
  const std::string printed = test::ReadText(dir + "/gen.out");
  EXPECT_TRUE(std::regex_search(printed, std::regex("^fingerprint [0-9a-f]{16}\n$"))) << printed;
  EXPECT_EQ(printed.find(test::ReadText(key).substr(0, 16)), std::string::npos);
  auto again = demo::ChildProcess::Start(bin + "/fls-key", {"generate", key}, dir + "/gen2.out",
                                         dir + "/gen2.err");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->WaitFor(milliseconds(10000)), 1);  // Never over an existing key.

  ASSERT_EQ(::chmod(key.c_str(), 0644), 0);
  for (const std::string daemon : {"fls-subsea", "fls-topside"}) {
    std::vector<std::string> args = {"--link", "127.0.0.1:1", "--key-file",
                                     key,      "--state-dir", dir + "/state_" + daemon};
    if (daemon == "fls-topside") args.insert(args.end(), {"--out", dir + "/out"});
    auto p = demo::ChildProcess::Start(bin + "/" + daemon, args, dir + "/" + daemon + ".out",
                                       dir + "/" + daemon + ".err");
    ASSERT_TRUE(p.ok());
    const auto code = p->WaitFor(milliseconds(10000));
    ASSERT_TRUE(code.has_value()) << daemon << " started with a key others can read";
    EXPECT_EQ(*code, 1) << daemon;
    const std::string err = test::ReadText(dir + "/" + daemon + ".err");
    EXPECT_NE(err.find(key), std::string::npos) << err;
    EXPECT_NE(err.find("chmod 600"), std::string::npos) << err;
  }
  ASSERT_EQ(::chmod(key.c_str(), 0600), 0);
  auto no_state =
      demo::ChildProcess::Start(bin + "/fls-subsea", {"--link", "127.0.0.1:1", "--key-file", key},
                                dir + "/nostate.out", dir + "/nostate.err");
  ASSERT_TRUE(no_state.ok());
  EXPECT_EQ(no_state->WaitFor(milliseconds(10000)), 1);
  EXPECT_NE(test::ReadText(dir + "/nostate.err").find("--state-dir"), std::string::npos);
}

}  // namespace
}  // namespace fls
