// fls-bench load as its users run it (issue 8, item 7), smaller: one fls-topside serving three
// vehicles, each through its own fls-link-sim and key, and seven console pages (one slow).
// Every vehicle's partial mosaics reach its own global mosaic and no other, each command
// reaches its vehicle and is executed, every page gets its vehicle's states and tiles.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "fls/testing/test_support.h"

namespace fls {
namespace {

TEST(BenchLoad, AFleetStationKeepsEveryVehiclesMosaicApartAndServesEveryPage) {
  const std::string dir = test::TempDir("bench_load");
  std::string out;
  ASSERT_EQ(test::RunCommand(test::BinDir() +
                                 "/fls-bench load --json --vehicles 3 --clients 10 "
                                 "--load-frames 120 --keep-dir " +
                                 dir,
                             &out),
            0)
      << out;
  const nlohmann::json j = nlohmann::json::parse(out.substr(out.rfind("\n{") + 1));
  EXPECT_EQ(j["vehicles_complete"], 3) << j.dump();
  EXPECT_EQ(j["lost"], 0) << j["by_vehicle"].dump();
  EXPECT_EQ(j["duplicates"], 0);
  EXPECT_EQ(j["cross_talk"], 0);
  EXPECT_EQ(j["commands_executed"], 3) << j["by_vehicle"].dump();
  ASSERT_EQ(j["by_vehicle"].size(), 3u);
  for (const auto& v : j["by_vehicle"]) {
    EXPECT_GE(v["partials_sent"].get<int>(), 3) << v.dump();
    EXPECT_EQ(v["partials_received"], v["partials_sent"]) << v.dump();
    // Each vehicle's exports are its own.
    EXPECT_TRUE(std::filesystem::exists(dir + "/out/" + v["name"].get<std::string>() +
                                        "/global_mosaic.png"))
        << v["name"];
  }
  EXPECT_EQ(j["client_errors"], 0) << j["client_error_examples"].dump();
  EXPECT_EQ(j["page_failures"], 0);
  EXPECT_EQ(j["tile_failures"], 0);
  EXPECT_GE(j["states_min_per_client"].get<int>(), 5);
  EXPECT_GT(j["states_slow_clients"].get<int>(), 0);
  EXPECT_GT(j["tiles_fetched"].get<int>(), 0);
  EXPECT_EQ(j["console"]["websocket_sessions"], 10);
  EXPECT_GT(j["rss_mb_listening"].get<double>(), 0);
  EXPECT_GE(j["peak_rss_mb"].get<double>(), j["rss_mb_second_half_peak"].get<double>());
}

}  // namespace
}  // namespace fls
