#include "fls/subsea/mission_executor.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <ostream>

#include "fls/testing/test_support.h"

namespace fls::subsea {

// gtest prints a phase by its name.
void PrintTo(MissionPhase phase, std::ostream* os) { *os << MissionPhaseName(phase); }

namespace {

constexpr double kPi = std::numbers::pi;
const geo::LatLon kOrigin{43.095, 5.93};
constexpr double kWaypointTolM = 1.0;  // The vehicle passes each waypoint this close.
constexpr double kStepM = 0.15;        // 1.5 m/s at 10 Hz: the travel between two pings.

// The simulator's lawnmower (lanes of 80 m east then west, 20 m apart, to the south of the
// start at the origin), at the ASV's 1.5 m/s and 10 deg/s (a 10.74 m turn radius); small images
// so that a ping costs little. 10 Hz pings: 0.15 m between poses.
config::SimulatorConfig Lawnmower(const std::string& scenario = "lawnmower") {
  config::SimulatorConfig c;
  c.set_scenario(scenario);
  c.set_frames(6000);
  c.set_beams(16);
  c.set_samples(32);
  c.set_range_m(20);
  c.set_nav_errors(false);
  c.set_seabed("flat");  // Quick to make: the seabed is not what these tests look at.
  return c;
}

geo::LocalFrame Frame() { return geo::LocalFrame::Create(kOrigin).value(); }

// A simulated vehicle and its mission executor, driven ping by ping.
struct Mission {
  explicit Mission(const config::SimulatorConfig& config = Lawnmower(),
                   const config::SecondLookConfig& second_look = {}) {
    auto created = sim::Simulator::Create(config, kOrigin);
    EXPECT_TRUE(created.ok()) << created.status().message();
    sim = std::move(created.value());
    executor = std::make_unique<MissionExecutor>(std::make_unique<SimulatorHelm>(sim.get()),
                                                 Frame(), SecondLookOptionsFrom(second_look));
  }

  // One ping; the commands whose second look it finished.
  std::vector<uint64_t> Step() {
    EXPECT_TRUE(sim->Next().has_value());
    return executor->Poll();
  }
  Eigen::Vector2d position() const { return {sim->true_pose().x_m, sim->true_pose().y_m}; }
  double progress_m() const { return sim->trajectory().planned_progress_m(); }

  std::unique_ptr<sim::Simulator> sim;  // Outlives the executor's helm.
  std::unique_ptr<MissionExecutor> executor;
};

wire::GoBack At(const Eigen::Vector2d& xy, double radius_m,
                wire::GoBack::Pattern pattern = wire::GoBack::PATTERN_DEFAULT) {
  const geo::LatLon ll = Frame().ToLatLon(xy).value();
  wire::GoBack g;
  g.set_lat_deg(ll.lat_deg);
  g.set_lon_deg(ll.lon_deg);
  g.set_radius_m(radius_m);
  g.set_pattern(pattern);
  return g;
}

double SegmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                       const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).norm();
}

double ClosestApproachM(const std::vector<Eigen::Vector2d>& track, const Eigen::Vector2d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 1; i < track.size(); ++i) {
    best = std::min(best, SegmentDistance(p, track[i - 1], track[i]));
  }
  return best;
}

// Angle swept around `centre` along `track`, radians, counter-clockwise positive.
double SweptRad(const std::vector<Eigen::Vector2d>& track, const Eigen::Vector2d& centre) {
  double swept = 0;
  for (size_t i = 1; i < track.size(); ++i) {
    const Eigen::Vector2d a = track[i - 1] - centre, b = track[i] - centre;
    swept += std::atan2(a.x() * b.y() - a.y() * b.x(), a.dot(b));
  }
  return swept;
}

// What one GO BACK did, flown from acceptance until the vehicle is back on its plan.
struct Flown {
  std::vector<Eigen::Vector2d> second_look;  // Poses while its waypoints were being flown.
  std::vector<Eigen::Vector2d> returning;    // Poses on the way back to the plan.
  std::vector<uint64_t> executed;            // Commands executed, in order, as Poll said.
  bool progress_held = true;                 // planned_progress_m() unchanged on the detour.
  bool phases_in_order = true;               // second look, then returning, then surveying.
  double max_step_m = 0;                     // Longest move between pings: no jumps.
};

Flown FlyUntilBackOnPlan(Mission& m) {
  Flown f;
  const double interrupted_m = m.progress_m();
  MissionPhase last = m.executor->phase();
  f.second_look.push_back(m.position());
  for (int i = 0; i < 20000 && m.sim->on_detour(); ++i) {
    const Eigen::Vector2d before = m.position();
    for (uint64_t id : m.Step()) f.executed.push_back(id);
    f.max_step_m = std::max(f.max_step_m, (m.position() - before).norm());
    const MissionPhase phase = m.executor->phase();
    (phase == MissionPhase::kSecondLook ? f.second_look : f.returning).push_back(m.position());
    if (phase == MissionPhase::kSecondLook && last != MissionPhase::kSecondLook)
      f.phases_in_order = false;
    if (m.sim->on_detour() && m.progress_m() != interrupted_m) f.progress_held = false;
    last = phase;
  }
  return f;
}

TEST(MissionExecutor, InterruptsTheLawnmowerFliesTheCrossAndResumesWhereItLeftOff) {
  Mission m;
  for (int i = 0; i < 200; ++i) m.Step();  // 30 m along the first lane, heading east.
  const Eigen::Vector2d interrupted = m.position();
  const double interrupted_m = m.progress_m();
  const Eigen::Vector2d point(40, -20);
  ASSERT_EQ(m.executor->phase(), MissionPhase::kSurveying);

  Result<std::string> note = m.executor->GoBack(7, At(point, 15, wire::GoBack::CROSS));
  ASSERT_OK(note);
  EXPECT_EQ(*note, "second look: cross of 15 m at " +
                       std::to_string(std::lround((point - interrupted).norm())) + " m");
  EXPECT_EQ(m.executor->phase(), MissionPhase::kSecondLook);
  EXPECT_EQ(m.executor->second_looks_pending(), 1u);
  const Flown f = FlyUntilBackOnPlan(m);

  ASSERT_FALSE(m.sim->on_detour());
  EXPECT_EQ(f.executed, std::vector<uint64_t>{7});  // Once, when the cross was flown.
  EXPECT_TRUE(f.progress_held);
  EXPECT_TRUE(f.phases_in_order);
  EXPECT_LE(f.max_step_m, kStepM + 1e-9);
  EXPECT_GT(f.returning.size(), 10u);  // It flew back after the second look: not executed late.
  EXPECT_EQ(m.executor->phase(), MissionPhase::kSurveying);
  EXPECT_EQ(m.executor->second_looks_pending(), 0u);
  for (const Eigen::Vector2d& w :
       PlanSecondLook(SecondLookPattern::kCross, point, 15, 1, interrupted, 10.74)) {
    EXPECT_LT(ClosestApproachM(f.second_look, w), kWaypointTolM) << w.transpose();
  }
  // Back where it left the lawnmower, one ping's travel at most further along it.
  EXPECT_LT((f.returning.back() - interrupted).norm(), kStepM + 1e-9);
  EXPECT_LE(m.progress_m() - interrupted_m, kStepM + 1e-9);
  EXPECT_GT(m.progress_m(), interrupted_m);

  // The rest of the plan is flown to its end, and nothing is executed twice.
  while (!m.sim->trajectory().finished()) ASSERT_TRUE(m.Step().empty());
  EXPECT_DOUBLE_EQ(m.progress_m(), m.sim->trajectory().planned_length_m());
}

TEST(MissionExecutor, FliesAClockwiseCircleAtTheRadiusAroundThePoint) {
  config::SecondLookConfig second_look;
  second_look.set_circle_laps(2);
  Mission m(Lawnmower(), second_look);
  for (int i = 0; i < 200; ++i) m.Step();
  const Eigen::Vector2d interrupted = m.position();
  const Eigen::Vector2d point(45, -20);
  const double radius_m = 12.0;  // Just wider than the 10.74 m turn.
  Result<std::string> note = m.executor->GoBack(3, At(point, radius_m, wire::GoBack::CIRCLE));
  ASSERT_OK(note);
  EXPECT_NE(note->find("circle of 12 m, 2 laps"), std::string::npos) << *note;
  const std::vector<Eigen::Vector2d> corners =
      PlanSecondLook(SecondLookPattern::kCircle, point, radius_m, 2, interrupted,
                     m.sim->trajectory().turn_radius_m());
  const Flown f = FlyUntilBackOnPlan(m);
  EXPECT_EQ(f.executed, std::vector<uint64_t>{3});
  EXPECT_TRUE(f.progress_held);
  EXPECT_TRUE(f.phases_in_order);

  // From the corner it enters at to the same corner two laps later, the path keeps to the
  // circle: never inside it, at most kCirclePathTolM (0.25 m) outside it.
  // The orbit starts at the pose after the one nearest the entry corner.
  auto off_entry = [&](size_t i) { return (f.second_look[i] - corners.front()).norm(); };
  size_t entry = 0;
  while (entry + 1 < f.second_look.size() &&
         !(off_entry(entry) < kStepM && off_entry(entry + 1) > off_entry(entry))) {
    ++entry;
  }
  ASSERT_LT(entry + 1, f.second_look.size()) << "never reached the circle";
  const std::vector<Eigen::Vector2d> orbit(f.second_look.begin() + entry + 1, f.second_look.end());
  double nearest = 1e9, farthest = 0;
  for (const Eigen::Vector2d& p : orbit) {
    nearest = std::min(nearest, (p - point).norm());
    farthest = std::max(farthest, (p - point).norm());
  }
  EXPECT_GE(nearest, radius_m - 1e-3);
  EXPECT_LE(farthest, radius_m + kCirclePathTolM + 1e-3);
  // Clockwise, twice round from the entry corner back to it.
  std::vector<Eigen::Vector2d> loop = {corners.front()};
  loop.insert(loop.end(), orbit.begin(), orbit.end());
  loop.push_back(corners.back());
  EXPECT_NEAR(SweptRad(loop, point), -4 * kPi, 1e-3);
  for (const Eigen::Vector2d& w : corners) {
    EXPECT_LT(ClosestApproachM(f.second_look, w), 0.5 + 0.01) << w.transpose();  // Flown by.
  }
  EXPECT_LT((f.returning.back() - interrupted).norm(), kStepM + 1e-9);
  EXPECT_LE(f.max_step_m, kStepM + 1e-9);
}

TEST(MissionExecutor, QueuedSecondLooksAreExecutedOnceEachInOrder) {
  Mission m;
  for (int i = 0; i < 100; ++i) m.Step();
  ASSERT_OK(m.executor->GoBack(1, At({30, -10}, 8, wire::GoBack::CROSS)));
  for (int i = 0; i < 50; ++i) m.Step();
  ASSERT_OK(m.executor->GoBack(2, At({50, -30}, 8, wire::GoBack::CROSS)));
  EXPECT_EQ(m.executor->second_looks_pending(), 2u);
  const Flown f = FlyUntilBackOnPlan(m);
  EXPECT_EQ(f.executed, (std::vector<uint64_t>{1, 2}));
  EXPECT_TRUE(f.progress_held);
  EXPECT_TRUE(f.phases_in_order);
  EXPECT_LT(ClosestApproachM(f.second_look, {30, -10}), kWaypointTolM);
  EXPECT_LT(ClosestApproachM(f.second_look, {50, -30}), kWaypointTolM);
}

TEST(MissionExecutor, GoBackToAReportedTargetLooksAtItsPosition) {
  Mission m;
  m.executor->NoteReportedTarget(4, {60, -40});
  for (int i = 0; i < 100; ++i) m.Step();
  wire::GoBack g;
  g.set_target_id(4);
  g.set_radius_m(10);
  Result<std::string> note = m.executor->GoBack(11, g);
  ASSERT_OK(note);
  EXPECT_NE(note->find("(target 4)"), std::string::npos) << *note;
  const Flown f = FlyUntilBackOnPlan(m);
  EXPECT_EQ(f.executed, std::vector<uint64_t>{11});
  EXPECT_LT(ClosestApproachM(f.second_look, {60, -40}), kWaypointTolM);  // The cross's centre.
}

TEST(MissionExecutor, TheConfiguredSecondLookFillsWhatTheCommandLeavesUnset) {
  config::SecondLookConfig second_look;
  second_look.set_pattern("circle");
  second_look.set_radius_m(20);
  Mission m(Lawnmower(), second_look);
  m.Step();
  Result<std::string> note = m.executor->GoBack(1, At({40, -20}, 0));
  ASSERT_OK(note);
  EXPECT_NE(note->find("circle of 20 m, 1 lap"), std::string::npos) << *note;
  note = m.executor->GoBack(2, At({40, -20}, 0, wire::GoBack::CROSS));
  ASSERT_OK(note);
  EXPECT_NE(note->find("cross of 20 m"), std::string::npos) << *note;
}

// A rejected GO BACK says why and leaves the vehicle on its plan.
void ExpectRejected(Mission& m, const wire::GoBack& g, const std::string& reason) {
  Result<std::string> r = m.executor->GoBack(99, g);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find(reason), std::string::npos) << r.status().message();
  EXPECT_FALSE(m.sim->on_detour());
  EXPECT_EQ(m.executor->second_looks_pending(), 0u);
}

TEST(MissionExecutor, RejectsACircleTighterThanTheVehicleTurnsNamingBothRadii) {
  Mission m;
  m.Step();
  Result<std::string> r = m.executor->GoBack(1, At({30, -10}, 5, wire::GoBack::CIRCLE));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().message(),
            "circle radius 5 m is tighter than the vehicle's 10.7 m turn radius");
  // Digits enough to tell the two apart.
  ExpectRejected(m, At({30, -10}, 10.7, wire::GoBack::CIRCLE), "vehicle's 10.74 m turn radius");
  // A cross that small is flyable: it flies over each end and turns back.
  EXPECT_OK(m.executor->GoBack(2, At({30, -10}, 5, wire::GoBack::CROSS)));
}

TEST(MissionExecutor, RejectsARadiusOutsideItsRange) {
  Mission m;
  m.Step();
  ExpectRejected(m, At({30, -10}, -2), "radius_m -2 must be in (0, 500]");
  ExpectRejected(m, At({30, -10}, 501), "radius_m 501 must be in (0, 500]");
  ExpectRejected(m, At({30, -10}, std::nan("")), "radius_m nan must be in (0, 500]");
}

TEST(MissionExecutor, RejectsAPointTooFarOrNotFinite) {
  Mission m;
  m.Step();
  ExpectRejected(m, At({6000, 0}, 10), "go_back point is 6000 m away, more than 5000 m");
  wire::GoBack g = At({30, -10}, 10);
  g.set_lat_deg(std::numeric_limits<double>::quiet_NaN());
  ExpectRejected(m, g, "give finite numbers");
  g = At({30, -10}, 10);
  g.set_lon_deg(std::numeric_limits<double>::infinity());
  ExpectRejected(m, g, "lon_deg inf: give finite numbers");
  g.set_lat_deg(89.9);  // Far, far away: in metres, not 5.21671e+06.
  g.set_lon_deg(5.93);
  ExpectRejected(m, g, "go_back point is 52167");
  g.set_lat_deg(91);
  ExpectRejected(m, g, "go_back position: ");
}

TEST(MissionExecutor, RejectsAnUnknownTargetAndATargetWithAPosition) {
  Mission m;
  m.executor->NoteReportedTarget(3, {30, -10});
  m.Step();
  wire::GoBack g;
  g.set_target_id(42);
  ExpectRejected(m, g, "unknown target 42");
  g = At({30, -10}, 10);
  g.set_target_id(3);
  ExpectRejected(m, g, "both target_id 3 and lat_deg/lon_deg");
}

TEST(MissionExecutor, RejectsAnUnknownPattern) {
  Mission m;
  m.Step();
  ExpectRejected(m, At({30, -10}, 10, static_cast<wire::GoBack::Pattern>(7)), "pattern 7 is not");
}

TEST(MissionExecutor, RejectsGoBackOnceTheMissionIsComplete) {
  Mission m;
  m.Step();
  m.executor->Complete();
  EXPECT_EQ(m.executor->phase(), MissionPhase::kComplete);
  ExpectRejected(m, At({30, -10}, 10), "mission complete");
}

TEST(MissionExecutor, RejectsGoBackWhenTheVehicleCannotBeSteered) {
  MissionExecutor replay(std::make_unique<UnsteerableHelm>("recording a.flsrec cannot be steered"),
                         Frame(), {});
  Result<std::string> r = replay.GoBack(1, At({30, -10}, 10));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().message(), "recording a.flsrec cannot be steered");
  EXPECT_EQ(replay.phase(), MissionPhase::kSurveying);

  Mission pier(Lawnmower("static"));
  pier.Step();
  ExpectRejected(pier, At({3, 3}, 10), "static");
}

TEST(PlanSecondLook, CrossRunsWestToEastThenSouthToNorthThroughThePoint) {
  const std::vector<Eigen::Vector2d> w =
      PlanSecondLook(SecondLookPattern::kCross, {10, 20}, 5, 1, {0, 0}, 10.74);
  ASSERT_EQ(w.size(), 4u);
  EXPECT_EQ(w[0], Eigen::Vector2d(5, 20));
  EXPECT_EQ(w[1], Eigen::Vector2d(15, 20));
  EXPECT_EQ(w[2], Eigen::Vector2d(10, 15));
  EXPECT_EQ(w[3], Eigen::Vector2d(10, 25));
}

TEST(PlanSecondLook, CircleIsAClockwisePolygonAroundThePointEnteredNearestTheVehicle) {
  const Eigen::Vector2d centre(10, 20), from(10, -100);  // The vehicle is to the south.
  for (double radius_m : {10.74, 30.0, 500.0}) {
    const std::vector<Eigen::Vector2d> w =
        PlanSecondLook(SecondLookPattern::kCircle, centre, radius_m, 2, from, 10.74);
    ASSERT_GE(w.size(), 2u * 12 + 1);
    EXPECT_LT((w[(w.size() - 1) / 2] - w.front()).norm(), 1e-9);      // Round once: the entry.
    EXPECT_NEAR((w.front() - centre).normalized().y(), -1.0, 1e-12);  // The southern corner.
    EXPECT_LT((w.back() - w.front()).norm(), 1e-9);                   // Closed.
    for (size_t i = 0; i < w.size(); ++i) {
      EXPECT_GE((w[i] - centre).norm(), radius_m);
      EXPECT_LE((w[i] - centre).norm(), radius_m + kCirclePathTolM);
      if (i > 0) {
        const Eigen::Vector2d a = w[i - 1] - centre, b = w[i] - centre;
        EXPECT_LT(a.x() * b.y() - a.y() * b.x(), 0) << i;  // Clockwise.
      }
    }
  }
}

TEST(SecondLookConfig, ValidationNamesTheField) {
  config::SecondLookConfig c;
  EXPECT_OK(ValidateSecondLookConfig(c));
  c.set_pattern("spiral");
  EXPECT_NE(ValidateSecondLookConfig(c).message().find("second_look.pattern: second-look pattern "
                                                       "'spiral' is not cross or circle"),
            std::string::npos);
  c = {};
  c.set_radius_m(0);
  EXPECT_NE(ValidateSecondLookConfig(c).message().find("second_look.radius_m 0"),
            std::string::npos);
  c = {};
  c.set_circle_laps(0);
  EXPECT_NE(ValidateSecondLookConfig(c).message().find("second_look.circle_laps 0"),
            std::string::npos);
}

}  // namespace
}  // namespace fls::subsea
