// The vehicle's auto registration against the simulator's ground truth: shortened versions of
// fls-bench registration's missions, one behaviour each.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "fls/subsea/vehicle.h"

namespace fls::subsea {
namespace {

struct Errors {
  double final_m = 0, max_m = 0, rms_m = 0;
};

// A transect at 1.5 m/s and 2 Hz with the bench's sonar and mosaic settings.
config::SubseaConfig Transect(const char* vehicle, double length_m, const std::string& method) {
  config::SubseaConfig c;
  auto* sim = c.mutable_sim();
  sim->set_scenario("transect");
  sim->set_lane_length_m(length_m);
  sim->set_speed_mps(1.5);
  sim->set_ping_rate_hz(2.0);
  sim->set_frames(static_cast<uint32_t>(length_m / 1.5 * 2.0));
  sim->set_beams(256);
  sim->set_samples(512);
  sim->set_range_m(30);
  sim->set_seabed("ripples");
  sim->set_vehicle(vehicle);
  sim->set_seed(1);
  c.mutable_mosaic()->set_cell_m(0.2);
  c.mutable_mosaic()->set_near_cut_m(8.0);
  c.mutable_mosaic()->set_registration(method);
  c.mutable_partials()->set_every_frames(1000000);
  return c;
}

// Where each ping was placed against where the vehicle truly was.
Errors PlaceEveryPing(const config::SubseaConfig& c) {
  auto created = Vehicle::Create(c);
  EXPECT_TRUE(created.ok()) << created.status().message();
  Errors e;
  if (!created.ok()) return e;
  Vehicle& v = *created.value();
  Vehicle::Outbox out;
  double sum2 = 0;
  int n = 0;
  for (double t = 0; v.Ping(t, &out); t += v.ping_interval_s()) {
    out.clear();
    const auto& truth = v.simulator()->true_pose();
    const double err = (v.corrected_position() - Eigen::Vector2d(truth.x_m, truth.y_m)).norm();
    e.final_m = err;
    e.max_m = std::max(e.max_m, err);
    sum2 += err * err;
    ++n;
  }
  e.rms_m = n ? std::sqrt(sum2 / n) : 0;
  return e;
}

TEST(AutoRegistration, OnDeadReckoningKeepsAnInsDriftFromGrowingOverTexturedSeabed) {
  // An ROV whose INS drifts 1 % of the distance run, with no USBL fix.
  auto mission = [](const std::string& method) {
    config::SubseaConfig c = Transect("rov", 100, method);
    c.mutable_sim()->set_ins_drift_mps(0.015);
    c.mutable_sim()->set_usbl_interval_s(0);
    return c;
  };
  const Errors nav = PlaceEveryPing(mission("nav_only"));
  const Errors correlated = PlaceEveryPing(mission("auto"));
  EXPECT_GT(nav.final_m, 0.8);  // The drift is there to be corrected.
  EXPECT_LT(correlated.final_m, nav.final_m / 2) << "nav_only " << nav.final_m;
}

TEST(AutoRegistration, TakesADgpsJumpThatCorrelationSeesAtOnceAndHoldsItWhileItLasts) {
  // One 3 m jump of the fix for 3 s mid-mission; without the navigation filter it reaches the
  // mosaic, so only correlation can catch it.
  auto mission = [](const std::string& method) {
    config::SubseaConfig c = Transect("asv", 80, method);
    c.mutable_sim()->set_dgps_jump_m(3.0);
    c.mutable_sim()->set_random_jumps_per_hour(0);
    c.mutable_nav_filter()->set_enabled(false);
    return c;
  };
  const Errors nav = PlaceEveryPing(mission("nav_only"));
  const Errors correlated = PlaceEveryPing(mission("auto"));
  EXPECT_GT(nav.max_m, 2.5);
  EXPECT_LT(correlated.max_m, 2.0) << "nav_only " << nav.max_m;
}

TEST(AutoRegistration, WithoutJumpDetectionTheDgpsJumpGoesIntoTheMosaic) {
  // The same mission with auto_jump_m off: hysteresis and variance weighting keep the fix.
  config::SubseaConfig c = Transect("asv", 80, "auto");
  c.mutable_sim()->set_dgps_jump_m(3.0);
  c.mutable_sim()->set_random_jumps_per_hour(0);
  c.mutable_nav_filter()->set_enabled(false);
  c.mutable_mosaic()->set_auto_jump_m(0);
  EXPECT_GT(PlaceEveryPing(c).max_m, 2.0);
}

}  // namespace
}  // namespace fls::subsea
