// fls-bench soak as its users run it (issue 8, item 3): the real daemons over a sealed modem,
// one mission fault-free and one through bursty loss, an outage, SIGKILL and restart of both
// daemons and an attacker; every requirement of the soak checked on the figures it reports,
// each of which the suite measures from the two ends' own files (docs/security.md).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "fls/testing/test_support.h"

namespace fls {
namespace {

TEST(BenchSoak, NothingIsLostOrDuplicatedNoAttackIsAcceptedAndTheMosaicIsTheFaultFreeOne) {
  const std::string dir = test::TempDir("bench_soak");
  std::string out;
  ASSERT_EQ(test::RunCommand(test::BinDir() + "/fls-bench soak --json --keep-dir " + dir, &out), 0)
      << out;
  const nlohmann::json j = nlohmann::json::parse(out.substr(out.rfind("\n{") + 1));
  for (const char* key :
       {"sent", "delivered", "lost", "duplicates", "expired", "forged_tried", "forged_accepted",
        "replayed_tried", "replayed_accepted", "subsea_restarts", "topside_restarts",
        "mosaic_identical", "commands_executed_once"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  // The faults really happened.
  EXPECT_EQ(j["subsea_restarts"], 1);
  EXPECT_EQ(j["topside_restarts"], 1);
  EXPECT_GE(j["partials_pending_at_subsea_kill"].get<int>(), 1)
      << "killed with no mosaic in transfer";
  EXPECT_GE(j["forged_tried"].get<int>(), 100);
  EXPECT_GE(j["replayed_tried"].get<int>(), 100);
  // Every message either end queued was delivered once, or reported expired, or is still
  // journaled for the next start.
  EXPECT_EQ(j["lost"], 0) << j.dump();
  EXPECT_EQ(j["duplicates"], 0) << j.dump();
  EXPECT_EQ(j["sent"].get<int>(),
            j["delivered"].get<int>() + j["expired"].get<int>() + j["pending_at_end"].get<int>());
  // What matters most arrives whole: no partial mosaic or command expires.
  for (const char* c : {"partial_mosaic", "command", "ack"}) {
    EXPECT_EQ(j["by_class"][c]["delivered"], j["by_class"][c]["sent"]) << c;
  }
  EXPECT_EQ(j["forged_accepted"], 0);
  EXPECT_EQ(j["replayed_accepted"], 0);
  EXPECT_EQ(j["forged_ids_in_vehicle_logs"], 0);
  EXPECT_TRUE(j["mosaic_identical"].get<bool>()) << j["mosaic_pixels_differing"];
  EXPECT_EQ(j["partial_mosaics_received"], j["partial_mosaics_received_reference"]);
  EXPECT_TRUE(j["commands_executed_once"].get<bool>()) << j["commands"].dump();
  EXPECT_GE(j["commands"].size(), 3u);
}

}  // namespace
}  // namespace fls
