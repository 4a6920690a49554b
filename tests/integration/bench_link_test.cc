// fls-bench link as its users run it: the contract's cases and keys, and the floors on
// the transport (virtual time: deterministic for a seed, no wall-clock timing).
#include <gtest/gtest.h>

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
}

}  // namespace
}  // namespace fls
