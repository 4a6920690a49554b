#include "fls/topside/station.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "fls/common/envelope.h"
#include "fls/common/gis_export.h"
#include "fls/common/tile_mosaic.h"
#include "fls/testing/test_support.h"

namespace fls::topside {
namespace {

config::TopsideConfig Config(const std::string& out) {
  config::TopsideConfig c;
  c.set_out_dir(out);
  return c;
}

std::vector<uint8_t> FromVehicle(wire::MessageKind kind, const google::protobuf::MessageLite& m) {
  static uint64_t id = 1;
  return MakeEnvelope(1, kVesselId, id++, kind, 0.0, m);
}

wire::PartialMosaic Partial(uint64_t id) {
  TileMosaic m(0.5, 32);
  m.AddRaster(10000 + 10 * static_cast<int64_t>(id), -9000000,
              cv::Mat(20, 30, CV_8UC1, cv::Scalar(120)), cv::Mat());
  wire::PartialMosaic p;
  EXPECT_OK(EncodePartialImage(m, m.Bounds(), {31, true}, 85, 1, &p));
  p.set_id(id);
  p.set_vehicle_id(1);
  return p;
}

wire::VehicleStatus Status(wire::MissionState state, uint64_t partials_sent) {
  wire::VehicleStatus st;
  st.set_mission_state(state);
  st.set_partial_mosaics_sent(partials_sent);
  return st;
}

TEST(Station, SendsCommandsOnceTheVehicleIsHeard) {
  auto c = Config(test::TempDir("station"));
  c.add_command("set_range { range_m: 40 }");
  auto s = Station::Create(c);
  ASSERT_OK(s);
  Station::Outbox out;
  s.value()->Tick(0, &out);
  EXPECT_TRUE(out.empty());  // Nobody to send to yet.
  s.value()->HandleMessage(
      FromVehicle(wire::KIND_VEHICLE_STATUS, Status(wire::MISSION_SURVEYING, 0)), 1, &out);
  ASSERT_EQ(out.size(), 1u);
  auto env = ParseEnvelope(out[0]);
  ASSERT_OK(env);
  EXPECT_EQ(env->destination_id(), 1u);
  wire::Command cmd;
  ASSERT_OK(ParsePayload(env.value(), &cmd));
  EXPECT_EQ(cmd.set_range().range_m(), 40);
  EXPECT_EQ(cmd.id(), 1u);
}

TEST(Station, TheScriptedOperatorSendsOneGoBackToTheFirstDetectionEvenAcrossARestart) {
  const std::string dir = test::TempDir("station_first_detection");
  auto c = Config(dir);
  c.set_go_back_first_detection_radius_m(15);
  c.set_go_back_first_detection_min_score(0.3);
  auto with_detection = [](uint64_t id, uint32_t det, double score, double lat) {
    wire::PartialMosaic p = Partial(id);
    wire::Detection* d = p.add_detections();
    d->set_id(det);
    d->set_lat_deg(lat);
    d->set_lon_deg(5.93);
    d->set_score(score);
    return p;
  };
  auto go_backs = [](const Station& st) {
    std::vector<wire::GoBack> out;
    for (const auto& [id, t] : st.commands().commands()) {
      if (t.command.has_go_back()) out.push_back(t.command.go_back());
    }
    return out;
  };
  {
    auto created = Station::Create(c);
    ASSERT_OK(created);
    Station& st = *created.value();
    ASSERT_OK(st.OpenCommandLog(dir + "/console.commands"));
    ASSERT_OK(st.OpenLog(dir + "/received.frames"));
    Station::Outbox out;
    st.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, with_detection(1, 1, 0.2, 43.1)), 1,
                     &out);
    EXPECT_TRUE(go_backs(st).empty()) << "below the score";
    st.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, with_detection(2, 2, 0.6, 43.2)), 2,
                     &out);
    st.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, with_detection(3, 3, 0.9, 43.3)), 3,
                     &out);
    const auto g = go_backs(st);
    ASSERT_EQ(g.size(), 1u);
    EXPECT_EQ(g[0].lat_deg(), 43.2);
    EXPECT_EQ(g[0].lon_deg(), 5.93);
    EXPECT_EQ(g[0].radius_m(), 15);
  }
  auto created = Station::Create(c);
  ASSERT_OK(created);
  Station& st = *created.value();
  ASSERT_OK(st.OpenCommandLog(dir + "/console.commands"));
  ASSERT_OK(st.OpenLog(dir + "/received.frames"));
  Station::Outbox out;
  st.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, with_detection(4, 4, 0.9, 43.4)), 4,
                   &out);
  const auto g = go_backs(st);
  ASSERT_EQ(g.size(), 1u) << "the restarted station still has it, and sends no second one";
  EXPECT_EQ(g[0].lat_deg(), 43.2);
}

TEST(Station, IsCompleteOnlyWhenEveryPartialIsInAndEveryCommandAnswered) {
  auto c = Config(test::TempDir("station"));
  c.add_command("set_tilt { tilt_deg: 5 }");
  auto created = Station::Create(c);
  ASSERT_OK(created);
  Station& s = *created.value();
  Station::Outbox out;
  s.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, Partial(1)), 1, &out);
  s.HandleMessage(FromVehicle(wire::KIND_VEHICLE_STATUS, Status(wire::MISSION_COMPLETE, 2)), 2,
                  &out);
  EXPECT_FALSE(s.Complete());  // Partial 2 is missing.
  s.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, Partial(2)), 3, &out);
  s.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, Partial(2)), 3, &out);  // Duplicate.
  EXPECT_FALSE(s.Complete());  // The command is unanswered.
  wire::CommandAck ack;
  ack.set_command_id(1);
  ack.set_result(wire::CommandAck::ACCEPTED);
  s.HandleMessage(FromVehicle(wire::KIND_COMMAND_ACK, ack), 4, &out);
  EXPECT_TRUE(s.Complete());
  EXPECT_EQ(s.counters().partial_mosaics_received, 2u);
  EXPECT_EQ(s.counters().partial_mosaics_duplicate, 1u);
}

TEST(Station, APartialTheVehicleGaveUpIsMarkedLostAndCountsAsAccountedFor) {
  auto created = Station::Create(Config(test::TempDir("station_lost")));
  ASSERT_OK(created);
  Station& s = *created.value();
  Station::Outbox out;
  s.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, Partial(1)), 1, &out);
  wire::VehicleStatus done = Status(wire::MISSION_COMPLETE, 3);
  s.HandleMessage(FromVehicle(wire::KIND_VEHICLE_STATUS, done), 2, &out);
  EXPECT_FALSE(s.Complete());  // Partials 2 and 3 are neither in nor given up.
  // The vehicle's link gave up 2 and 3; 1 (already in) is listed too and is not lost.
  for (uint64_t id : {1, 2, 3}) done.add_partials_given_up(id);
  done.set_partial_mosaics_given_up(3);
  s.HandleMessage(FromVehicle(wire::KIND_VEHICLE_STATUS, done), 3, &out);
  EXPECT_TRUE(s.Complete());
  EXPECT_EQ(s.partials_lost(), (std::set<uint64_t>{2, 3}));
  EXPECT_EQ(s.StatsJson()["partial_mosaics_lost"], 2);
  EXPECT_EQ(s.StatsJson()["vehicle"]["partial_mosaics_given_up"], 3);
  // Said again in the next status: still counted once each.
  s.HandleMessage(FromVehicle(wire::KIND_VEHICLE_STATUS, done), 4, &out);
  EXPECT_EQ(s.partials_lost().size(), 2u);
  // One that arrives after all (its ACK was what got lost) is in, not lost.
  s.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, Partial(3)), 5, &out);
  EXPECT_EQ(s.partials_lost(), (std::set<uint64_t>{2}));
  EXPECT_EQ(s.counters().partial_mosaics_received, 2u);
  EXPECT_TRUE(s.Complete());
}

TEST(Station, AVehiclesLinkProblemIsShownInTheStats) {
  auto created = Station::Create(Config(test::TempDir("station_link_problem")));
  ASSERT_OK(created);
  Station& s = *created.value();
  Station::Outbox out;
  wire::VehicleStatus st = Status(wire::MISSION_SURVEYING, 0);
  st.set_link_problem("modem hello refused (1-byte packets, forged): too small");
  st.set_link_hellos_refused(4);
  st.set_messages_undeliverable(7);
  s.HandleMessage(FromVehicle(wire::KIND_VEHICLE_STATUS, st), 1, &out);
  const nlohmann::json v = s.StatsJson()["vehicle"];
  EXPECT_EQ(v["link_problem"], st.link_problem());
  EXPECT_EQ(v["link_hellos_refused"], 4);
  EXPECT_EQ(v["messages_undeliverable"], 7);
}

TEST(Station, GarbageFromTheLinkIsCountedNotFatal) {
  auto created = Station::Create(Config(test::TempDir("station")));
  ASSERT_OK(created);
  Station& s = *created.value();
  Station::Outbox out;
  s.HandleMessage(std::vector<uint8_t>{9, 9, 9}, 0, &out);
  wire::PartialMosaic broken = Partial(1);
  broken.set_mask("xx");
  s.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, broken), 0, &out);
  EXPECT_EQ(s.counters().messages_bad, 1u);
  EXPECT_EQ(s.counters().partial_mosaics_bad, 1u);
  EXPECT_TRUE(s.mosaic().empty());
}

TEST(Station, KeepsSummariesAndEachDetectionOnce) {
  auto s = Station::Create(Config(test::TempDir("station")));
  ASSERT_OK(s);
  Station& st = *s.value();
  Station::Outbox out;
  wire::PartialSummary summary;
  summary.set_id(1);
  summary.set_frame_count(10);
  summary.set_covered_m2(850);
  summary.set_object_count(0);
  st.HandleMessage(FromVehicle(wire::KIND_PARTIAL_SUMMARY, summary), 1, &out);
  wire::PartialMosaic p = Partial(2);
  for (uint32_t id : {7u, 8u}) {
    wire::Detection* d = p.add_detections();
    d->set_id(id);
    d->set_x_m(id);
  }
  st.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, p), 2, &out);
  // A detail mosaic of the same place repeats detection 8 and adds 9.
  wire::PartialMosaic detail = Partial(3);
  detail.set_detail(true);
  for (uint32_t id : {8u, 9u}) detail.add_detections()->set_id(id);
  st.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, detail), 3, &out);
  EXPECT_EQ(st.counters().partial_summaries_received, 1u);
  ASSERT_EQ(st.summaries().size(), 1u);
  EXPECT_EQ(st.summaries().front().covered_m2(), 850);
  EXPECT_EQ(st.detections().size(), 3u);
  const nlohmann::json j = st.StatsJson();
  EXPECT_EQ(j["detections_topside"], 3);
  EXPECT_EQ(j["partial_summaries_received"], 1);
  EXPECT_EQ(j["detections"].size(), 3u);
  // A summary that does not parse is counted, not fatal.
  std::vector<uint8_t> bad = FromVehicle(wire::KIND_PARTIAL_SUMMARY, summary);
  bad.resize(bad.size() - 3);
  st.HandleMessage(bad, 4, &out);
  EXPECT_EQ(st.counters().partial_summaries_received, 1u);
  EXPECT_GE(st.counters().messages_bad, 1u);
}

TEST(Station, ExportsAPngWithAlphaAndAWorldFile) {
  const std::string dir = test::TempDir("station");
  auto created = Station::Create(Config(dir));
  ASSERT_OK(created);
  Station::Outbox out;
  created.value()->HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, Partial(1)), 0, &out);
  ASSERT_OK(created.value()->Export(dir));
  const cv::Mat png = cv::imread(dir + "/global_mosaic.png", cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(png.empty());
  EXPECT_EQ(png.channels(), 4);
  EXPECT_EQ(png.cols, 30);
  EXPECT_EQ(png.at<cv::Vec4b>(5, 5)[3], 255);
  std::ifstream pgw(dir + "/global_mosaic.pgw");
  double a, d, b, e, x, y;
  pgw >> a >> d >> b >> e >> x >> y;
  EXPECT_DOUBLE_EQ(a, 0.5);
  EXPECT_DOUBLE_EQ(e, -0.5);
  EXPECT_NEAR(x, (10000 + 10) * 0.5 + 0.25, 1e-6);  // Centre of the top-left cell.
  EXPECT_NEAR(y, 9000000 * 0.5 - 0.25, 1e-6);
}

TEST(Station, ExportsAGeoTiffAKmlAndGeoJsonThatAgreeWithTheMosaic) {
  const std::string dir = test::TempDir("station_gis");
  auto created = Station::Create(Config(dir));
  ASSERT_OK(created);
  Station& st = *created.value();
  Station::Outbox out;
  wire::PartialMosaic p = Partial(1);
  wire::Detection* d = p.add_detections();
  d->set_id(4);
  d->set_lat_deg(43.1);
  d->set_lon_deg(5.93);
  p.mutable_vehicle_pose()->set_lat_deg(43.0999);
  p.mutable_vehicle_pose()->set_lon_deg(5.9301);
  p.mutable_vehicle_pose()->set_timestamp_s(12);
  st.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, p), 12, &out);
  // Statuses add to the track in time order, whatever order they come in; repeats once.
  for (double t : {20.0, 5.0, 20.0}) {
    wire::VehicleStatus status = Status(wire::MISSION_SURVEYING, 1);
    status.mutable_pose()->set_lat_deg(43.1 + t * 1e-5);
    status.mutable_pose()->set_lon_deg(5.93);
    status.mutable_pose()->set_timestamp_s(t);
    st.HandleMessage(FromVehicle(wire::KIND_VEHICLE_STATUS, status), t, &out);
  }
  ASSERT_EQ(st.track().size(), 3u);
  EXPECT_EQ(st.track()[0].timestamp_s(), 5.0);
  EXPECT_EQ(st.track()[2].timestamp_s(), 20.0);
  ASSERT_OK(st.Export(dir));
  // The GeoTIFF sits where the world file says, in the zone's CRS.
  auto info = ReadGeoTiffGeoref(dir + "/global_mosaic.tif");
  ASSERT_OK(info);
  EXPECT_EQ(info->epsg, 32631);
  EXPECT_EQ(info->width, 30);
  EXPECT_EQ(info->height, 20);
  EXPECT_DOUBLE_EQ(info->cell_m, 0.5);
  EXPECT_NEAR(info->top_left_easting_m, (10000 + 10) * 0.5, 1e-6);
  EXPECT_NEAR(info->top_left_northing_m, 9000000 * 0.5, 1e-6);
  std::ifstream kml_in(dir + "/global_mosaic.kml");
  const std::string kml((std::istreambuf_iterator<char>(kml_in)), {});
  EXPECT_NE(kml.find("<href>global_mosaic.png</href>"), std::string::npos);
  std::ifstream det_in(dir + "/detections.geojson");
  const auto det = nlohmann::json::parse(det_in);
  ASSERT_EQ(det["features"].size(), 1u);
  EXPECT_DOUBLE_EQ(det["features"][0]["geometry"]["coordinates"][0].get<double>(), 5.93);
  std::ifstream track_in(dir + "/track.geojson");
  const auto track = nlohmann::json::parse(track_in);
  ASSERT_EQ(track["features"].size(), 1u);
  EXPECT_EQ(track["features"][0]["geometry"]["coordinates"].size(), 3u);
}

TEST(Station, BeforeAnyPartialItExportsEmptyCollectionsAndNoRaster) {
  const std::string dir = test::TempDir("station_gis_empty");
  auto created = Station::Create(Config(dir));
  ASSERT_OK(created);
  ASSERT_OK(created.value()->Export(dir));
  std::ifstream det_in(dir + "/detections.geojson");
  EXPECT_EQ(nlohmann::json::parse(det_in)["features"].size(), 0u);
  EXPECT_FALSE(std::filesystem::exists(dir + "/global_mosaic.tif"));
}

TEST(Station, ARestartedStationHasItsMosaicDetectionsAndTrackBack) {
  const std::string dir = test::TempDir("station_restart");
  const std::string log = dir + "/received.frames";
  cv::Mat before_values, before_alpha;
  size_t before_detections = 0, before_track = 0;
  {
    auto created = Station::Create(Config(dir));
    ASSERT_OK(created);
    Station& st = *created.value();
    ASSERT_OK(st.OpenLog(log));
    Station::Outbox out;
    for (uint64_t id : {1u, 2u, 1u}) {  // The last one a duplicate.
      wire::PartialMosaic p = Partial(id);
      p.add_detections()->set_id(static_cast<uint32_t>(10 + id));
      p.mutable_vehicle_pose()->set_lat_deg(43.1);
      p.mutable_vehicle_pose()->set_lon_deg(5.93 + 1e-5 * static_cast<double>(id));
      p.mutable_vehicle_pose()->set_timestamp_s(static_cast<double>(id));
      st.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, p), 1, &out);
    }
    ASSERT_EQ(st.counters().partial_mosaics_received, 2u);
    const TileMosaic& m = *st.mosaic().mosaic();
    m.Render(m.Bounds(), &before_values, &before_alpha);
    before_detections = st.detections().size();
    before_track = st.track().size();
  }  // Gone, as if killed: the log is all that is left.
  auto created = Station::Create(Config(dir));
  ASSERT_OK(created);
  Station& st = *created.value();
  ASSERT_OK(st.OpenLog(log));
  EXPECT_EQ(st.counters().messages_restored, 3u);
  EXPECT_EQ(st.counters().partial_mosaics_received, 2u);
  EXPECT_EQ(st.detections().size(), before_detections);
  EXPECT_EQ(st.track().size(), before_track);
  ASSERT_FALSE(st.mosaic().empty());
  const TileMosaic& m = *st.mosaic().mosaic();
  cv::Mat values, alpha;
  m.Render(m.Bounds(), &values, &alpha);
  ASSERT_EQ(values.size(), before_values.size());
  EXPECT_EQ(cv::countNonZero(values != before_values), 0);  // Pixel for pixel.
  EXPECT_EQ(cv::countNonZero(alpha != before_alpha), 0);
  // What comes after the restart is kept too, and a partial already in is still a duplicate.
  Station::Outbox out;
  st.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, Partial(2)), 5, &out);
  st.HandleMessage(FromVehicle(wire::KIND_PARTIAL_MOSAIC, Partial(3)), 5, &out);
  EXPECT_EQ(st.counters().partial_mosaics_received, 3u);
}

TEST(Station, BadCommandTextIsRefusedWithItsPosition) {
  auto c = Config(test::TempDir("station"));
  c.add_command("set_range { range: 40 }");
  auto s = Station::Create(c);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("command 1"), std::string::npos) << s.status().message();
  EXPECT_NE(s.status().message().find("column"), std::string::npos) << s.status().message();
}

TEST(TopsideConfig, ValidationNamesTheField) {
  config::TopsideConfig c;
  EXPECT_NE(ValidateConfig(c).message().find("out_dir"), std::string::npos);
  c.set_out_dir("x");
  c.set_command_retry_s(0);
  EXPECT_NE(ValidateConfig(c).message().find("command_retry_s"), std::string::npos);
  c.set_command_retry_s(30);
  c.set_serve_address("1.2.3.999");
  EXPECT_NE(ValidateConfig(c).message().find("serve_address '1.2.3.999'"), std::string::npos);
  c.set_serve_address("::1");
  c.set_go_back_first_detection_radius_m(-1);
  EXPECT_NE(ValidateConfig(c).message().find("go_back_first_detection_radius_m"),
            std::string::npos);
}

}  // namespace
}  // namespace fls::topside
