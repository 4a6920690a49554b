#include "fls/subsea/nav_filter.h"

#include <gtest/gtest.h>

#include <cmath>

#include "fls/sim/nav_errors.h"
#include "fls/sim/trajectory.h"

namespace fls::subsea {
namespace {

constexpr double kDt = 0.1;

struct FlightErrors {
  double max_raw_error_m = 0;
  double max_filtered_error_m = 0;
  uint64_t repaired = 0;
};

// A transect at 1.5 m/s measured by DGPS with the given jumps, through the filter.
FlightErrors Fly(const std::vector<sim::DgpsJump>& jumps, double seconds, NavFilterConfig fc = {}) {
  sim::TrajectoryConfig tc;
  tc.pattern = sim::Pattern::kTransect;
  tc.lane_length_m = 500;
  tc.heading_deg = 60;
  sim::Trajectory trajectory(tc);
  sim::NavErrorConfig nc = sim::NavErrorConfig::For(sim::VehicleKind::kAsv);
  nc.random_jumps_per_hour = 0;
  nc.jumps = jumps;
  sim::NavErrorModel nav(nc);
  NavFilter filter(fc);
  FlightErrors r;
  for (double t = 0; t < seconds; t += kDt) {
    const sim::TruePose& p = t == 0 ? trajectory.pose() : trajectory.Step(kDt);
    const NavSample m = nav.Measure(p);
    const NavSample f = filter.Filter(m, p.t_s);
    r.max_raw_error_m = std::max(r.max_raw_error_m, std::hypot(m.x_m - p.x_m, m.y_m - p.y_m));
    r.max_filtered_error_m =
        std::max(r.max_filtered_error_m, std::hypot(f.x_m - p.x_m, f.y_m - p.y_m));
  }
  r.repaired = filter.repaired();
  return r;
}

TEST(NavFilter, RepairsInjectedDgpsJumps) {
  const FlightErrors r = Fly({{20.0, 4.0, 5.0, -3.0}, {45.0, 2.0, -4.0, 6.0}}, 70.0);
  EXPECT_GT(r.max_raw_error_m, 5.0);       // The jumps are there...
  EXPECT_LT(r.max_filtered_error_m, 2.0);  // ...and the filter removes them (noise is 0.3 m).
  EXPECT_GE(r.repaired, 55u);              // About 60 samples were inside the jumps.
}

// A 6 m jump lasting 10 s: longer than the acceleration bound needs to grow past it (about
// 6 s), shorter than the reacquire time: still repaired, not crept in.
TEST(NavFilter, RepairsAJumpThatOutlastsTheAccelerationBound) {
  const FlightErrors r = Fly({{20.0, 10.0, 3.6, -4.8}}, 45.0);
  EXPECT_GT(r.max_raw_error_m, 5.5);
  EXPECT_LT(r.max_filtered_error_m, 2.0);
}

TEST(NavFilter, LeavesCleanNavigationAlone) {
  const FlightErrors r = Fly({}, 60.0);
  EXPECT_LT(r.repaired, 3u);
  EXPECT_LT(r.max_filtered_error_m, r.max_raw_error_m + 0.3);
}

TEST(NavFilter, TakesALastingShiftAsTheTruthAfterTheReacquireTime) {
  NavFilter f({3.0, 0.5, 1.0, 5.0, 0.0});
  NavSample s;
  for (int i = 0; i < 20; ++i) {
    s.x_m = i * 0.1;
    f.Filter(s, i * 0.1);
  }
  // The position now really is 30 m away (a corrected fix), and stays there.
  for (int i = 20; i < 100; ++i) {
    s.x_m = 30.0 + i * 0.1;
    const NavSample out = f.Filter(s, i * 0.1);
    // Followed again once the shift has lasted 5 s, and converged a second later.
    if (i * 0.1 > 2.0 + 5.0 + 1.5) {
      EXPECT_NEAR(out.x_m, s.x_m, 0.1) << "t " << i * 0.1;
    }
    if (i * 0.1 < 2.0 + 5.0 - 0.2) {
      EXPECT_LT(out.x_m, 10.0) << "t " << i * 0.1;  // Still dead reckoning.
    }
  }
  EXPECT_EQ(f.reacquired(), 1u);
}

TEST(NavFilter, SmoothsHeadingAcrossNorth) {
  NavFilter f({3.0, 0.5, 1.0, 15.0, 1.0});
  NavSample s;
  s.heading_deg = 359.0;
  f.Filter(s, 0.0);
  s.heading_deg = 3.0;  // 4 degrees of turn across north, not 356.
  const NavSample out = f.Filter(s, 0.1);
  const double moved = std::fmod(out.heading_deg - 359.0 + 540.0, 360.0) - 180.0;
  EXPECT_GT(moved, 0.0);
  EXPECT_LT(moved, 4.0);
}

}  // namespace
}  // namespace fls::subsea
