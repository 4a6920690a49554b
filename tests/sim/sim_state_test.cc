#include <gtest/gtest.h>

#include <cstring>
#include <span>
#include <string>
#include <vector>

#include "fls/common/byte_codec.h"
#include "fls/sim/simulator.h"
#include "fls/testing/test_support.h"

namespace fls::sim {
namespace {

// A short transect at a low ping rate, so a detour is flown in a few hundred pings; random
// DGPS jumps (ASV) or frequent USBL fixes (ROV) so every random stream is drawn from.
config::SimulatorConfig Small(const std::string& vehicle, uint64_t seed = 1) {
  config::SimulatorConfig c;
  c.set_frames(60);
  c.set_seed(seed);
  c.set_beams(64);
  c.set_samples(128);
  c.set_lane_length_m(40);
  c.set_ping_rate_hz(2);
  c.set_vehicle(vehicle);
  if (vehicle == "asv") c.set_random_jumps_per_hour(900);
  if (vehicle == "rov") c.set_usbl_interval_s(3);
  return c;
}

std::unique_ptr<Simulator> Make(const config::SimulatorConfig& c) {
  auto s = Simulator::Create(c, {43.095, 5.93});
  EXPECT_TRUE(s.ok()) << s.status().message();
  return s.ok() ? std::move(s.value()) : nullptr;
}

std::vector<uint8_t> Save(const Simulator& s) {
  ByteWriter w;
  s.SaveState(w);
  return w.Take();
}

// `pings` pings; false if the simulator ran out first.
bool Ping(Simulator& s, int pings) {
  for (int i = 0; i < pings; ++i) {
    if (!s.Next()) return false;
  }
  return true;
}

// A simulator part way through its mission (11 pings): settings changed, one detour being
// visited with another queued behind it, and an empty detour completed but not yet taken.
struct Prepared {
  std::unique_ptr<Simulator> sim;
  uint64_t visited_id = 0;
  uint64_t queued_id = 0;
};

Prepared MidMission(const config::SimulatorConfig& c) {
  Prepared p;
  p.sim = Make(c);
  if (!p.sim) return p;
  EXPECT_TRUE(Ping(*p.sim, 5));
  EXPECT_OK(p.sim->SetRange(20));
  p.visited_id = p.sim->InsertDetour(Trajectory::SecondLookCross({12.0, 3.0}, 4.0));
  EXPECT_TRUE(Ping(*p.sim, 3));
  EXPECT_OK(p.sim->SetTilt(20));
  p.queued_id = p.sim->InsertDetour({{20.0, -2.0}, {26.0, -2.0}});
  p.sim->InsertDetour({});
  // An odd number of pings in all, so the streams drawing one or three Gaussians per ping hold
  // a spare.
  EXPECT_TRUE(Ping(*p.sim, 3));
  return p;
}

void ExpectSameFrame(const SonarFrame& a, const SonarFrame& b) {
  EXPECT_EQ(a.ping_id, b.ping_id);
  EXPECT_EQ(a.timestamp_s, b.timestamp_s);
  EXPECT_EQ(a.bearings_deg, b.bearings_deg);
  EXPECT_EQ(a.range_start_m, b.range_start_m);
  EXPECT_EQ(a.range_resolution_m, b.range_resolution_m);
  EXPECT_EQ(a.sound_speed_mps, b.sound_speed_mps);
  EXPECT_EQ(a.mount.lever_x_m, b.mount.lever_x_m);
  EXPECT_EQ(a.mount.lever_y_m, b.mount.lever_y_m);
  EXPECT_EQ(a.mount.lever_z_m, b.mount.lever_z_m);
  EXPECT_EQ(a.mount.pan_deg, b.mount.pan_deg);
  EXPECT_EQ(a.mount.tilt_deg, b.mount.tilt_deg);
  EXPECT_EQ(a.settings.range_m, b.settings.range_m);
  EXPECT_EQ(a.settings.gain_pct, b.settings.gain_pct);
  EXPECT_EQ(a.settings.tilt_deg, b.settings.tilt_deg);
  EXPECT_EQ(a.sonar_model, b.sonar_model);
  ASSERT_EQ(a.image.type(), b.image.type());
  ASSERT_EQ(a.image.size(), b.image.size());
  ASSERT_TRUE(a.image.isContinuous() && b.image.isContinuous());
  EXPECT_EQ(std::memcmp(a.image.data, b.image.data, a.image.total() * a.image.elemSize()), 0);
  ASSERT_EQ(a.nav.has_value(), b.nav.has_value());
  if (!a.nav) return;
  EXPECT_EQ(a.nav->lat_deg, b.nav->lat_deg);
  EXPECT_EQ(a.nav->lon_deg, b.nav->lon_deg);
  EXPECT_EQ(a.nav->x_m, b.nav->x_m);
  EXPECT_EQ(a.nav->y_m, b.nav->y_m);
  EXPECT_EQ(a.nav->heading_deg, b.nav->heading_deg);
  EXPECT_EQ(a.nav->speed_mps, b.nav->speed_mps);
  EXPECT_EQ(a.nav->depth_m, b.nav->depth_m);
  EXPECT_EQ(a.nav->altitude_m, b.nav->altitude_m);
  EXPECT_EQ(a.nav->source, b.nav->source);
  EXPECT_EQ(a.nav->position_stddev_m, b.nav->position_stddev_m);
  EXPECT_EQ(a.nav->heading_stddev_deg, b.nav->heading_stddev_deg);
}

TEST(SimulatorState, ARestoredSimulatorMakesTheSameFramesAndTruthAsTheOriginal) {
  for (const char* vehicle : {"asv", "rov"}) {
    SCOPED_TRACE(vehicle);
    const config::SimulatorConfig c = Small(vehicle);
    Prepared original = MidMission(c);
    ASSERT_TRUE(original.sim);
    Simulator& a = *original.sim;
    ASSERT_TRUE(a.on_detour());
    const std::vector<uint8_t> state = Save(a);

    auto restored = Make(c);
    ASSERT_TRUE(restored);
    Simulator& b = *restored;
    ByteReader r(state);
    ASSERT_TRUE(b.LoadState(r)) << r.error();
    EXPECT_EQ(r.remaining(), 0u);
    EXPECT_EQ(b.frames_made(), a.frames_made());
    EXPECT_EQ(b.range_m(), 20.0);
    EXPECT_EQ(b.tilt_deg(), 20.0);
    EXPECT_TRUE(b.on_detour());

    std::vector<uint64_t> completed;
    int detour_frames = 0;
    while (true) {
      auto fa = a.Next();
      auto fb = b.Next();
      ASSERT_EQ(fa.has_value(), fb.has_value()) << "ping " << a.frames_made();
      if (!fa) break;
      SCOPED_TRACE("ping " + std::to_string(fa->ping_id));
      ExpectSameFrame(*fa, *fb);
      if (a.on_detour()) ++detour_frames;
      const std::vector<uint64_t> ta = a.TakeCompletedDetours();
      EXPECT_EQ(ta, b.TakeCompletedDetours());
      completed.insert(completed.end(), ta.begin(), ta.end());
      if (HasFailure()) return;
    }
    // The restored part covered both detours (and the empty one completed before the save).
    EXPECT_GT(detour_frames, 20);
    EXPECT_EQ(completed, (std::vector<uint64_t>{original.queued_id + 1, original.visited_id,
                                                original.queued_id}));
    EXPECT_FALSE(b.on_detour());
    EXPECT_EQ(a.TruthJson(), b.TruthJson());
    EXPECT_EQ(a.TruthJson().dump(), b.TruthJson().dump());
    EXPECT_EQ(Save(a), Save(b));
  }
}

TEST(SimulatorState, AStateRestoredBeforeTheFirstPingStartsTheMissionAlike) {
  const config::SimulatorConfig c = Small("asv");
  auto a = Make(c), b = Make(c);
  ASSERT_TRUE(a && b);
  const std::vector<uint8_t> state = Save(*a);
  ByteReader r(state);
  ASSERT_TRUE(b->LoadState(r)) << r.error();
  for (int i = 0; i < 3; ++i) {
    auto fa = a->Next(), fb = b->Next();
    ASSERT_TRUE(fa && fb);
    ExpectSameFrame(*fa, *fb);
  }
}

TEST(SimulatorState, EveryTruncationOfASavedStateIsRefused) {
  const config::SimulatorConfig c = Small("rov");
  Prepared p = MidMission(c);
  ASSERT_TRUE(p.sim);
  const std::vector<uint8_t> state = Save(*p.sim);
  // One target for every attempt: a failed load must not spoil the next one.
  auto target = Make(c);
  ASSERT_TRUE(target);
  for (size_t n = 0; n < state.size(); ++n) {
    ByteReader r(std::span(state.data(), n));
    ASSERT_FALSE(target->LoadState(r)) << "prefix of " << n << " of " << state.size() << " bytes";
    ASSERT_FALSE(r.ok());
    ASSERT_FALSE(r.error().empty());
  }
  ByteReader r(state);
  ASSERT_TRUE(target->LoadState(r)) << r.error();
  EXPECT_EQ(Save(*target), state);
}

TEST(SimulatorState, AStateFromAnotherConfigIsRefused) {
  Prepared p = MidMission(Small("asv", 1));
  ASSERT_TRUE(p.sim);
  const std::vector<uint8_t> state = Save(*p.sim);
  for (const config::SimulatorConfig& other : {Small("asv", 2), Small("rov", 1)}) {
    auto target = Make(other);
    ASSERT_TRUE(target);
    ByteReader r(state);
    EXPECT_FALSE(target->LoadState(r));
    EXPECT_NE(r.error().find("another config"), std::string::npos) << r.error();
  }
}

TEST(SimulatorState, AGroundTruthThatDoesNotMatchThePingsMadeIsRefused) {
  const config::SimulatorConfig c = Small("asv");
  auto a = Make(c);
  ASSERT_TRUE(a);
  ASSERT_TRUE(Ping(*a, 4));
  std::vector<uint8_t> state = Save(*a);
  // The truth is the last field, a length and the array of 4 frames: put an empty array there.
  const std::string truth = a->TruthJson()["frames"].dump();
  ASSERT_GE(state.size(), truth.size() + 4);
  state.resize(state.size() - truth.size() - 4);
  ByteWriter w;
  w.String("[]");
  const std::vector<uint8_t> tail = w.Take();
  state.insert(state.end(), tail.begin(), tail.end());
  auto target = Make(c);
  ASSERT_TRUE(target);
  ByteReader r(state);
  EXPECT_FALSE(target->LoadState(r));
  EXPECT_NE(r.error().find("ground truth"), std::string::npos) << r.error();
}

TEST(SimulatorState, AStateSavedAfterMorePingsDiffers) {
  auto s = Make(Small("asv"));
  ASSERT_TRUE(s);
  ASSERT_TRUE(Ping(*s, 2));
  const std::vector<uint8_t> before = Save(*s);
  EXPECT_EQ(Save(*s), before);
  ASSERT_TRUE(Ping(*s, 1));
  EXPECT_NE(Save(*s), before);
}

}  // namespace
}  // namespace fls::sim
