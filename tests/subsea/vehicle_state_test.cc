// The vehicle's state as bytes (Vehicle::SaveState / LoadState), which the mission snapshot is
// made of: a vehicle restored from another's state saves the same bytes and, given the same
// pings and commands, makes every message the original makes, byte for byte.
#include <gtest/gtest.h>

#include <map>

#include "fls/common/byte_codec.h"
#include "fls/subsea/vehicle.h"
#include "fls/testing/test_support.h"
#include "fls/testing/vehicle_commands.h"

namespace fls::subsea {
namespace {

using Outbox = Vehicle::Outbox;

using test::CommandBytes;
using test::GoBack;
using test::SetRange;

wire::Command SetPublishing(uint64_t id, uint32_t every_frames, uint32_t quality) {
  wire::Command c;
  c.set_id(id);
  c.mutable_set_publishing()->set_every_frames(every_frames);
  c.mutable_set_publishing()->set_quality(quality);
  return c;
}

// A small simulated survey at 1 Hz, partials every 10 pings, every partial sent.
config::SubseaConfig SmallSurvey() {
  config::SubseaConfig c;
  c.mutable_sim()->set_frames(150);
  c.mutable_sim()->set_beams(64);
  c.mutable_sim()->set_samples(128);
  c.mutable_sim()->set_range_m(30);
  c.mutable_sim()->set_ping_rate_hz(1);
  c.mutable_partials()->set_every_frames(10);
  c.mutable_atr()->set_send_threshold(0);
  return c;
}

// The commands of the mission, before the ping they are keyed by.
const std::map<size_t, wire::Command>& Commands() {
  static const auto* commands = new std::map<size_t, wire::Command>{
      {3, SetRange(1, 25)},       {5, GoBack(2, 3, 2)},        {30, SetPublishing(3, 7, 60)},
      {44, GoBack(4, 10, 20)},    {45, GoBack(2, 3, 2)},       {70, SetRange(5, 28)}};
  return *commands;
}

// Pings [from, to) on `v`, each command half a ping before its ping; every message, in order.
Outbox RunPings(Vehicle& v, size_t from, size_t to) {
  Outbox out;
  for (size_t k = from; k < to; ++k) {
    const double now_s = static_cast<double>(k);
    if (auto it = Commands().find(k); it != Commands().end()) {
      v.HandleMessage(CommandBytes(it->second), now_s - 0.5, &out);
    }
    v.Ping(now_s, &out);
  }
  return out;
}

std::vector<uint8_t> StateOf(const Vehicle& v) {
  ByteWriter w;
  EXPECT_OK(v.SaveState(w));
  return w.Take();
}

std::unique_ptr<Vehicle> Make(const config::SubseaConfig& c) {
  EXPECT_OK(ValidateConfig(c));
  auto v = Vehicle::Create(c);
  EXPECT_OK(v);
  return v.ok() ? std::move(v).value() : nullptr;
}

void ExpectRestoredVehicleRunsOnAsTheOriginal(const config::SubseaConfig& c, size_t at) {
  auto original = Make(c);
  ASSERT_NE(original, nullptr);
  const Outbox before = RunPings(*original, 0, at);
  EXPECT_FALSE(before.empty());
  if (c.mosaic().memory_budget_mb() == 1) {
    EXPECT_GT(original->mosaic().spilled_tile_count(), 0u)
        << original->mosaic().tile_count() << " tiles, " << original->mosaic().memory_bytes()
        << " bytes in memory";
  }
  const std::vector<uint8_t> state = StateOf(*original);
  auto restored = Make(c);
  ASSERT_NE(restored, nullptr);
  ByteReader r(state);
  ASSERT_OK(restored->LoadState(r));
  EXPECT_EQ(StateOf(*restored), state) << "restored at ping " << at;

  const Outbox want = RunPings(*original, at, 1000);
  const Outbox got = RunPings(*restored, at, 1000);
  // Partials, acks of the commands after `at`, executed GO BACKs, and the end of the mission.
  EXPECT_GT(want.size(), 10u);
  ASSERT_EQ(got.size(), want.size()) << "restored at ping " << at;
  for (size_t i = 0; i < want.size(); ++i) {
    ASSERT_EQ(got[i], want[i]) << "restored at ping " << at << ": message " << i << " of "
                               << want.size() << " differs";
  }
  EXPECT_TRUE(original->mission_complete()) << "the second looks outlast the pings run";
  EXPECT_TRUE(restored->mission_complete());
  EXPECT_EQ(restored->counters().frames_processed, original->counters().frames_processed);
  EXPECT_EQ(restored->counters().commands_executed, original->counters().commands_executed);
  EXPECT_EQ(StateOf(*restored), StateOf(*original));
}

TEST(VehicleState, ARestoredVehicleMakesEveryMessageTheOriginalMakesAfterIt) {
  // Inside a partial, on the GO BACK's detour, after set_publishing changed the partials.
  for (size_t at : {14u, 40u, 52u}) ExpectRestoredVehicleRunsOnAsTheOriginal(SmallSurvey(), at);
}

TEST(VehicleState, ARestoredVehicleRegisteringOnItsMosaicWithTheNavFilterRunsOnAsTheOriginal) {
  config::SubseaConfig c = SmallSurvey();
  c.mutable_mosaic()->set_registration("ncc");
  c.mutable_nav_filter()->set_enabled(true);
  c.mutable_sim()->set_scenario("lawnmower");
  c.mutable_sim()->set_vehicle("auv");
  c.mutable_sim()->set_usbl_interval_s(10);
  ExpectRestoredVehicleRunsOnAsTheOriginal(c, 33);
}

TEST(VehicleState, ASpillingMosaicIsSavedWholeAndRestoredWithinItsBudget) {
  config::SubseaConfig c = SmallSurvey();
  c.mutable_mosaic()->set_memory_budget_mb(1);
  c.mutable_mosaic()->set_tile_cells(16);
  c.mutable_mosaic()->set_cell_m(0.1);
  c.mutable_mosaic()->set_spill_dir(test::TempDir("vehicle_state_spill"));
  ExpectRestoredVehicleRunsOnAsTheOriginal(c, 60);
}

TEST(VehicleState, AStateCutShortIsRefusedAndSaysWhere) {
  const config::SubseaConfig c = SmallSurvey();
  auto original = Make(c);
  ASSERT_NE(original, nullptr);
  RunPings(*original, 0, 25);
  const std::vector<uint8_t> state = StateOf(*original);
  for (size_t n : {size_t{0}, size_t{1}, state.size() / 3, state.size() / 2, state.size() - 1}) {
    auto v = Make(c);
    ASSERT_NE(v, nullptr);
    ByteReader r(std::span(state.data(), n));
    const Status s = v->LoadState(r);
    ASSERT_FALSE(s.ok()) << "cut at " << n;
    EXPECT_EQ(s.code(), Status::Code::kCorruption);
    EXPECT_NE(s.message().find("at byte"), std::string::npos) << s.message();
  }
  std::vector<uint8_t> longer = state;
  longer.push_back(0);
  auto v = Make(c);
  ByteReader r(longer);
  const Status s = v->LoadState(r);
  EXPECT_NE(s.message().find("1 bytes after its end"), std::string::npos) << s.message();
}

TEST(VehicleState, TheStateOfASimulatedMissionIsRefusedByAVehicleOnARecording) {
  auto sim = Make(SmallSurvey());
  ASSERT_NE(sim, nullptr);
  RunPings(*sim, 0, 3);
  const std::vector<uint8_t> state = StateOf(*sim);
  const auto capture = test::OculusCapturePath("three_pings_8bit.raw");
  ASSERT_TRUE(capture.has_value());
  config::SubseaConfig c;
  c.set_input(*capture);
  auto replay = Make(c);
  ASSERT_NE(replay, nullptr);
  ByteReader r(state);
  const Status s = replay->LoadState(r);
  EXPECT_EQ(s.code(), Status::Code::kCorruption);
  EXPECT_NE(s.message().find("of a mission on the simulator"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace fls::subsea
