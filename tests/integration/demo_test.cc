// The whole mission across real processes on loopback: fls-demo starts fls-link-sim,
// fls-topside and fls-subsea and checks that everything sent arrived.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "fls/testing/test_support.h"

namespace fls {
namespace {

TEST(Demo, ShortMissionDeliversEveryPartialAndEveryAck) {
  const std::string dir = test::TempDir("demo");
  std::string out;
  const int rc = test::RunCommand(
      test::BinDir() +
          "/fls-demo --scenario transect --frames 30 --bitrate-bps 1000000 --no-go-back "
          "--delay-ms 100 --warp 4 --out " +
          dir,
      &out);
  ASSERT_EQ(rc, 0) << out;
  std::ifstream in(dir + "/report.json");
  ASSERT_TRUE(in) << "no report.json";
  const auto report = nlohmann::json::parse(in);
  EXPECT_EQ(report["frames_processed"], 30);
  EXPECT_GE(report["partial_mosaics_sent"].get<int>(), 1);
  EXPECT_EQ(report["partial_mosaics_received"], report["partial_mosaics_sent"]);
  EXPECT_GE(report["commands_acked"].get<int>(), 1);
  EXPECT_EQ(report["commands_acked"], report["commands_sent"]);
  for (const char* key : {"bytes_subsea_to_topside", "bytes_topside_to_subsea", "commands_sent",
                          "wall_s", "mission_time_s", "link", "detections_topside", "targets_total",
                          "targets_found", "go_back_executed"}) {
    EXPECT_TRUE(report.contains(key)) << key;
  }
  // The partial mosaics crossed (about 10 kB; a few statuses more or fewer by timing, and the
  // bytes once fell to 9,998 on a loaded machine: the floor leaves room for that).
  EXPECT_GT(report["bytes_subsea_to_topside"].get<int>(), 8000);
  // The global mosaic decodes, has alpha, and holds data.
  const cv::Mat png = cv::imread(dir + "/global_mosaic.png", cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(png.empty());
  ASSERT_EQ(png.channels(), 4);
  std::vector<cv::Mat> planes;
  cv::split(png, planes);
  EXPECT_GT(cv::countNonZero(planes[3]), png.total() / 3);
  EXPECT_TRUE(std::filesystem::exists(dir + "/global_mosaic.pgw"));
  // Every output the contract names, and GDAL opens the GeoTIFF with the world file's origin.
  for (const char* f : {"truth.json", "detections.geojson", "track.geojson", "global_mosaic.tif",
                        "global_mosaic.kml"}) {
    EXPECT_TRUE(std::filesystem::exists(dir + "/" + f)) << f;
  }
  std::ifstream pgw(dir + "/global_mosaic.pgw");
  double a, d, b, e, x, y;
  pgw >> a >> d >> b >> e >> x >> y;
  std::string info;
  ASSERT_EQ(test::RunCommand("gdalinfo -json " + dir + "/global_mosaic.tif", &info), 0) << info;
  const auto gdal = nlohmann::json::parse(info.substr(info.find('{')));
  EXPECT_NEAR(gdal["geoTransform"][0].get<double>(), x - a / 2, 1e-6);  // World files: centres.
  EXPECT_NEAR(gdal["geoTransform"][3].get<double>(), y - e / 2, 1e-6);
  EXPECT_NE(gdal["coordinateSystem"]["wkt"].get<std::string>().find("UTM zone 31N"),
            std::string::npos);
  std::ifstream track(dir + "/track.geojson");
  EXPECT_GE(nlohmann::json::parse(track)["features"][0]["geometry"]["coordinates"].size(), 2u);
}

TEST(Demo, RunsOverAModemMediumWhenAskedTo) {
  const std::string dir = test::TempDir("demo_modem");
  std::string out;
  const int rc = test::RunCommand(
      test::BinDir() +
          "/fls-demo --scenario transect --frames 20 --modem optical --warp 4 --no-go-back --out " +
          dir,
      &out);
  ASSERT_EQ(rc, 0) << out;
  std::ifstream in(dir + "/report.json");
  ASSERT_TRUE(in) << "no report.json";
  const auto report = nlohmann::json::parse(in);
  EXPECT_EQ(report["link"]["modem"]["preset"], "optical");
  EXPECT_GT(report["link"]["subsea_to_topside"]["medium"]["packets_delivered"].get<int>(), 10);
  EXPECT_EQ(report["partial_mosaics_received"], report["partial_mosaics_sent"]);
  EXPECT_EQ(report["commands_acked"], report["commands_sent"]);
}

TEST(Demo, LosesNothingOverALossyAcousticModem) {
  const std::string dir = test::TempDir("demo_modem_loss");
  std::string out;
  const int rc = test::RunCommand(
      test::BinDir() +
          "/fls-demo --scenario transect --frames 40 --modem micromodem-rate5 --loss 0.15 "
          "--no-go-back "
          "--seed 2 --warp 20 --out " +
          dir,
      &out);
  ASSERT_EQ(rc, 0) << out;
  std::ifstream in(dir + "/report.json");
  ASSERT_TRUE(in) << "no report.json";
  const auto report = nlohmann::json::parse(in);
  const auto& medium = report["link"]["subsea_to_topside"]["medium"];
  EXPECT_GT(medium["packets_lost"].get<int>(), 0);  // The losses were real ...
  EXPECT_GT(report["partial_mosaics_sent"].get<int>(), 0);
  EXPECT_EQ(report["partial_mosaics_received"],
            report["partial_mosaics_sent"]);  // ... and repaired.
  EXPECT_EQ(report["commands_acked"], report["commands_sent"]);
  const auto& up = report["transport"]["subsea"];
  EXPECT_EQ(up["mode"], "packets");
  EXPECT_GT(up["arq"]["fragments_retransmitted"].get<int>(), 0);
  EXPECT_EQ(report["transport"]["topside"]["messages_duplicate"], 0);
  EXPECT_TRUE(std::filesystem::exists(dir + "/subsea_state/outgoing.journal"));
}

// Issue 7's acceptance run: the embedded default, a whole MCM mission (lawnmower survey of five
// mine-like targets and clutter over a lossy 5,400 bps half-duplex modem; the operator sets the
// range, asks for a detail and sends GO BACK to the first detection).
TEST(Demo, TheDefaultMcmMissionFindsTheTargetsFliesTheGoBackAndWritesEveryOutput) {
  const std::string dir = test::TempDir("demo_mcm");
  std::string out;
  ASSERT_EQ(test::RunCommand(test::BinDir() + "/fls-demo --warp 20 --out " + dir, &out), 0) << out;
  std::ifstream in(dir + "/report.json");
  const auto report = nlohmann::json::parse(in);
  EXPECT_EQ(report["scenario"], "mcm");
  EXPECT_EQ(report["modem"], "clean-5400");
  EXPECT_GT(report["loss"].get<double>(), 0.0);
  EXPECT_EQ(report["partial_mosaics_received"], report["partial_mosaics_sent"]);
  EXPECT_GE(report["commands_acked"].get<int>(), 2);
  EXPECT_EQ(report["commands_acked"], report["commands_sent"]);
  EXPECT_TRUE(report["go_back_executed"].get<bool>());
  // At least 80 % of the true targets have a detection within 1.5 m in detections.geojson.
  ASSERT_GE(report["targets_total"].get<int>(), 5);
  EXPECT_GE(report["targets_found"].get<double>(), 0.8 * report["targets_total"].get<double>())
      << report.dump(1);
  EXPECT_EQ(report["target_found_radius_m"], 1.5);
  bool range_changed = false;
  for (const auto& c : report["commands"]) {
    if (c["kind"] == "set_range" && c["state"] == "executed") range_changed = true;
  }
  EXPECT_TRUE(range_changed);
  for (const char* f : {"truth.json", "detections.geojson", "track.geojson", "global_mosaic.tif",
                        "global_mosaic.png", "global_mosaic.pgw", "global_mosaic.kml"}) {
    EXPECT_TRUE(std::filesystem::exists(dir + "/" + f)) << f;
  }
  std::string info;
  ASSERT_EQ(test::RunCommand("gdalinfo -json " + dir + "/global_mosaic.tif", &info), 0) << info;
  EXPECT_NE(info.find("UTM zone 31N"), std::string::npos);
  // The second look came on top of the planned pings, and the plan was flown to its end.
  EXPECT_GT(report["frames_processed"].get<int>(), report["frames_requested"].get<int>());
  std::ifstream truth_in(dir + "/truth.json");
  const auto truth = nlohmann::json::parse(truth_in);
  int detour = 0, planned = 0;
  for (const auto& f : truth["frames"]) (f.value("detour", false) ? detour : planned)++;
  EXPECT_GT(detour, 0);
  EXPECT_EQ(planned, report["frames_requested"].get<int>());
  EXPECT_FALSE(truth["frames"].back().value("detour", true));  // Back on the survey at the end.
}

TEST(Demo, RefusesLossWithoutAModemAndAnUnknownModem) {
  std::string out;
  EXPECT_EQ(test::RunCommand(
                test::BinDir() + "/fls-demo --scenario transect --loss 0.1 --out /tmp/x", &out),
            2);
  EXPECT_NE(out.find("--modem"), std::string::npos) << out;
  EXPECT_EQ(test::RunCommand(test::BinDir() + "/fls-demo --modem tin-can --out /tmp/x", &out), 2);
  EXPECT_NE(out.find("tin-can"), std::string::npos) << out;
}

// A fleet: two vehicles, each its own fls-subsea, fls-link-sim and key, into one fls-topside.
// Each vehicle's mosaic, truth and figures are its own, and the report adds them up. Every
// partial goes whole (--send-threshold 0): on a 30-ping transect the ATR's count is 0 to 4
// objects, depending on the ping at which the script's range change lands, and a vehicle whose
// partials all went as summaries has no coarse mosaic (it failed so once under ASan).
TEST(Demo, AFleetOfTwoGivesEachVehicleItsOwnMosaicTruthKeyAndFigures) {
  const std::string dir = test::TempDir("demo_fleet");
  // An earlier one-vehicle mission's outputs, a larger fleet's, and the user's own file.
  std::ofstream(dir + "/global_mosaic.png") << "earlier";
  std::filesystem::create_directories(dir + "/auv-3");
  std::ofstream(dir + "/notes.txt") << "mine";
  std::string out;
  const int rc = test::RunCommand(
      test::BinDir() +
          "/fls-demo --vehicles 2 --scenario transect --frames 30 --bitrate-bps 1000000 "
          "--no-go-back --send-threshold 0 --delay-ms 100 --warp 4 --out " +
          dir,
      &out);
  ASSERT_EQ(rc, 0) << out;
  const auto report = test::ReadJson(dir + "/report.json");
  EXPECT_EQ(report["vehicle_count"], 2);
  EXPECT_EQ(report["link_sealed"], true);
  ASSERT_TRUE(report.contains("vehicles")) << report.dump();
  uint64_t frames = 0, received = 0, acked = 0;
  std::vector<std::string> truths, keys;
  for (const std::string name : {"auv-1", "auv-2"}) {
    SCOPED_TRACE(name);
    ASSERT_TRUE(report["vehicles"].contains(name)) << report["vehicles"].dump();
    const auto& v = report["vehicles"][name];
    EXPECT_EQ(v["frames_processed"], 30);
    EXPECT_GE(v["partial_mosaics_sent"].get<int>(), 1);
    EXPECT_EQ(v["partial_mosaics_received"], v["partial_mosaics_sent"]);
    EXPECT_EQ(v["partial_summaries_sent"], 0);  // --send-threshold 0 reached the vehicle.
    EXPECT_GE(v["commands_acked"].get<int>(), 1);
    EXPECT_EQ(v["commands_acked"], v["commands_sent"]);
    EXPECT_GT(v["bytes_subsea_to_topside"].get<int>(), 8000);
    frames += v["frames_processed"].get<uint64_t>();
    received += v["partial_mosaics_received"].get<uint64_t>();
    acked += v["commands_acked"].get<uint64_t>();
    const std::string vdir = dir + "/" + name;
    for (const char* f : {"truth.json", "detections.geojson", "track.geojson", "global_mosaic.pgw",
                          "global_mosaic.tif", "global_mosaic.kml"}) {
      EXPECT_TRUE(std::filesystem::exists(vdir + "/" + f)) << f;
    }
    const cv::Mat png = cv::imread(vdir + "/global_mosaic.png", cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(png.empty());
    ASSERT_EQ(png.channels(), 4);
    std::vector<cv::Mat> planes;
    cv::split(png, planes);
    EXPECT_GT(cv::countNonZero(planes[3]), png.total() / 3);
    truths.push_back(test::ReadText(vdir + "/truth.json"));
    const std::string key = dir + "/keys/" + name + ".key";
    keys.push_back(test::ReadText(key));
    EXPECT_FALSE(keys.back().empty()) << key;
    EXPECT_EQ(std::filesystem::status(key).permissions() & std::filesystem::perms::all,
              std::filesystem::perms::owner_read | std::filesystem::perms::owner_write)
        << key;
  }
  EXPECT_EQ(report["frames_processed"], frames);
  EXPECT_EQ(report["partial_mosaics_received"], received);
  EXPECT_EQ(report["commands_acked"], acked);
  // Each vehicle surveyed its own seabed (seed + 1) under its own key: not one copied twice.
  EXPECT_NE(truths[0], truths[1]);
  EXPECT_NE(keys[0], keys[1]);
  EXPECT_NE(test::ReadText(dir + "/auv-1/global_mosaic.png"),
            test::ReadText(dir + "/auv-2/global_mosaic.png"));
  // Nothing of a fleet lands in OUT/ itself, and what earlier missions left there is gone; the
  // user's own file stays.
  EXPECT_FALSE(std::filesystem::exists(dir + "/global_mosaic.png"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/auv-3"));
  EXPECT_EQ(test::ReadText(dir + "/notes.txt"), "mine");
}

TEST(Demo, RefusesAFleetOfNoneOrOfMoreThanEight) {
  for (const char* n : {"0", "9"}) {
    std::string out;
    EXPECT_EQ(
        test::RunCommand(test::BinDir() + "/fls-demo --vehicles " + n + " --out /tmp/x", &out), 2)
        << n;
    EXPECT_NE(out.find("vehicles must be 1..8"), std::string::npos) << out;
  }
}

}  // namespace
}  // namespace fls
