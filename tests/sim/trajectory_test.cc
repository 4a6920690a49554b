#include "fls/sim/trajectory.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

namespace fls::sim {
namespace {

constexpr double kDtS = 0.1;
constexpr double kRadToDeg = 180.0 / std::numbers::pi;

// (-180, 180].
double HeadingDiffDeg(double a_deg, double b_deg) {
  double d = std::fmod(a_deg - b_deg, 360.0);
  if (d <= -180.0) d += 360.0;
  if (d > 180.0) d -= 360.0;
  return d;
}

Eigen::Vector2d Pos(const TruePose& p) { return {p.x_m, p.y_m}; }

// The initial pose and every pose after a step, until the plan is finished or max_s.
std::vector<TruePose> Fly(Trajectory& trajectory, double max_s = 5000.0) {
  std::vector<TruePose> poses = {trajectory.pose()};
  while (!trajectory.finished() && trajectory.pose().t_s < max_s) {
    poses.push_back(trajectory.Step(kDtS));
  }
  return poses;
}

double SegmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                       const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).norm();
}

// Closest approach of the sampled track (as a polyline) to `point`.
double ClosestApproachM(const std::vector<TruePose>& poses, const Eigen::Vector2d& point) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 1; i < poses.size(); ++i) {
    best = std::min(best, SegmentDistance(point, Pos(poses[i - 1]), Pos(poses[i])));
  }
  return best;
}

TrajectoryConfig Lawnmower() {
  TrajectoryConfig c;
  c.pattern = Pattern::kLawnmower;
  c.start_x_m = 10.0;
  c.start_y_m = 20.0;
  c.heading_deg = 30.0;
  c.lanes = 4;
  c.lane_length_m = 100.0;
  c.lane_spacing_m = 30.0;
  return c;
}

TrajectoryConfig Circle() {
  TrajectoryConfig c;
  c.pattern = Pattern::kCircle;
  c.centre_x_m = 40.0;
  c.centre_y_m = -10.0;
  c.circle_radius_m = 25.0;
  c.start_x_m = -60.0;
  c.start_y_m = -10.0;
  c.heading_deg = 90.0;
  return c;
}

TrajectoryConfig Cross() {
  TrajectoryConfig c;
  c.pattern = Pattern::kCross;
  c.centre_x_m = 30.0;
  c.centre_y_m = 40.0;
  c.cross_arm_m = 30.0;
  c.start_x_m = -20.0;
  c.start_y_m = -30.0;
  c.heading_deg = 0.0;
  return c;
}

TrajectoryConfig Transect() {
  TrajectoryConfig c;
  c.pattern = Pattern::kTransect;
  c.start_x_m = 5.0;
  c.start_y_m = 5.0;
  c.heading_deg = 123.0;
  c.lane_length_m = 200.0;
  return c;
}

std::vector<TrajectoryConfig> MovingConfigs() {
  TrajectoryConfig tight = Circle();  // An orbit at the very limit of the turn rate.
  tight.circle_radius_m = 1.001 * tight.speed_mps / (tight.max_turn_rate_deg_s / kRadToDeg);
  TrajectoryConfig narrow = Lawnmower();  // Lanes closer than a U-turn's diameter.
  narrow.lane_spacing_m = 8.0;
  return {Lawnmower(), Circle(), Cross(), Transect(), tight, narrow};
}

TEST(ParsePattern, AcceptsEveryNameAndRoundTrips) {
  for (Pattern p : {Pattern::kLawnmower, Pattern::kCircle, Pattern::kCross, Pattern::kTransect,
                    Pattern::kStatic}) {
    const Result<Pattern> parsed = ParsePattern(PatternName(p));
    ASSERT_TRUE(parsed.ok()) << PatternName(p);
    EXPECT_EQ(*parsed, p);
  }
}

TEST(ParsePattern, RejectsUnknownNameListingValidOnes) {
  const Result<Pattern> parsed = ParsePattern("spiral");
  ASSERT_FALSE(parsed.ok());
  EXPECT_EQ(parsed.status().code(), Status::Code::kInvalidArgument);
  const std::string& msg = parsed.status().message();
  EXPECT_NE(msg.find("spiral"), std::string::npos);
  for (const char* name : {"lawnmower", "circle", "cross", "transect", "static"}) {
    EXPECT_NE(msg.find(name), std::string::npos) << name;
  }
}

TEST(TrajectoryConfig, DefaultsAreValid) { EXPECT_TRUE(TrajectoryConfig{}.Validate().ok()); }

TEST(TrajectoryConfig, RejectsCircleTighterThanTheVehicleCanTurn) {
  TrajectoryConfig c = Circle();
  c.circle_radius_m = 5.0;  // Minimum at 1.5 m/s and 10 deg/s is 8.6 m.
  const Status s = c.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("circle_radius_m"), std::string::npos) << s.message();
}

TEST(TrajectoryConfig, RejectsNonPositiveSpeedForMovingPattern) {
  TrajectoryConfig c = Lawnmower();
  c.speed_mps = 0.0;
  EXPECT_FALSE(c.Validate().ok());
  c.pattern = Pattern::kStatic;
  EXPECT_TRUE(c.Validate().ok());
}

TEST(Trajectory, LawnmowerFliesItsLanesBoustrophedon) {
  const TrajectoryConfig c = Lawnmower();
  constexpr double kLaneTolM = 1.0;
  constexpr double kHeadingTolDeg = 1e-6;
  Trajectory trajectory(c);
  const std::vector<TruePose> poses = Fly(trajectory);
  ASSERT_TRUE(trajectory.finished());

  // Straight runs: consecutive samples at the same heading.
  struct Stretch {
    size_t first, last;
  };
  std::vector<Stretch> lanes;
  size_t begin = 0;
  for (size_t i = 1; i <= poses.size(); ++i) {
    if (i < poses.size() &&
        std::abs(HeadingDiffDeg(poses[i].heading_deg, poses[i - 1].heading_deg)) < kHeadingTolDeg) {
      continue;
    }
    if ((Pos(poses[i - 1]) - Pos(poses[begin])).norm() > 0.5 * c.lane_length_m) {
      lanes.push_back({begin, i - 1});
    }
    begin = i;
  }
  ASSERT_EQ(static_cast<int>(lanes.size()), c.lanes);

  const Eigen::Vector2d start(c.start_x_m, c.start_y_m);
  const double h = c.heading_deg / kRadToDeg;
  const Eigen::Vector2d along(std::sin(h), std::cos(h));
  const Eigen::Vector2d starboard(std::cos(h), -std::sin(h));
  EXPECT_LT((Pos(poses[lanes[0].first]) - start).norm(), kLaneTolM);
  for (int k = 0; k < c.lanes; ++k) {
    const TruePose& a = poses[lanes[k].first];
    const TruePose& b = poses[lanes[k].last];
    EXPECT_NEAR((Pos(b) - Pos(a)).norm(), c.lane_length_m, kLaneTolM) << "lane " << k;
    EXPECT_NEAR(HeadingDiffDeg(a.heading_deg, c.heading_deg + (k % 2 == 0 ? 0.0 : 180.0)), 0.0,
                kHeadingTolDeg)
        << "lane " << k;
    const Eigen::Vector2d mid = 0.5 * (Pos(a) + Pos(b)) - start;
    EXPECT_NEAR(mid.dot(starboard), k * c.lane_spacing_m, kLaneTolM) << "lane " << k;
    EXPECT_NEAR(mid.dot(along), 0.5 * c.lane_length_m, kLaneTolM) << "lane " << k;
  }
}

TEST(Trajectory, CircleKeepsRadiusAndTangentHeadingAfterEntering) {
  const TrajectoryConfig c = Circle();
  constexpr double kEntryTolM = 0.1;
  constexpr double kEntryTolDeg = 0.5;
  constexpr double kRadiusTolM = 1.0;
  constexpr double kTangentTolDeg = 2.0;
  Trajectory trajectory(c);
  const std::vector<TruePose> poses = Fly(trajectory);
  ASSERT_TRUE(trajectory.finished());
  const Eigen::Vector2d centre(c.centre_x_m, c.centre_y_m);

  // Entered: on the ring and tangent to it (the transit may graze the ring before that).
  size_t entry = poses.size();
  for (size_t i = 0; i < poses.size(); ++i) {
    const Eigen::Vector2d r = Pos(poses[i]) - centre;
    const double tangent_deg = std::atan2(r.x(), r.y()) * kRadToDeg + 90.0;
    if (std::abs(r.norm() - c.circle_radius_m) < kEntryTolM &&
        std::abs(HeadingDiffDeg(poses[i].heading_deg, tangent_deg)) < kEntryTolDeg) {
      entry = i;
      break;
    }
  }
  ASSERT_LT(entry, poses.size()) << "never reached the orbit";
  double swept_deg = 0.0;
  double previous_bearing_deg = 0.0;
  for (size_t i = entry; i < poses.size(); ++i) {
    const Eigen::Vector2d r = Pos(poses[i]) - centre;
    EXPECT_NEAR(r.norm(), c.circle_radius_m, kRadiusTolM) << "t = " << poses[i].t_s;
    const double bearing_deg = std::atan2(r.x(), r.y()) * kRadToDeg;  // Clockwise from north.
    // Clockwise orbit: the heading is the bearing from the centre plus 90 degrees.
    EXPECT_NEAR(HeadingDiffDeg(poses[i].heading_deg, bearing_deg + 90.0), 0.0, kTangentTolDeg)
        << "t = " << poses[i].t_s;
    if (i > entry) swept_deg += HeadingDiffDeg(bearing_deg, previous_bearing_deg);
    previous_bearing_deg = bearing_deg;
  }
  EXPECT_GT(swept_deg, 359.0 * c.circle_laps);  // Positive: clockwise.
  EXPECT_GT(trajectory.planned_length_m(), 2.0 * std::numbers::pi * c.circle_radius_m);
}

TEST(Trajectory, CrossPassesOverCentreTwiceInPerpendicularDirections) {
  const TrajectoryConfig c = Cross();
  constexpr double kCentreTolM = 1.0;
  constexpr double kHeadingTolDeg = 1.0;
  Trajectory trajectory(c);
  const std::vector<TruePose> poses = Fly(trajectory);
  ASSERT_TRUE(trajectory.finished());
  const Eigen::Vector2d centre(c.centre_x_m, c.centre_y_m);

  // Each pass: a contiguous stretch within kCentreTolM; keep its closest sample.
  std::vector<size_t> passes;
  bool inside = false;
  for (size_t i = 0; i < poses.size(); ++i) {
    const double d = (Pos(poses[i]) - centre).norm();
    if (d < kCentreTolM) {
      if (!inside) passes.push_back(i);
      if (d < (Pos(poses[passes.back()]) - centre).norm()) passes.back() = i;
    }
    inside = d < kCentreTolM;
  }
  ASSERT_EQ(passes.size(), 2u);
  EXPECT_NEAR(HeadingDiffDeg(poses[passes[0]].heading_deg, c.heading_deg), 0.0, kHeadingTolDeg);
  EXPECT_NEAR(HeadingDiffDeg(poses[passes[1]].heading_deg, c.heading_deg + 90.0), 0.0,
              kHeadingTolDeg);
  // Both passes run straight over the whole arm on either side of the centre.
  for (size_t p : passes) {
    for (size_t i = 0; i < poses.size(); ++i) {
      const double along_m = std::abs(poses[i].t_s - poses[p].t_s) * c.speed_mps;
      if (along_m < c.cross_arm_m - 1.0) {
        EXPECT_NEAR(HeadingDiffDeg(poses[i].heading_deg, poses[p].heading_deg), 0.0, kHeadingTolDeg)
            << "t = " << poses[i].t_s;
      }
    }
  }
}

TEST(Trajectory, TransectIsStraightAndEndsAfterItsLength) {
  const TrajectoryConfig c = Transect();
  constexpr double kLineTolM = 1e-6;
  Trajectory trajectory(c);
  const std::vector<TruePose> poses = Fly(trajectory);
  ASSERT_TRUE(trajectory.finished());
  const Eigen::Vector2d start(c.start_x_m, c.start_y_m);
  const double h = c.heading_deg / kRadToDeg;
  const Eigen::Vector2d end = start + c.lane_length_m * Eigen::Vector2d(std::sin(h), std::cos(h));
  for (const TruePose& p : poses) {
    EXPECT_LT(SegmentDistance(Pos(p), start, end), kLineTolM);
    EXPECT_NEAR(p.heading_deg, c.heading_deg, 1e-9);
  }
  EXPECT_LT((Pos(poses.back()) - end).norm(), kLineTolM);
  EXPECT_NEAR(poses.back().t_s, c.lane_length_m / c.speed_mps, kDtS);
  EXPECT_NEAR(trajectory.planned_length_m(), c.lane_length_m, kLineTolM);
}

TEST(Trajectory, StaticNeverMovesNorFinishes) {
  TrajectoryConfig c;
  c.pattern = Pattern::kStatic;
  c.start_x_m = -3.0;
  c.start_y_m = 7.0;
  c.heading_deg = 275.0;
  Trajectory trajectory(c);
  for (int i = 0; i < 10000; ++i) {
    const TruePose& p = trajectory.Step(0.25);
    ASSERT_EQ(p.x_m, c.start_x_m);
    ASSERT_EQ(p.y_m, c.start_y_m);
    ASSERT_EQ(p.heading_deg, c.heading_deg);
    ASSERT_EQ(p.speed_mps, 0.0);
    ASSERT_FALSE(trajectory.finished());
  }
  EXPECT_DOUBLE_EQ(trajectory.pose().t_s, 2500.0);
}

TEST(Trajectory, NeverExceedsTurnRateAndHeadingNeverJumps) {
  for (const TrajectoryConfig& c : MovingConfigs()) {
    const double kRateTolDegS = 1e-6 * c.max_turn_rate_deg_s;
    Trajectory trajectory(c);
    if (c.pattern == Pattern::kLawnmower) trajectory.Step(60.0);
    if (c.pattern == Pattern::kLawnmower) {
      trajectory.InsertDetour(Trajectory::SecondLookCross({50.0, 60.0}, 15.0));
    }
    const std::vector<TruePose> poses = Fly(trajectory);
    ASSERT_TRUE(trajectory.finished()) << PatternName(c.pattern);
    double max_rate = 0.0;
    for (size_t i = 1; i < poses.size(); ++i) {
      const double rate =
          std::abs(HeadingDiffDeg(poses[i].heading_deg, poses[i - 1].heading_deg)) / kDtS;
      max_rate = std::max(max_rate, rate);
    }
    EXPECT_LE(max_rate, c.max_turn_rate_deg_s + kRateTolDegS) << PatternName(c.pattern);
    if (c.pattern != Pattern::kTransect) {  // It does turn, near the limit.
      EXPECT_GT(max_rate, 0.5 * c.max_turn_rate_deg_s) << PatternName(c.pattern);
    }
  }
}

TEST(Trajectory, SpeedIsConstantUntilFinished) {
  constexpr double kSpeedRelTol = 1e-3;  // Chords of turns are a little shorter than arcs.
  for (const TrajectoryConfig& c : MovingConfigs()) {
    Trajectory trajectory(c);
    const std::vector<TruePose> poses = Fly(trajectory);
    ASSERT_TRUE(trajectory.finished());
    for (size_t i = 1; i + 1 < poses.size(); ++i) {  // The last step stops at the end.
      const double v = (Pos(poses[i]) - Pos(poses[i - 1])).norm() / kDtS;
      ASSERT_NEAR(v, c.speed_mps, kSpeedRelTol * c.speed_mps)
          << PatternName(c.pattern) << " t = " << poses[i].t_s;
      ASSERT_EQ(poses[i].speed_mps, c.speed_mps);
    }
    EXPECT_EQ(poses.back().speed_mps, 0.0);
    EXPECT_NEAR(poses.back().t_s * c.speed_mps, trajectory.planned_length_m(), c.speed_mps * kDtS);
  }
}

TEST(Trajectory, DetourVisitsWaypointsThenResumesAtTheInterruption) {
  const TrajectoryConfig c = Lawnmower();
  constexpr double kWaypointTolM = 1.0;
  constexpr double kPerpendicularTolDeg = 2.0;
  const double kStepM = c.speed_mps * kDtS;
  Trajectory reference(c);
  const std::vector<TruePose> ref = Fly(reference);

  Trajectory trajectory(c);
  while (trajectory.pose().t_s < 100.0 - 1e-9) trajectory.Step(kDtS);
  const TruePose interrupted = trajectory.pose();
  const double interrupted_m = trajectory.planned_progress_m();
  const Eigen::Vector2d target(60.0, 50.0);
  const std::vector<Eigen::Vector2d> waypoints = Trajectory::SecondLookCross(target, 15.0);
  const uint64_t id = trajectory.InsertDetour(waypoints);
  EXPECT_TRUE(trajectory.on_detour());
  EXPECT_FALSE(trajectory.finished());

  std::vector<TruePose> detour = {trajectory.pose()};
  std::vector<uint64_t> completed;
  while (trajectory.on_detour() && trajectory.pose().t_s < 2000.0) {
    detour.push_back(trajectory.Step(kDtS));
    for (uint64_t done : trajectory.TakeCompletedDetours()) completed.push_back(done);
    if (trajectory.on_detour()) {
      ASSERT_EQ(trajectory.planned_progress_m(), interrupted_m);
    }
  }
  ASSERT_FALSE(trajectory.on_detour());
  EXPECT_EQ(completed, std::vector<uint64_t>{id});
  EXPECT_TRUE(trajectory.TakeCompletedDetours().empty());
  for (const Eigen::Vector2d& w : waypoints) {
    EXPECT_LT(ClosestApproachM(detour, w), kWaypointTolM) << w.transpose();
  }
  // The second look passes the target twice, west-east then south-north.
  std::vector<double> pass_headings;
  for (size_t i = 1; i + 1 < detour.size(); ++i) {
    const double d = (Pos(detour[i]) - target).norm();
    if (d < kWaypointTolM && d <= (Pos(detour[i - 1]) - target).norm() &&
        d < (Pos(detour[i + 1]) - target).norm()) {
      pass_headings.push_back(detour[i].heading_deg);
    }
  }
  ASSERT_EQ(pass_headings.size(), 2u);
  EXPECT_NEAR(HeadingDiffDeg(pass_headings[0], 90.0), 0.0, kPerpendicularTolDeg);
  EXPECT_NEAR(HeadingDiffDeg(pass_headings[1], 0.0), 0.0, kPerpendicularTolDeg);

  // Back where it left the plan, with the heading it had, then on the planned route.
  const double kChordTolM = kStepM * kStepM / (8.0 * trajectory.turn_radius_m()) + 1e-9;
  EXPECT_LT(ClosestApproachM({detour.end()[-2], detour.back()}, Pos(interrupted)), kChordTolM);
  EXPECT_LE(trajectory.planned_progress_m() - interrupted_m, kStepM + 1e-9);
  EXPECT_NEAR(HeadingDiffDeg(detour.back().heading_deg, interrupted.heading_deg), 0.0,
              c.max_turn_rate_deg_s * kDtS);
  while (!trajectory.finished()) {
    const TruePose& p = trajectory.Step(kDtS);
    const size_t k = std::min(
        ref.size() - 1, static_cast<size_t>(std::lround(trajectory.planned_progress_m() / kStepM)));
    ASSERT_LT((Pos(p) - Pos(ref[k])).norm(), 0.5 * kStepM + 1e-6) << "t = " << p.t_s;
  }
  EXPECT_GT(trajectory.pose().t_s, ref.back().t_s + 60.0);  // The detour took its time.
}

TEST(Trajectory, DetoursFromAnyPoseResumeThePlanExactly) {
  // Random waypoints inserted at random times exercise every kind of turn-limited connection.
  const TrajectoryConfig c = Lawnmower();
  const double kStepM = c.speed_mps * kDtS;
  const double kResumeTolM = 0.5 * kStepM + 1e-6;
  const double kRateTolDegS = 1e-6 * c.max_turn_rate_deg_s;
  constexpr double kWaypointTolM = 1.0;
  Trajectory reference(c);
  const std::vector<TruePose> ref = Fly(reference);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> coord(-50.0, 150.0);
  std::uniform_int_distribution<int> count(1, 5);
  std::uniform_int_distribution<int> steps(0, 2000);
  for (int trial = 0; trial < 40; ++trial) {
    Trajectory trajectory(c);
    for (int i = steps(rng); i > 0; --i) trajectory.Step(kDtS);
    std::vector<Eigen::Vector2d> waypoints(count(rng));
    for (Eigen::Vector2d& w : waypoints) w = {coord(rng), coord(rng)};
    trajectory.InsertDetour(waypoints);
    std::vector<TruePose> poses = {trajectory.pose()};
    while (trajectory.on_detour() && trajectory.pose().t_s < 20000.0) {
      poses.push_back(trajectory.Step(kDtS));
      const double rate =
          std::abs(HeadingDiffDeg(poses.back().heading_deg, poses[poses.size() - 2].heading_deg)) /
          kDtS;
      ASSERT_LE(rate, c.max_turn_rate_deg_s + kRateTolDegS) << "trial " << trial;
    }
    ASSERT_FALSE(trajectory.on_detour()) << "trial " << trial;
    for (const Eigen::Vector2d& w : waypoints) {
      EXPECT_LT(ClosestApproachM(poses, w), kWaypointTolM) << "trial " << trial;
    }
    const size_t k = std::min(
        ref.size() - 1, static_cast<size_t>(std::lround(trajectory.planned_progress_m() / kStepM)));
    EXPECT_LT((Pos(trajectory.pose()) - Pos(ref[k])).norm(), kResumeTolM) << "trial " << trial;
  }
}

TEST(Trajectory, DetourInsertedDuringADetourQueuesBehindIt) {
  constexpr double kWaypointTolM = 1.0;
  Trajectory trajectory(Lawnmower());
  trajectory.Step(30.0);
  const std::vector<Eigen::Vector2d> first = {{40.0, 80.0}};
  const std::vector<Eigen::Vector2d> second = {{-20.0, 60.0}, {-20.0, 100.0}};
  const uint64_t id1 = trajectory.InsertDetour(first);
  trajectory.Step(kDtS);
  const uint64_t id2 = trajectory.InsertDetour(second);
  EXPECT_NE(id1, id2);
  std::vector<TruePose> poses = {trajectory.pose()};
  std::vector<uint64_t> completed;
  while (trajectory.on_detour() && trajectory.pose().t_s < 3000.0) {
    poses.push_back(trajectory.Step(kDtS));
    for (uint64_t done : trajectory.TakeCompletedDetours()) completed.push_back(done);
  }
  EXPECT_EQ(completed, (std::vector<uint64_t>{id1, id2}));
  for (const auto& w : {first[0], second[0], second[1]}) {
    EXPECT_LT(ClosestApproachM(poses, w), kWaypointTolM) << w.transpose();
  }
  Fly(trajectory);
  EXPECT_TRUE(trajectory.finished());
}

TEST(Trajectory, GentleCornersAreFlownByWithinHalfAMetre) {
  constexpr double kFlyByTolM = 0.5 + 1e-6;
  TrajectoryConfig c = Transect();
  Trajectory trajectory(c);
  std::vector<Eigen::Vector2d> polyline;  // A wide arc in 10-degree steps.
  for (int i = 0; i <= 9; ++i) {
    const double a = i * 10.0 / kRadToDeg;
    polyline.emplace_back(100.0 * std::cos(a), 100.0 * std::sin(a));
  }
  trajectory.InsertDetour(polyline);
  std::vector<TruePose> poses = {trajectory.pose()};
  while (trajectory.TakeCompletedDetours().empty() && trajectory.pose().t_s < 3000.0) {
    poses.push_back(trajectory.Step(kDtS));
  }
  for (const Eigen::Vector2d& w : polyline) {
    EXPECT_LT(ClosestApproachM(poses, w), kFlyByTolM) << w.transpose();
  }
  // No loops at the corners: heading only ever turns one way along the arc (to port).
  size_t first_at_arc = 0;
  while ((Pos(poses[first_at_arc]) - polyline[0]).norm() > kFlyByTolM) ++first_at_arc;
  for (size_t i = first_at_arc + 1; i < poses.size(); ++i) {
    EXPECT_LE(HeadingDiffDeg(poses[i].heading_deg, poses[i - 1].heading_deg), 1e-9);
  }
}

TEST(Trajectory, StaticVehicleCompletesDetourAtOnceWithoutMoving) {
  TrajectoryConfig c;
  c.pattern = Pattern::kStatic;
  Trajectory trajectory(c);
  const uint64_t id = trajectory.InsertDetour({{10.0, 10.0}});
  EXPECT_FALSE(trajectory.on_detour());
  EXPECT_EQ(trajectory.TakeCompletedDetours(), std::vector<uint64_t>{id});
  trajectory.Step(10.0);
  EXPECT_EQ(trajectory.pose().x_m, 0.0);
  EXPECT_EQ(trajectory.pose().y_m, 0.0);
}

TEST(Trajectory, SecondLookCrossIsTwoPerpendicularPassesThroughItsCentre) {
  constexpr double kTolM = 1e-12;
  const Eigen::Vector2d centre(3.0, -4.0);
  const std::vector<Eigen::Vector2d> w = Trajectory::SecondLookCross(centre, 20.0);
  ASSERT_EQ(w.size(), 4u);
  EXPECT_LT((0.5 * (w[0] + w[1]) - centre).norm(), kTolM);
  EXPECT_LT((0.5 * (w[2] + w[3]) - centre).norm(), kTolM);
  EXPECT_NEAR((w[1] - w[0]).norm(), 40.0, kTolM);
  EXPECT_NEAR((w[3] - w[2]).norm(), 40.0, kTolM);
  EXPECT_NEAR((w[1] - w[0]).dot(w[3] - w[2]), 0.0, kTolM);
}

TEST(Trajectory, SameConfigAndDetoursGiveIdenticalPoses) {
  for (const TrajectoryConfig& c : MovingConfigs()) {
    Trajectory a(c);
    Trajectory b(c);
    for (int i = 0; i < 6000; ++i) {
      if (i == 700) {
        a.InsertDetour(Trajectory::SecondLookCross({20.0, 30.0}, 12.0));
        b.InsertDetour(Trajectory::SecondLookCross({20.0, 30.0}, 12.0));
      }
      const TruePose& pa = a.Step(kDtS);
      const TruePose& pb = b.Step(kDtS);
      ASSERT_EQ(pa.t_s, pb.t_s);
      ASSERT_EQ(pa.x_m, pb.x_m);
      ASSERT_EQ(pa.y_m, pb.y_m);
      ASSERT_EQ(pa.heading_deg, pb.heading_deg);
      ASSERT_EQ(pa.speed_mps, pb.speed_mps);
    }
  }
}

}  // namespace
}  // namespace fls::sim
