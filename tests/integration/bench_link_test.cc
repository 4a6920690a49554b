// fls-bench link as its users run it: the contract's cases and keys, and the floors on
// the transport (virtual time: deterministic for a seed, no wall-clock timing).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "fls/testing/test_support.h"

namespace fls {
namespace {

TEST(BenchLink, ReportsTheContractCasesAndMeetsTheTransportFloors) {
  std::string out;
  ASSERT_EQ(test::RunCommand(test::BinDir() + "/fls-bench link --no-processes --json", &out), 0)
      << out;
  const nlohmann::json j = nlohmann::json::parse(out.substr(out.rfind("\n{") + 1));
  std::map<std::string, nlohmann::json> cases;
  for (const auto& c : j.at("cases")) {
    for (const char* key : {"name", "bitrate_bps", "distance_m", "duplex", "loss", "sent",
                            "delivered", "efficiency", "command_latency_s_p95"}) {
      EXPECT_TRUE(c.contains(key)) << key;
    }
    cases[c.at("name").get<std::string>()] = c;
  }
  ASSERT_TRUE(cases.contains("clean") && cases.contains("loss10") && cases.contains("burst30"));
  EXPECT_EQ(cases["clean"]["bitrate_bps"].get<double>(), 5400.0);
  EXPECT_EQ(cases["clean"]["duplex"].get<std::string>(), "half");
  EXPECT_GE(cases["clean"]["efficiency"].get<double>(), 0.85);
  EXPECT_GE(cases["loss10"]["efficiency"].get<double>(), 0.75 * 0.9);
  EXPECT_LE(cases["clean"]["command_latency_s_p95"].get<double>(),
            j.at("command_latency_bound_s").get<double>());
  for (const auto& [name, c] : cases) {
    EXPECT_EQ(c["delivered"], c["sent"]) << name;
    EXPECT_EQ(c["duplicates"].get<int>(), 0) << name;
  }
  // The erasure-coding comparison: the same cases with repair packets, which really repair.
  for (const char* name : {"clean_fec", "loss10_fec", "burst30_fec", "loss30_fec"}) {
    ASSERT_TRUE(cases.contains(name)) << name;
    EXPECT_EQ(cases[name]["fec_group"], 8) << name;
    EXPECT_GT(cases[name]["repair_packets"].get<int>(), 0) << name;
  }
  EXPECT_EQ(cases["clean_fec"]["fragments_repaired"], 0);
  EXPECT_GT(cases["loss30_fec"]["fragments_repaired"].get<int>(), 0);
  EXPECT_EQ(cases["loss30"]["repair_packets"], 0);
}

// Lines of a CSV file, header included.
std::vector<std::string> Lines(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> out;
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

TEST(LinkBudgetTool, WritesARowPerRunAndPerPartialWithPlots) {
  const std::string dir = test::TempDir("linkbudget");
  std::string out;
  ASSERT_EQ(test::RunCommand(test::BinDir() + "/fls-linkbudget --out " + dir +
                                 " --bitrates 600,5400 --losses 0,0.2 --every 50 --frames 300 "
                                 "--deadline-s 120 --json",
                             &out),
            0)
      << out;
  const nlohmann::json j = nlohmann::json::parse(out.substr(out.rfind("\n{") + 1));
  ASSERT_EQ(j.at("runs").size(), 4u);  // 2 bit rates x 2 losses x 1 policy.
  for (const auto& r : j.at("runs")) {
    EXPECT_EQ(r.at("partials").get<int>(), 6) << r.dump();  // 300 pings, one every 50.
    EXPECT_EQ(r.at("partials_delivered"), r.at("partials")) << r.dump();
    // Never sooner than the 0.67 s of propagation, and the clean fast link meets its budget
    // within the transport's overhead.
    EXPECT_GT(r.at("latency_p50_s").get<double>(), 0.67) << r.dump();
  }
  EXPECT_LT(j["runs"][2].at("latency_max_s").get<double>(), 1.2 * 120) << j["runs"][2].dump();
  EXPECT_EQ(Lines(dir + "/runs.csv").size(), 1u + 4u);
  EXPECT_EQ(Lines(dir + "/partials.csv").size(), 1u + 4u * 6u);
  EXPECT_GT(Lines(dir + "/backlog.csv").size(), 10u);
  for (const char* png : {"latency.png", "backlog.png"}) {
    EXPECT_GT(std::filesystem::file_size(dir + "/" + png), 10'000u) << png;
  }
}

TEST(LinkBudgetTool, RefusesABadListNamingTheFlag) {
  std::string out;
  EXPECT_EQ(
      test::RunCommand(test::BinDir() + "/fls-linkbudget --out /tmp/x --bitrates 80,fast", &out),
      2);
  EXPECT_NE(out.find("--bitrates"), std::string::npos) << out;
  EXPECT_EQ(test::RunCommand(test::BinDir() + "/fls-linkbudget --out /tmp/x --losses 1.5", &out),
            2);
  EXPECT_NE(out.find("--losses"), std::string::npos) << out;
}

}  // namespace
}  // namespace fls
