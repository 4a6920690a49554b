#include "fls/subsea/vehicle.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <optional>

#include "fls/common/envelope.h"
#include "fls/common/recording.h"
#include "fls/testing/test_support.h"

namespace fls::subsea {
namespace {

config::SubseaConfig SmallMission(uint32_t frames = 25) {
  config::SubseaConfig c;
  c.mutable_sim()->set_frames(frames);
  c.mutable_sim()->set_beams(64);
  c.mutable_sim()->set_samples(128);
  c.mutable_sim()->set_range_m(30);
  c.mutable_partials()->set_every_frames(10);
  c.mutable_atr()->set_send_threshold(0);  // Every partial sent whole (the trigger has its tests).
  return c;
}

constexpr uint32_t kTargetMissionFrames = 150;  // 15 s, a quarter of the circle: broadside.

// A target alone on flat sand, circled by an ASV looking at it (the sonar model's own
// resolution, so the ATR's defaults apply): the trigger's test mission.
config::SubseaConfig TargetMission(uint32_t send_threshold) {
  config::SubseaConfig c;
  c.mutable_sim()->set_scenario("circle");
  c.mutable_sim()->set_frames(kTargetMissionFrames);
  c.mutable_sim()->set_targets(1);
  c.mutable_sim()->set_clutter(0);
  c.mutable_sim()->set_seabed("flat");
  c.mutable_sim()->set_range_m(30);
  c.mutable_partials()->set_every_frames(10);
  c.mutable_atr()->set_send_threshold(send_threshold);
  return c;
}

std::vector<wire::Envelope> Parse(const Vehicle::Outbox& out) {
  std::vector<wire::Envelope> envs;
  for (const auto& b : out) {
    auto e = ParseEnvelope(b);
    EXPECT_TRUE(e.ok());
    if (e.ok()) envs.push_back(e.value());
  }
  return envs;
}

std::vector<uint8_t> CommandBytes(const wire::Command& c, uint32_t to = 1) {
  return MakeEnvelope(kVesselId, to, 1, wire::KIND_COMMAND, 0.0, c);
}

// Runs a mission to its end; everything it sent, parsed.
std::vector<wire::Envelope> RunAll(Vehicle& v) {
  Vehicle::Outbox out;
  for (int i = 0; v.Ping(i * 0.1, &out); ++i) {
  }
  return Parse(out);
}

wire::CommandAck OnlyAck(const Vehicle::Outbox& out) {
  const auto envs = Parse(out);
  EXPECT_EQ(envs.size(), 1u);
  wire::CommandAck ack;
  if (!envs.empty()) {
    EXPECT_TRUE(ParsePayload(envs.back(), &ack).ok());
  }
  return ack;
}

wire::VehicleStatus StatusOf(Vehicle& v) {
  auto env = ParseEnvelope(v.MakeStatus(0, 0, 0));
  EXPECT_TRUE(env.ok());
  wire::VehicleStatus st;
  if (env.ok()) {
    EXPECT_TRUE(ParsePayload(*env, &st).ok());
  }
  return st;
}

std::unique_ptr<Vehicle> Make(const config::SubseaConfig& c) {
  EXPECT_TRUE(ValidateConfig(c).ok()) << ValidateConfig(c).message();
  auto v = Vehicle::Create(c);
  EXPECT_TRUE(v.ok());
  return std::move(v.value());
}

TEST(Vehicle, PublishesAPartialMosaicEveryNFramesAndAtTheEnd) {
  auto v = Make(SmallMission(25));
  Vehicle::Outbox out;
  int pings = 0;
  while (v->Ping(pings * 0.1, &out)) ++pings;
  EXPECT_EQ(pings, 25);
  EXPECT_TRUE(v->mission_complete());
  const auto envs = Parse(out);
  ASSERT_EQ(envs.size(), 3u);
  const uint32_t expected_frames[] = {10, 10, 5};
  for (size_t i = 0; i < envs.size(); ++i) {
    ASSERT_EQ(envs[i].kind(), wire::KIND_PARTIAL_MOSAIC);
    wire::PartialMosaic pm;
    ASSERT_OK(ParsePayload(envs[i], &pm));
    EXPECT_EQ(pm.id(), i + 1);
    EXPECT_EQ(pm.frame_count(), expected_frames[i]);
    EXPECT_EQ(pm.first_frame(), i * 10);
    EXPECT_EQ(pm.georef().utm_zone(), 31);  // The default origin, 5.93 E.
    auto raster = DecodePartialImage(pm, 10'000'000);
    ASSERT_OK(raster);
    EXPECT_GT(cv::countNonZero(raster->mask), 1000);
  }
  EXPECT_EQ(v->counters().partial_mosaics_sent, 3u);
}

// Gates at the places the vehicle was at pings 8 and 30 (a first run tells where): the one
// partial holds just those pings, and a partial's frames never span the gates' outside.
TEST(Vehicle, GatedPartialMosaicHoldsOnlyTheTransectBetweenItsGates) {
  config::SubseaConfig c = SmallMission(40);
  c.mutable_partials()->set_every_frames(0);
  c.mutable_partials()->set_max_heading_span_deg(0);
  std::vector<Eigen::Vector2d> track;
  {
    config::SubseaConfig first = c;
    first.mutable_partials()->set_every_frames(1000);
    auto v = Make(first);
    Vehicle::Outbox out;
    for (int i = 0; v->Ping(i * 0.1, &out); ++i) track.push_back(v->position());
  }
  ASSERT_EQ(track.size(), 40u);
  auto frame = geo::LocalFrame::Create({c.origin_lat_deg(), c.origin_lon_deg()});
  ASSERT_OK(frame);
  const auto start = frame->ToLatLon(track[8]), stop = frame->ToLatLon(track[30]);
  ASSERT_OK(start);
  ASSERT_OK(stop);
  auto* gate = c.mutable_partials()->add_gates();
  gate->set_start_lat_deg(start->lat_deg);
  gate->set_start_lon_deg(start->lon_deg);
  gate->set_stop_lat_deg(stop->lat_deg);
  gate->set_stop_lon_deg(stop->lon_deg);
  // Half the distance from a gate point to the nearest other ping: exactly one ping is inside
  // each gate, whatever the navigation's noise.
  double nearest = 1e9;
  for (size_t j = 0; j < track.size(); ++j) {
    if (j != 8) nearest = std::min(nearest, (track[j] - track[8]).norm());
    if (j != 30) nearest = std::min(nearest, (track[j] - track[30]).norm());
  }
  ASSERT_GT(nearest, 0.0);
  gate->set_radius_m(0.5 * nearest);
  auto v = Make(c);
  Vehicle::Outbox out;
  for (int i = 0; v->Ping(i * 0.1, &out); ++i) {
  }
  const auto envs = Parse(out);
  ASSERT_EQ(envs.size(), 1u);
  wire::PartialMosaic pm;
  ASSERT_OK(ParsePayload(envs[0], &pm));
  EXPECT_EQ(pm.first_frame(), 8u);
  EXPECT_EQ(pm.last_frame(), 30u);
  EXPECT_EQ(pm.frame_count(), 23u);
}

// On an orbit each partial spans at most the heading limit (true headings, with a margin for the
// navigation's heading noise), and together they cover the whole turn.
TEST(Vehicle, CircularMissionPublishesAPartialPerHeadingSpan) {
  constexpr double kSpanDeg = 30, kHeadingNoiseDeg = 2;
  config::SubseaConfig c = SmallMission(150);
  c.mutable_sim()->set_scenario("circle");
  c.mutable_partials()->set_every_frames(0);
  c.mutable_partials()->set_max_heading_span_deg(kSpanDeg);
  auto v = Make(c);
  Vehicle::Outbox out;
  std::vector<double> heading;  // True, unwrapped.
  for (int i = 0; v->Ping(i * 0.1, &out); ++i) {
    const double h = v->simulator()->true_pose().heading_deg;
    heading.push_back(heading.empty() ? h
                                      : heading.back() + std::remainder(h - heading.back(), 360.0));
  }
  const double turn = std::abs(heading.back() - heading.front());
  ASSERT_GT(turn, 2 * kSpanDeg) << "the orbit must turn enough to need several partials";
  const auto envs = Parse(out);
  uint64_t frames = 0;
  for (const auto& e : envs) {
    wire::PartialMosaic pm;
    ASSERT_OK(ParsePayload(e, &pm));
    const auto [lo, hi] = std::minmax_element(heading.begin() + pm.first_frame(),
                                              heading.begin() + pm.last_frame() + 1);
    EXPECT_LE(*hi - *lo, kSpanDeg + kHeadingNoiseDeg) << "partial " << pm.id();
    frames += pm.frame_count();
  }
  EXPECT_EQ(frames, heading.size());  // Every ping in exactly one partial.
  EXPECT_NEAR(static_cast<double>(envs.size()), std::ceil(turn / kSpanDeg), 1.0);
}

TEST(SubseaConfig, ZeroFrameLimitNeedsAnotherPartialPolicy) {
  config::SubseaConfig c = SmallMission();
  c.mutable_partials()->set_every_frames(0);
  const Status s = ValidateConfig(c);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("every_frames 0"), std::string::npos) << s.message();
  c.mutable_partials()->add_gates()->set_radius_m(5);
  EXPECT_NE(ValidateConfig(c).message().find("partials.gates[0] needs"), std::string::npos)
      << ValidateConfig(c).message();
}

TEST(Vehicle, SetRangeIsAcceptedThenExecutedOnTheNextPing) {
  auto v = Make(SmallMission());
  Vehicle::Outbox out;
  v->Ping(0, &out);
  out.clear();
  wire::Command c;
  c.set_id(4);
  c.mutable_set_range()->set_range_m(20);
  v->HandleMessage(CommandBytes(c), 0.05, &out);
  wire::CommandAck ack = OnlyAck(out);
  EXPECT_EQ(ack.result(), wire::CommandAck::ACCEPTED);
  EXPECT_FALSE(ack.executed());
  out.clear();
  v->Ping(0.1, &out);
  ack = OnlyAck(out);
  EXPECT_EQ(ack.command_id(), 4u);
  EXPECT_TRUE(ack.executed());
  EXPECT_EQ(v->range_m(), 20);
}

TEST(Vehicle, RejectsSettingsOutsideTheSonarsLimitsWithAReason) {
  auto v = Make(SmallMission());
  const double tilt_deg = v->simulator()->tilt_deg();
  Vehicle::Outbox out;
  wire::Command c;
  c.set_id(1);
  c.mutable_set_range()->set_range_m(500);
  v->HandleMessage(CommandBytes(c), 0, &out);
  wire::CommandAck ack = OnlyAck(out);
  EXPECT_EQ(ack.result(), wire::CommandAck::REJECTED);
  EXPECT_NE(ack.reason().find("outside"), std::string::npos) << ack.reason();
  out.clear();
  EXPECT_EQ(ack.reason(), "range_m 500 is outside the sonar's 5..100 m");
  out.clear();
  c.set_id(2);
  c.mutable_set_tilt()->set_tilt_deg(-40);
  v->HandleMessage(CommandBytes(c), 0, &out);
  ack = OnlyAck(out);
  EXPECT_EQ(ack.result(), wire::CommandAck::REJECTED);
  EXPECT_EQ(ack.reason(), "tilt_deg -40 is outside the sonar's 0..30 deg");
  out.clear();
  c.set_id(3);
  c.mutable_set_tilt()->set_tilt_deg(31);
  v->HandleMessage(CommandBytes(c), 0, &out);
  EXPECT_EQ(OnlyAck(out).reason(), "tilt_deg 31 is outside the sonar's 0..30 deg");
  EXPECT_EQ(v->simulator()->range_m(), 30);  // Unchanged.
  EXPECT_EQ(v->simulator()->tilt_deg(), tilt_deg);
}

TEST(Vehicle, ExecutesACommandIdOnceAndAnswersRepeats) {
  auto v = Make(SmallMission());
  Vehicle::Outbox out;
  wire::Command c;
  c.set_id(9);
  c.mutable_set_range()->set_range_m(20);
  v->HandleMessage(CommandBytes(c), 0, &out);
  c.mutable_set_range()->set_range_m(40);  // Same id, other content: a repeat, not a new order.
  out.clear();
  v->HandleMessage(CommandBytes(c), 1, &out);
  EXPECT_EQ(OnlyAck(out).command_id(), 9u);
  EXPECT_EQ(v->simulator()->range_m(), 20);
  EXPECT_EQ(v->counters().commands_duplicate, 1u);
  EXPECT_EQ(v->counters().commands_received, 1u);
}

TEST(Vehicle, GarbageAndOtherVehiclesMessagesAreDroppedWithoutAnswer) {
  auto v = Make(SmallMission());
  Vehicle::Outbox out;
  const std::vector<uint8_t> junk = {1, 2, 3, 4, 5, 6, 7};
  v->HandleMessage(junk, 0, &out);
  wire::Command c;
  c.set_id(1);
  c.mutable_set_tilt()->set_tilt_deg(5);
  v->HandleMessage(CommandBytes(c, /*to=*/2), 0, &out);
  EXPECT_TRUE(out.empty());
  EXPECT_EQ(v->counters().messages_bad, 1u);
  EXPECT_EQ(v->counters().messages_ignored, 1u);
}

TEST(Vehicle, RequestDetailAnswersWithADetailMosaicOrRejectsOutside) {
  auto v = Make(SmallMission());
  Vehicle::Outbox out;
  for (int i = 0; i < 5; ++i) v->Ping(i * 0.1, &out);
  out.clear();
  auto frame = geo::LocalFrame::Create({43.095, 5.93});
  ASSERT_OK(frame);
  auto a = frame->ToLatLon({8, -4});
  auto b = frame->ToLatLon({16, 4});
  ASSERT_OK(a);
  ASSERT_OK(b);
  wire::Command c;
  c.set_id(3);
  auto* box = c.mutable_request_detail()->mutable_box();
  box->set_min_lat_deg(a->lat_deg);
  box->set_min_lon_deg(a->lon_deg);
  box->set_max_lat_deg(b->lat_deg);
  box->set_max_lon_deg(b->lon_deg);
  v->HandleMessage(CommandBytes(c), 0.5, &out);
  auto envs = Parse(out);
  ASSERT_EQ(envs.size(), 2u);
  wire::PartialMosaic pm;
  ASSERT_OK(ParsePayload(envs[0], &pm));
  EXPECT_TRUE(pm.detail());
  EXPECT_EQ(pm.request_command_id(), 3u);
  const double cell = pm.georef().cell_m();
  EXPECT_NEAR(pm.width_cells() * cell, 8.0, 2 * cell);
  wire::CommandAck ack;
  ASSERT_OK(ParsePayload(envs[1], &ack));
  EXPECT_TRUE(ack.executed());

  // A box far away is outside the mosaic.
  out.clear();
  auto far_a = frame->ToLatLon({5000, 5000});
  auto far_b = frame->ToLatLon({5010, 5010});
  c.set_id(4);
  box->set_min_lat_deg(far_a->lat_deg);
  box->set_min_lon_deg(far_a->lon_deg);
  box->set_max_lat_deg(far_b->lat_deg);
  box->set_max_lon_deg(far_b->lon_deg);
  v->HandleMessage(CommandBytes(c), 0.6, &out);
  const wire::CommandAck rejected = OnlyAck(out);
  EXPECT_EQ(rejected.result(), wire::CommandAck::REJECTED);
  EXPECT_NE(rejected.reason().find("outside the mosaic"), std::string::npos);
}

// A request_detail of the box (x0, y0)..(x1, y1) in the local frame of the default origin.
wire::Command DetailRequest(uint64_t id, double x0, double y0, double x1, double y1,
                            double cell_m) {
  auto frame = geo::LocalFrame::Create({43.095, 5.93});
  EXPECT_TRUE(frame.ok());
  const auto a = frame->ToLatLon({x0, y0});
  const auto b = frame->ToLatLon({x1, y1});
  EXPECT_TRUE(a.ok() && b.ok());
  wire::Command c;
  c.set_id(id);
  auto* box = c.mutable_request_detail()->mutable_box();
  box->set_min_lat_deg(a->lat_deg);
  box->set_min_lon_deg(a->lon_deg);
  box->set_max_lat_deg(b->lat_deg);
  box->set_max_lon_deg(b->lon_deg);
  c.mutable_request_detail()->set_cell_m(cell_m);
  return c;
}

// Caught by the vehicle_command fuzz target under the sanitizers (its corpus keeps the inputs,
// regression-detail-cell-*): a cell of kilometres made the cell count overflow an int
// (undefined behaviour; a division by zero at 65,536 mosaic cells), or the rendering of the
// box, grown to whole detail cells, take gigabytes.
TEST(Vehicle, RequestDetailRefusesACellFarCoarserThanTheMosaicsBeforeRendering) {
  auto v = Make(SmallMission());
  Vehicle::Outbox out;
  for (int i = 0; i < 5; ++i) v->Ping(i * 0.1, &out);
  out.clear();
  uint64_t id = 10;
  for (const double cell_m : {1e6, 13107.2, 1e4, std::numeric_limits<double>::infinity()}) {
    v->HandleMessage(CommandBytes(DetailRequest(id++, 8, -4, 16, 4, cell_m)), 0.5, &out);
    const wire::CommandAck ack = OnlyAck(out);
    EXPECT_EQ(ack.result(), wire::CommandAck::REJECTED) << "cell_m " << cell_m;
    EXPECT_NE(ack.reason().find("times the mosaic's"), std::string::npos) << ack.reason();
    out.clear();
  }
  // As coarse as allowed: one cell of 256 mosaic cells.
  const double coarsest_m = 256 * v->mosaic().cell_m();
  v->HandleMessage(CommandBytes(DetailRequest(id++, 8, -4, 16, 4, coarsest_m)), 0.5, &out);
  const auto envs = Parse(out);
  ASSERT_EQ(envs.size(), 2u);
  wire::PartialMosaic pm;
  ASSERT_OK(ParsePayload(envs[0], &pm));
  EXPECT_NEAR(pm.georef().cell_m(), coarsest_m, 1e-9);
}

// The mosaic cells rendered for a detail are bounded too: a mosaic spread over kilometres (two
// pings far apart) and a detail of all of it at 8 mosaic cells, 0.56 M cells sent but 36 M
// rendered first, is refused.
TEST(Vehicle, RequestDetailRefusesABoxTooLargeToRender) {
  const std::string path = test::TempDir("vehicle") + "/far_apart.flsrec";
  {
    RecordingHeader header;
    header.writer = "vehicle_test";
    auto writer = RecordingWriter::Create(path, header);
    ASSERT_OK(writer);
    auto frame = geo::LocalFrame::Create({43.095, 5.93});
    ASSERT_OK(frame);
    for (const double at_m : {0.0, 3000.0}) {
      SonarFrame f;
      f.ping_id = static_cast<uint64_t>(at_m);
      f.image = cv::Mat(64, 32, CV_8UC1, cv::Scalar(120));
      for (int b = 0; b < 32; ++b) f.bearings_deg.push_back(-31 + 2 * b);
      f.range_resolution_m = 0.25;  // Mosaic cells of 0.5 m.
      f.settings.range_m = 16;
      const auto ll = frame->ToLatLon({at_m, at_m});
      ASSERT_OK(ll);
      NavSample n;
      n.lat_deg = ll->lat_deg;
      n.lon_deg = ll->lon_deg;
      n.x_m = at_m;
      n.y_m = at_m;
      n.altitude_m = 2;
      n.source = NavSource::kDgps;
      f.nav = n;
      ASSERT_OK(writer->Append(f));
    }
    ASSERT_OK(writer->Close());
  }
  config::SubseaConfig c;
  c.set_input(path);
  c.mutable_nav_filter()->set_enabled(false);  // The 4 km step is the point.
  auto v = Make(c);
  ASSERT_NE(v, nullptr);
  Vehicle::Outbox out;
  while (v->Ping(0, &out)) {
  }
  out.clear();
  ASSERT_NEAR(v->mosaic().cell_m(), 0.5, 1e-12);
  v->HandleMessage(CommandBytes(DetailRequest(1, -20, -20, 3020, 3020, 4.0)), 1.0, &out);
  const wire::CommandAck ack = OnlyAck(out);
  EXPECT_EQ(ack.result(), wire::CommandAck::REJECTED);
  EXPECT_NE(ack.reason().find("mosaic cells rendered"), std::string::npos) << ack.reason();
}

TEST(Vehicle, GoBackDetoursAndIsExecutedWhenTheSecondLookIsDone) {
  config::SubseaConfig cfg = SmallMission(3000);
  auto v = Make(cfg);
  Vehicle::Outbox out;
  auto frame = geo::LocalFrame::Create({43.095, 5.93});
  auto p = frame->ToLatLon({3, 2});
  wire::Command c;
  c.set_id(7);
  c.mutable_go_back()->set_lat_deg(p->lat_deg);
  c.mutable_go_back()->set_lon_deg(p->lon_deg);
  c.mutable_go_back()->set_radius_m(2);
  v->HandleMessage(CommandBytes(c), 0, &out);
  EXPECT_EQ(OnlyAck(out).result(), wire::CommandAck::ACCEPTED);
  EXPECT_EQ(StatusOf(*v).mission_state(), wire::MISSION_GOING_BACK);
  out.clear();
  int executed = 0;
  double closest_m = 1e9;
  int i = 0;
  for (; v->Ping(i * 0.1, &out); ++i) {
    const auto& truth = v->simulator()->true_pose();
    closest_m =
        std::min(closest_m, (Eigen::Vector2d(truth.x_m, truth.y_m) - Eigen::Vector2d(3, 4)).norm());
    for (const auto& e : Parse(out)) {
      if (e.kind() != wire::KIND_COMMAND_ACK) continue;
      wire::CommandAck ack;
      ASSERT_OK(ParsePayload(e, &ack));
      if (ack.executed() && ack.command_id() == 7) ++executed;
    }
    out.clear();
    if (v->simulator()->on_detour()) {
      ASSERT_EQ(StatusOf(*v).mission_state(), wire::MISSION_GOING_BACK) << "ping " << i;
    } else if (executed > 0 && !v->mission_complete()) {
      ASSERT_EQ(StatusOf(*v).mission_state(), wire::MISSION_SURVEYING) << "ping " << i;
    }
  }
  EXPECT_EQ(executed, 1);
  EXPECT_LT(closest_m, 0.5);  // It passed the cross's northern end, 2 m north of the point.
  EXPECT_EQ(StatusOf(*v).mission_state(), wire::MISSION_COMPLETE);
  // The vessel repeats the command: the answer is the latest, executed, and nothing is flown.
  v->HandleMessage(CommandBytes(c), i * 0.1, &out);
  const wire::CommandAck repeat = OnlyAck(out);
  EXPECT_EQ(repeat.result(), wire::CommandAck::ACCEPTED);
  EXPECT_TRUE(repeat.executed());
  EXPECT_FALSE(v->simulator()->on_detour());
}

TEST(Vehicle, GoBackAfterTheMissionIsRejected) {
  auto v = Make(SmallMission(3));
  Vehicle::Outbox out;
  while (v->Ping(0, &out)) {
  }
  out.clear();
  wire::Command c;
  c.set_id(1);
  c.mutable_go_back()->set_lat_deg(43.095);
  c.mutable_go_back()->set_lon_deg(5.93);
  c.mutable_go_back()->set_radius_m(5);
  v->HandleMessage(CommandBytes(c), 0, &out);
  const wire::CommandAck ack = OnlyAck(out);
  EXPECT_EQ(ack.result(), wire::CommandAck::REJECTED);
  EXPECT_NE(ack.reason().find("mission complete"), std::string::npos);
}

TEST(Vehicle, ReplaysARecordingAndRefusesToSteerIt) {
  // Record 12 simulated pings, then run the vehicle on the recording.
  const std::string path = test::TempDir("vehicle") + "/mission.flsrec";
  {
    config::SimulatorConfig sc = SmallMission().sim();
    sc.set_frames(12);
    auto sim = sim::Simulator::Create(sc, {43.095, 5.93});
    ASSERT_OK(sim);
    RecordingHeader header;
    header.writer = "vehicle_test";
    auto writer = RecordingWriter::Create(path, header);
    ASSERT_OK(writer);
    while (auto f = sim.value()->Next()) ASSERT_OK(writer->Append(*f));
    ASSERT_OK(writer->Close());
  }
  config::SubseaConfig c = SmallMission();
  c.set_input(path);
  c.mutable_partials()->set_every_frames(5);
  auto v = Make(c);
  ASSERT_NE(v, nullptr);
  EXPECT_EQ(v->simulator(), nullptr);
  Vehicle::Outbox out;
  int pings = 0;
  while (v->Ping(pings * 0.1, &out)) ++pings;
  EXPECT_EQ(pings, 12);
  EXPECT_EQ(v->counters().partial_mosaics_sent, 3u);  // 5 + 5 + 2.
  EXPECT_TRUE(v->mission_complete());
  out.clear();
  wire::Command cmd;
  cmd.set_id(1);
  cmd.mutable_set_range()->set_range_m(20);
  v->HandleMessage(CommandBytes(cmd), 2.0, &out);
  const wire::CommandAck ack = OnlyAck(out);
  EXPECT_EQ(ack.result(), wire::CommandAck::REJECTED);
  EXPECT_NE(ack.reason().find("recording"), std::string::npos) << ack.reason();
}

TEST(Vehicle, MosaicsARealOculusLogAsAStaticSonarAtTheOriginHeadingNorth) {
  const std::string path = test::SourceDir() + "/tests/data/oculus/one_ping_8bit.raw";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "no Oculus capture at " << path;
  config::SubseaConfig c;
  c.set_input(path);
  c.mutable_mosaic()->set_near_cut_m(0.2);
  c.mutable_atr()->set_send_threshold(0);  // Sent whatever the ATR counts.
  auto v = Make(c);
  ASSERT_NE(v, nullptr);
  Vehicle::Outbox out;
  EXPECT_TRUE(v->Ping(0, &out));
  EXPECT_FALSE(v->Ping(0.1, &out));
  ASSERT_EQ(out.size(), 1u);
  wire::PartialMosaic pm;
  ASSERT_OK(ParsePayload(ParseEnvelope(out[0]).value(), &pm));
  // The fan (2 m, +-30 deg) lies north of the origin, centred on its easting.
  const geo::UtmCoord o =
      geo::LocalFrame::Create({c.origin_lat_deg(), c.origin_lon_deg()})->origin_utm();
  const auto& g = pm.georef();
  const double width_m = pm.width_cells() * g.cell_m(), height_m = pm.height_cells() * g.cell_m();
  EXPECT_NEAR(g.top_left_northing_m() - o.northing_m, 2.0, 0.05);            // The far arc.
  EXPECT_NEAR(g.top_left_northing_m() - height_m - o.northing_m, 0.2, 0.1);  // The near cut.
  EXPECT_NEAR(g.top_left_easting_m() + width_m / 2, o.easting_m, 0.05);      // Symmetric.
  EXPECT_NEAR(width_m, 2 * 2.0 * std::sin(28.0 * 3.14159265 / 180),
              0.1);  // 30 deg less the edge cut.
}

constexpr double kDetectionToleranceM = 1.0;  // Navigation noise plus the blob's centroid.

TEST(VehicleAtr, SendsAPartialWithItsDetectionsWhenTheCountReachesTheThreshold) {
  auto v = Make(TargetMission(1));
  const auto envs = RunAll(*v);
  const sim::SeabedObject& target = v->simulator()->objects().front();
  ASSERT_TRUE(target.mine_like);
  int near = 0, mosaics = 0;
  for (const auto& e : envs) {
    ASSERT_EQ(e.kind() == wire::KIND_PARTIAL_MOSAIC || e.kind() == wire::KIND_PARTIAL_SUMMARY,
              true);
    if (e.kind() != wire::KIND_PARTIAL_MOSAIC) continue;
    wire::PartialMosaic pm;
    ASSERT_OK(ParsePayload(e, &pm));
    ++mosaics;
    EXPECT_GE(pm.detections_size(), 1);  // Sent because it reached the threshold.
    for (const auto& d : pm.detections()) {
      EXPECT_NE(d.lat_deg(), 0.0);
      EXPECT_GT(d.score(), 0.0);
      EXPECT_LE(d.score(), 1.0);
      if (std::hypot(d.x_m() - target.x_m, d.y_m() - target.y_m) < kDetectionToleranceM) ++near;
    }
  }
  EXPECT_GE(mosaics, 1);
  EXPECT_GE(near, 1) << "no detection within " << kDetectionToleranceM << " m of the target";
  EXPECT_EQ(v->counters().partial_mosaics_sent + v->counters().partial_summaries_sent,
            kTargetMissionFrames / 10);
}

// The operator picks a detection the vehicle sent and sends it back by its id: the vehicle
// looks it up and flies a second look over it (the configured default: a cross of
// second_look.radius_m). Its pose goes with every partial mosaic and status.
TEST(VehicleAtr, GoBackToADetectionItReportedFliesOverItAndRefusesAnUnknownId) {
  config::SubseaConfig cfg = TargetMission(1);
  cfg.mutable_second_look()->set_radius_m(12);
  auto v = Make(cfg);
  const sim::SeabedObject& target = v->simulator()->objects().front();
  Vehicle::Outbox out;
  std::optional<wire::Detection> found;
  int i = 0;
  for (; !found && v->Ping(i * 0.1, &out); ++i) {
    for (const auto& e : Parse(out)) {
      wire::PartialMosaic pm;
      if (e.kind() != wire::KIND_PARTIAL_MOSAIC || !ParsePayload(e, &pm).ok()) continue;
      EXPECT_NE(pm.vehicle_pose().lat_deg(), 0.0);
      EXPECT_NEAR(pm.vehicle_pose().x_m(), v->position().x(), 1e-9);
      for (const auto& d : pm.detections()) {
        if (std::hypot(d.x_m() - target.x_m, d.y_m() - target.y_m) < kDetectionToleranceM) {
          found = d;
        }
      }
    }
    out.clear();
  }
  ASSERT_TRUE(found.has_value()) << "the target was not reported";
  const wire::VehicleStatus st = StatusOf(*v);
  EXPECT_NEAR(st.pose().y_m(), v->position().y(), 1e-9);
  EXPECT_NE(st.pose().lon_deg(), 0.0);

  wire::Command c;
  c.set_id(5);
  c.mutable_go_back()->set_target_id(found->id() + 1000);
  v->HandleMessage(CommandBytes(c), i * 0.1, &out);
  wire::CommandAck ack = OnlyAck(out);
  EXPECT_EQ(ack.result(), wire::CommandAck::REJECTED);
  EXPECT_NE(ack.reason().find("unknown target " + std::to_string(found->id() + 1000)),
            std::string::npos)
      << ack.reason();
  out.clear();
  c.set_id(6);
  c.mutable_go_back()->set_target_id(found->id());
  v->HandleMessage(CommandBytes(c), i * 0.1, &out);
  ack = OnlyAck(out);
  ASSERT_EQ(ack.result(), wire::CommandAck::ACCEPTED) << ack.reason();
  EXPECT_NE(ack.reason().find("cross of 12 m"), std::string::npos) << ack.reason();
  EXPECT_NE(ack.reason().find("(target " + std::to_string(found->id()) + ")"), std::string::npos);
  out.clear();
  bool executed = false;
  double closest_m = 1e9;
  for (; !executed && v->Ping(i * 0.1, &out); ++i) {
    const auto& truth = v->simulator()->true_pose();
    closest_m = std::min(closest_m, std::hypot(truth.x_m - found->x_m(), truth.y_m - found->y_m()));
    for (const auto& e : Parse(out)) {
      if (e.kind() != wire::KIND_COMMAND_ACK) continue;
      ASSERT_OK(ParsePayload(e, &ack));
      executed = executed || (ack.command_id() == 6 && ack.executed());
    }
    out.clear();
  }
  EXPECT_TRUE(executed);
  EXPECT_LT(closest_m, 1.0);  // Both passes of the cross run over the detection.
}

TEST(VehicleAtr, SendsOnlyASummaryWhenTheCountStaysBelowTheThreshold) {
  auto v = Make(TargetMission(1000));
  const auto envs = RunAll(*v);
  ASSERT_EQ(envs.size(), kTargetMissionFrames / 10);
  for (size_t i = 0; i < envs.size(); ++i) {
    ASSERT_EQ(envs[i].kind(), wire::KIND_PARTIAL_SUMMARY);
    wire::PartialSummary ps;
    ASSERT_OK(ParsePayload(envs[i], &ps));
    EXPECT_EQ(ps.id(), i + 1);
    EXPECT_EQ(ps.frame_count(), 10u);
    EXPECT_GT(ps.covered_m2(), 100.0);
    EXPECT_LT(ps.box().min_lat_deg(), ps.box().max_lat_deg());
    EXPECT_LT(ps.box().min_lon_deg(), ps.box().max_lon_deg());
    EXPECT_LT(envs[i].ByteSizeLong(), 300u);  // A few hundred bytes, not a mosaic.
  }
  EXPECT_EQ(v->counters().partial_mosaics_sent, 0u);
  EXPECT_EQ(v->counters().partial_summaries_sent, kTargetMissionFrames / 10);
}

TEST(VehicleAtr, ADetectionNearAnExpectedTargetSendsThePartialWhateverTheCount) {
  config::SubseaConfig c = TargetMission(1000);
  // The target's true place, known from a prior survey (the simulator is deterministic).
  {
    auto probe = Make(c);
    const sim::SeabedObject& t = probe->simulator()->objects().front();
    auto frame = geo::LocalFrame::Create({c.origin_lat_deg(), c.origin_lon_deg()});
    ASSERT_OK(frame);
    auto ll = frame->ToLatLon({t.x_m, t.y_m});
    ASSERT_OK(ll);
    auto* e = c.mutable_atr()->add_expected_targets();
    e->set_id(7);
    e->set_lat_deg(ll->lat_deg);
    e->set_lon_deg(ll->lon_deg);
    e->set_orientation_deg(t.orientation_deg);
    c.mutable_atr()->set_max_broadside_deviation_deg(90);  // Any aspect.
  }
  auto v = Make(c);
  RunAll(*v);
  EXPECT_GE(v->counters().partial_mosaics_sent, 1u);
  EXPECT_GE(v->counters().detections_sent, 1u);
}

TEST(VehicleAtr, SendsTheConfiguredCodecCroppedToTheDetections) {
  config::SubseaConfig c = TargetMission(1);
  c.mutable_partials()->set_codec("webp");
  c.mutable_partials()->set_crop_margin_m(4.0);
  auto v = Make(c);
  const auto envs = RunAll(*v);
  int mosaics = 0;
  for (const auto& e : envs) {
    if (e.kind() != wire::KIND_PARTIAL_MOSAIC) continue;
    wire::PartialMosaic pm;
    ASSERT_OK(ParsePayload(e, &pm));
    ++mosaics;
    EXPECT_EQ(pm.codec(), wire::CODEC_WEBP);
    ASSERT_OK(DecodePartialImage(pm, 10'000'000));
    // Every detection lies inside what is sent, which is little more than their box plus the
    // margin: not the whole 30 m fan.
    const auto& g = pm.georef();
    const double w = pm.width_cells() * g.cell_m(), h = pm.height_cells() * g.cell_m();
    EXPECT_LT(w * h, 0.5 * 30 * 30);
    for (const auto& d : pm.detections()) {
      const geo::UtmCoord u = geo::LocalFrame::Create({c.origin_lat_deg(), c.origin_lon_deg()})
                                  ->LocalToUtm({d.x_m(), d.y_m()});
      EXPECT_GE(u.easting_m, g.top_left_easting_m());
      EXPECT_LE(u.easting_m, g.top_left_easting_m() + w);
      EXPECT_LE(u.northing_m, g.top_left_northing_m());
      EXPECT_GE(u.northing_m, g.top_left_northing_m() - h);
    }
  }
  EXPECT_GE(mosaics, 1);
}

// The partial mosaics of a mission, with the bytes each takes on the link.
std::vector<std::pair<wire::PartialMosaic, wire::Envelope>> Mosaics(
    const std::vector<wire::Envelope>& envs) {
  std::vector<std::pair<wire::PartialMosaic, wire::Envelope>> out;
  for (const auto& e : envs) {
    if (e.kind() != wire::KIND_PARTIAL_MOSAIC) continue;
    wire::PartialMosaic pm;
    EXPECT_TRUE(ParsePayload(e, &pm).ok());
    out.emplace_back(pm, e);
  }
  return out;
}

TEST(VehicleLinkBudget, AdaptsEachPartialToArriveWithinTheDeadline) {
  config::SubseaConfig c = TargetMission(1);
  c.mutable_partials()->set_every_frames(50);
  const auto unbudgeted = Mosaics(RunAll(*Make(c)));
  ASSERT_FALSE(unbudgeted.empty());
  auto* lb = c.mutable_link_budget();
  lb->set_bitrate_bps(2000);
  lb->set_deadline_s(60);
  auto v = Make(c);
  const auto envs = RunAll(*v);
  const auto budgeted = Mosaics(envs);
  ASSERT_EQ(budgeted.size(), unbudgeted.size());
  // An independent model of the link: every envelope the vehicle sent drains at the rate.
  const double rate = 2000 * 0.9 / 8;
  double backlog = 0, at = 0;
  size_t next_mosaic = 0;
  for (const auto& e : envs) {
    backlog = std::max(0.0, backlog - rate * (e.timestamp_s() - at));
    at = e.timestamp_s();
    const double bytes = static_cast<double>(e.ByteSizeLong());
    if (e.kind() == wire::KIND_PARTIAL_MOSAIC) {
      const auto& [pm, env] = budgeted[next_mosaic];
      EXPECT_LE((backlog + bytes) / rate, 60.0 + 1.0) << "partial " << pm.id();
      // Smaller than configured, and still a whole picture with its detections.
      EXPECT_LT(env.ByteSizeLong(), unbudgeted[next_mosaic].second.ByteSizeLong());
      EXPECT_EQ(pm.detections_size(), unbudgeted[next_mosaic].first.detections_size());
      ASSERT_OK(DecodePartialImage(pm, 10'000'000));
      ++next_mosaic;
    }
    backlog += bytes;
  }
  EXPECT_EQ(v->counters().partials_adapted, budgeted.size());
  EXPECT_EQ(v->counters().partials_over_budget, 0u);
}

TEST(VehicleLinkBudget, LeavesAPartialThatFitsAsConfigured) {
  config::SubseaConfig c = TargetMission(1);
  c.mutable_partials()->set_every_frames(50);
  const auto unbudgeted = Mosaics(RunAll(*Make(c)));
  c.mutable_link_budget()->set_bitrate_bps(1e6);
  auto v = Make(c);
  const auto budgeted = Mosaics(RunAll(*v));
  ASSERT_EQ(budgeted.size(), unbudgeted.size());
  for (size_t i = 0; i < budgeted.size(); ++i) {
    EXPECT_EQ(budgeted[i].first.image(), unbudgeted[i].first.image());
  }
  EXPECT_EQ(v->counters().partials_adapted, 0u);
}

TEST(VehicleLinkBudget, ReportsAPartialThatCannotMeetTheDeadline) {
  config::SubseaConfig c = TargetMission(1);
  c.mutable_partials()->set_every_frames(50);
  c.mutable_link_budget()->set_bitrate_bps(80);  // 9 bytes a second.
  c.mutable_link_budget()->set_deadline_s(10);
  auto v = Make(c);
  const auto budgeted = Mosaics(RunAll(*v));
  ASSERT_FALSE(budgeted.empty());  // Still sent: the operator sees it late rather than never.
  EXPECT_EQ(v->counters().partials_over_budget, budgeted.size());
}

TEST(VehicleAtr, SetPublishingChangesTheThresholdAndTheFrameCount) {
  auto v = Make(TargetMission(1));
  Vehicle::Outbox out;
  wire::Command c;
  c.set_id(5);
  c.mutable_set_publishing()->set_send_threshold(1000);
  c.mutable_set_publishing()->set_every_frames(5);
  v->HandleMessage(CommandBytes(c), 0.0, &out);
  const wire::CommandAck ack = OnlyAck(out);
  EXPECT_EQ(ack.result(), wire::CommandAck::ACCEPTED) << ack.reason();
  out.clear();
  const auto envs = RunAll(*v);
  // The first partial keeps its 10 frames; then 5 per partial, all summaries.
  ASSERT_EQ(envs.size(), 1 + (kTargetMissionFrames - 10) / 5);
  for (size_t i = 0; i < envs.size(); ++i) {
    ASSERT_EQ(envs[i].kind(), wire::KIND_PARTIAL_SUMMARY);
    wire::PartialSummary ps;
    ASSERT_OK(ParsePayload(envs[i], &ps));
    EXPECT_EQ(ps.frame_count(), i == 0 ? 10u : 5u);
  }
  // Out of range and empty orders are refused with a reason.
  out.clear();
  c.set_id(6);
  c.mutable_set_publishing()->Clear();
  c.mutable_set_publishing()->set_quality(0);
  v->HandleMessage(CommandBytes(c), 3.0, &out);
  EXPECT_EQ(OnlyAck(out).result(), wire::CommandAck::REJECTED);
  out.clear();
  c.set_id(8);
  c.mutable_set_publishing()->Clear();
  v->HandleMessage(CommandBytes(c), 3.0, &out);
  EXPECT_NE(OnlyAck(out).reason().find("sets nothing"), std::string::npos);
}

TEST(SubseaConfig, ValidationNamesTheField) {
  {
    config::SubseaConfig bad;
    bad.mutable_atr()->mutable_detector()->set_echo_factor(0.5);
    EXPECT_NE(ValidateConfig(bad).message().find("atr.detector"), std::string::npos)
        << ValidateConfig(bad).message();
    bad = {};
    bad.mutable_partials()->set_codec("gif");
    EXPECT_NE(ValidateConfig(bad).message().find("partials.codec"), std::string::npos);
    bad = {};
    bad.mutable_partials()->set_jpeg2000_quality(1001);
    EXPECT_NE(ValidateConfig(bad).message().find("jpeg2000_quality"), std::string::npos);
    bad = {};
    bad.mutable_atr()->add_expected_targets()->set_lat_deg(43.0);
    EXPECT_NE(ValidateConfig(bad).message().find("atr.expected_targets[0]"), std::string::npos);
  }
  config::SubseaConfig c;
  c.mutable_partials()->set_jpeg_quality(0);
  EXPECT_NE(ValidateConfig(c).message().find("jpeg_quality"), std::string::npos);
  c = {};
  c.set_origin_lat_deg(89.9);
  EXPECT_NE(ValidateConfig(c).message().find("origin"), std::string::npos);
  c = {};
  c.mutable_sim()->set_range_m(1000);
  EXPECT_NE(ValidateConfig(c).message().find("sim.range_m"), std::string::npos);
  c = {};
  c.mutable_sim()->set_scenario("spiral");
  EXPECT_NE(ValidateConfig(c).message().find("spiral"), std::string::npos);
  EXPECT_OK(ValidateConfig(config::SubseaConfig()));
}

}  // namespace
}  // namespace fls::subsea
