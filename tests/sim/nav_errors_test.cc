#include "fls/sim/nav_errors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

namespace fls::sim {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

// (-180, 180].
double HeadingDiffDeg(double a_deg, double b_deg) {
  double d = std::fmod(a_deg - b_deg, 360.0);
  if (d <= -180.0) d += 360.0;
  if (d > 180.0) d -= 360.0;
  return d;
}

TruePose PoseAt(double t_s) {
  TruePose p;
  p.t_s = t_s;
  p.x_m = 100.0 + 0.5 * t_s;  // A slow straight run to the east.
  p.y_m = -40.0;
  p.heading_deg = 90.0;
  p.speed_mps = 0.5;
  p.depth_m = 12.0;
  p.altitude_m = 6.0;
  return p;
}

struct Stats {
  double mean = 0.0;
  double stddev = 0.0;
};

Stats Compute(const std::vector<double>& v) {
  Stats s;
  for (double x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  for (double x : v) s.stddev += (x - s.mean) * (x - s.mean);
  s.stddev = std::sqrt(s.stddev / static_cast<double>(v.size() - 1));
  return s;
}

NavErrorConfig QuietAsv() {
  NavErrorConfig c = NavErrorConfig::For(VehicleKind::kAsv);
  c.random_jumps_per_hour = 0.0;
  return c;
}

NavErrorConfig RovWithoutUsbl(double drift_mps, uint64_t seed) {
  NavErrorConfig c = NavErrorConfig::For(VehicleKind::kRov);
  c.usbl_interval_s = 0.0;
  c.position_noise_m = 0.0;
  c.ins_drift_mps = drift_mps;
  c.seed = seed;
  return c;
}

void ExpectSameSample(const NavSample& a, const NavSample& b) {
  EXPECT_EQ(a.x_m, b.x_m);
  EXPECT_EQ(a.y_m, b.y_m);
  EXPECT_EQ(a.heading_deg, b.heading_deg);
  EXPECT_EQ(a.speed_mps, b.speed_mps);
  EXPECT_EQ(a.depth_m, b.depth_m);
  EXPECT_EQ(a.altitude_m, b.altitude_m);
  EXPECT_EQ(a.source, b.source);
  EXPECT_EQ(a.position_stddev_m, b.position_stddev_m);
  EXPECT_EQ(a.heading_stddev_deg, b.heading_stddev_deg);
}

TEST(ParseVehicleKind, AcceptsEveryNameAndRoundTrips) {
  for (VehicleKind k : {VehicleKind::kAsv, VehicleKind::kRov, VehicleKind::kAuv}) {
    const Result<VehicleKind> parsed = ParseVehicleKind(VehicleKindName(k));
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(*parsed, k);
  }
}

TEST(ParseVehicleKind, RejectsUnknownNameListingValidOnes) {
  const Result<VehicleKind> parsed = ParseVehicleKind("boat");
  ASSERT_FALSE(parsed.ok());
  const std::string& msg = parsed.status().message();
  for (const char* name : {"boat", "asv", "rov", "auv"}) {
    EXPECT_NE(msg.find(name), std::string::npos) << name;
  }
}

TEST(NavErrorConfig, DefaultsPerKindAreValidAndFitTheVehicle) {
  for (VehicleKind k : {VehicleKind::kAsv, VehicleKind::kRov, VehicleKind::kAuv}) {
    const NavErrorConfig c = NavErrorConfig::For(k);
    EXPECT_TRUE(c.Validate().ok()) << VehicleKindName(k);
    EXPECT_EQ(c.kind, k);
  }
  EXPECT_EQ(NavErrorConfig::For(VehicleKind::kAsv).ins_drift_mps, 0.0);
  EXPECT_GT(NavErrorConfig::For(VehicleKind::kAsv).random_jumps_per_hour, 0.0);
  EXPECT_GT(NavErrorConfig::For(VehicleKind::kRov).ins_drift_mps, 0.0);
  EXPECT_GT(NavErrorConfig::For(VehicleKind::kRov).usbl_interval_s, 0.0);
  EXPECT_GT(NavErrorConfig::For(VehicleKind::kAuv).usbl_interval_s, 0.0);
}

TEST(NavErrorConfig, RejectsNegativeSigmaNamingTheField) {
  NavErrorConfig c;
  c.heading_noise_deg = -1.0;
  const Status s = c.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("heading_noise_deg"), std::string::npos);
}

TEST(NavErrorModel, SourceIsDgpsForAsvAndInsOrUsblForRov) {
  NavErrorModel asv(NavErrorConfig::For(VehicleKind::kAsv));
  NavErrorModel rov(NavErrorConfig::For(VehicleKind::kRov));  // USBL every 10 s.
  int usbl = 0;
  for (int i = 0; i <= 600; ++i) {  // 60 s at 10 Hz.
    const TruePose truth = PoseAt(i / 10.0);
    EXPECT_EQ(asv.Measure(truth).source, NavSource::kDgps);
    const NavSample s = rov.Measure(truth);
    if (s.source == NavSource::kUsbl) {
      ++usbl;
      EXPECT_EQ(i % 100, 0) << "fix at t = " << truth.t_s;
    } else {
      EXPECT_EQ(s.source, NavSource::kIns);
    }
    EXPECT_EQ(s.lat_deg, 0.0);
    EXPECT_EQ(s.lon_deg, 0.0);
  }
  EXPECT_EQ(usbl, 6);
}

TEST(NavErrorModel, DgpsJumpAppearsExactlyInItsWindow) {
  NavErrorConfig c = QuietAsv();
  const DgpsJump jump{100.0, 5.0, 5.0, -3.0};
  c.jumps = {jump};
  constexpr double kSigmas = 5.0;  // Per-sample bound, in noise sigmas.
  const double tol_m = kSigmas * c.position_noise_m;
  NavErrorModel model(c);
  std::vector<double> inside_x, inside_y;
  for (int i = 0; i <= 2000; ++i) {  // 200 s at 10 Hz; t exact in binary at the window's ends.
    const TruePose truth = PoseAt(i / 10.0);
    const NavSample s = model.Measure(truth);
    const double ex = s.x_m - truth.x_m;
    const double ey = s.y_m - truth.y_m;
    const bool in_window = truth.t_s >= jump.start_s && truth.t_s < jump.start_s + jump.duration_s;
    if (in_window) {
      inside_x.push_back(ex);
      inside_y.push_back(ey);
      EXPECT_NEAR(ex, jump.dx_m, tol_m) << "t = " << truth.t_s;
      EXPECT_NEAR(ey, jump.dy_m, tol_m) << "t = " << truth.t_s;
    } else {
      EXPECT_NEAR(ex, 0.0, tol_m) << "t = " << truth.t_s;
      EXPECT_NEAR(ey, 0.0, tol_m) << "t = " << truth.t_s;
    }
  }
  ASSERT_EQ(inside_x.size(), 50u);
  const double mean_tol_m = 4.0 * c.position_noise_m / std::sqrt(50.0);
  EXPECT_NEAR(Compute(inside_x).mean, jump.dx_m, mean_tol_m);
  EXPECT_NEAR(Compute(inside_y).mean, jump.dy_m, mean_tol_m);
  EXPECT_TRUE(model.random_jumps().empty());
}

TEST(NavErrorModel, RandomJumpsFollowConfiguredRateMagnitudeAndDuration) {
  NavErrorConfig c = NavErrorConfig::For(VehicleKind::kAsv);
  c.random_jumps_per_hour = 120.0;
  constexpr double kHours = 2.0;
  constexpr double kCountRelTol = 0.25;  // About 4 sigma of a Poisson count of 240.
  NavErrorModel model(c);
  for (int i = 0; i <= 3600 * kHours; ++i) model.Measure(PoseAt(i));
  const std::vector<DgpsJump>& jumps = model.random_jumps();
  const double expected = c.random_jumps_per_hour * kHours;
  EXPECT_NEAR(static_cast<double>(jumps.size()), expected, kCountRelTol * expected);
  for (const DgpsJump& j : jumps) {
    const double magnitude_m = std::hypot(j.dx_m, j.dy_m);
    EXPECT_GE(magnitude_m, c.jump_min_m - 1e-9);
    EXPECT_LE(magnitude_m, c.jump_max_m + 1e-9);
    EXPECT_GE(j.duration_s, c.jump_min_duration_s);
    EXPECT_LE(j.duration_s, c.jump_max_duration_s);
  }
}

TEST(NavErrorModel, RandomJumpsAreMeasuredWhileTheyLast) {
  NavErrorConfig c = NavErrorConfig::For(VehicleKind::kAsv);
  c.random_jumps_per_hour = 60.0;
  const double tol_m = 5.0 * c.position_noise_m;
  NavErrorModel model(c);
  std::vector<std::pair<TruePose, NavSample>> samples;
  for (int i = 0; i <= 14400; ++i) {  // One hour at 4 Hz.
    const TruePose truth = PoseAt(i / 4.0);
    samples.emplace_back(truth, model.Measure(truth));
  }
  ASSERT_GT(model.random_jumps().size(), 20u);
  for (const auto& [truth, s] : samples) {
    Eigen::Vector2d expected = Eigen::Vector2d::Zero();
    for (const DgpsJump& j : model.random_jumps()) {
      if (truth.t_s >= j.start_s && truth.t_s < j.start_s + j.duration_s) {
        expected += Eigen::Vector2d(j.dx_m, j.dy_m);
      }
    }
    ASSERT_NEAR(s.x_m - truth.x_m, expected.x(), tol_m) << "t = " << truth.t_s;
    ASSERT_NEAR(s.y_m - truth.y_m, expected.y(), tol_m) << "t = " << truth.t_s;
  }
}

TEST(NavErrorModel, InsDriftGrowsAtTheConfiguredRateWithoutUsbl) {
  constexpr double kDriftMps = 0.03;
  constexpr double kDurationS = 3600.0;
  constexpr double kRateRelTol = 0.2;
  constexpr int kSeeds = 8;
  double ratio_sum = 0.0;
  std::vector<double> directions_deg;
  for (int seed = 1; seed <= kSeeds; ++seed) {
    NavErrorModel model(RovWithoutUsbl(kDriftMps, seed));
    NavSample s;
    TruePose truth;
    for (int i = 0; i <= kDurationS; ++i) {
      truth = PoseAt(i);
      s = model.Measure(truth);
      ASSERT_EQ(s.source, NavSource::kIns);
    }
    const Eigen::Vector2d error(s.x_m - truth.x_m, s.y_m - truth.y_m);
    const double ratio = error.norm() / kDurationS / kDriftMps;
    EXPECT_LE(ratio, 1.0 + 1e-9);  // The drift cannot outrun its own speed.
    ratio_sum += ratio;
    directions_deg.push_back(std::atan2(error.x(), error.y()) * kRadToDeg);
  }
  EXPECT_NEAR(ratio_sum / kSeeds, 1.0, kRateRelTol);
  // The drift direction is drawn per seed.
  double spread_deg = 0.0;
  for (double d : directions_deg) {
    spread_deg = std::max(spread_deg, std::abs(HeadingDiffDeg(d, directions_deg[0])));
  }
  EXPECT_GT(spread_deg, 30.0);
}

TEST(NavErrorModel, UsblFixesBoundTheInsError) {
  const NavErrorConfig c = NavErrorConfig::For(VehicleKind::kRov);
  constexpr double kDurationS = 7200.0;
  constexpr double kBoundM = 3.0;  // Unaided, the drift alone would reach 144 m.
  NavErrorModel model(c);
  double max_error_m = 0.0;
  double sum_sq_m2 = 0.0;
  int n = 0;
  for (int i = 0; i <= kDurationS; ++i) {
    const TruePose truth = PoseAt(i);
    const NavSample s = model.Measure(truth);
    const double e = std::hypot(s.x_m - truth.x_m, s.y_m - truth.y_m);
    max_error_m = std::max(max_error_m, e);
    sum_sq_m2 += e * e;
    ++n;
  }
  EXPECT_LT(max_error_m, kBoundM);
  EXPECT_LT(std::sqrt(sum_sq_m2 / n), kBoundM / 2.0);
}

TEST(NavErrorModel, ReportedStddevGrowsBetweenFixesAndDropsAtAFix) {
  NavErrorModel model(NavErrorConfig::For(VehicleKind::kRov));
  double previous = 0.0;
  int drops = 0;
  for (int i = 0; i <= 600; ++i) {
    const NavSample s = model.Measure(PoseAt(i));
    if (i > 0) {
      if (s.source == NavSource::kUsbl) {
        EXPECT_LT(s.position_stddev_m, previous) << "t = " << i;
        ++drops;
      } else {
        EXPECT_GT(s.position_stddev_m, previous) << "t = " << i;
      }
    }
    previous = s.position_stddev_m;
  }
  EXPECT_EQ(drops, 60);
}

TEST(NavErrorModel, HeadingBiasShowsAsTheMeanHeadingError) {
  NavErrorConfig c = QuietAsv();
  c.heading_bias_deg = 2.0;
  c.heading_noise_deg = 0.5;
  constexpr int kSamples = 10000;
  const double mean_tol_deg = 4.0 * c.heading_noise_deg / std::sqrt(kSamples);
  NavErrorModel model(c);
  std::vector<double> errors;
  for (int i = 0; i < kSamples; ++i) {
    TruePose truth = PoseAt(i * 0.25);
    truth.heading_deg = 359.0;  // The bias carries the measurement across north.
    const NavSample s = model.Measure(truth);
    ASSERT_GE(s.heading_deg, 0.0);
    ASSERT_LT(s.heading_deg, 360.0);
    errors.push_back(HeadingDiffDeg(s.heading_deg, truth.heading_deg));
  }
  EXPECT_NEAR(Compute(errors).mean, c.heading_bias_deg, mean_tol_deg);
}

TEST(NavErrorModel, NoiseStatisticsMatchTheConfiguredSigmas) {
  NavErrorConfig c = QuietAsv();
  c.heading_bias_deg = 0.0;
  constexpr int kSamples = 10000;
  constexpr double kSigmaRelTol = 0.15;
  NavErrorModel model(c);
  std::vector<double> ex, ey, eh;
  for (int i = 0; i < kSamples; ++i) {
    const TruePose truth = PoseAt(i * 0.25);
    const NavSample s = model.Measure(truth);
    ex.push_back(s.x_m - truth.x_m);
    ey.push_back(s.y_m - truth.y_m);
    eh.push_back(HeadingDiffDeg(s.heading_deg, truth.heading_deg));
    ASSERT_EQ(s.position_stddev_m, c.position_noise_m);
    ASSERT_EQ(s.heading_stddev_deg, c.heading_noise_deg);
  }
  const double mean_tol = 4.0 / std::sqrt(kSamples);  // In sigmas.
  for (const auto* e : {&ex, &ey}) {
    const Stats st = Compute(*e);
    EXPECT_NEAR(st.stddev, c.position_noise_m, kSigmaRelTol * c.position_noise_m);
    EXPECT_NEAR(st.mean, 0.0, mean_tol * c.position_noise_m);
  }
  const Stats sh = Compute(eh);
  EXPECT_NEAR(sh.stddev, c.heading_noise_deg, kSigmaRelTol * c.heading_noise_deg);
  EXPECT_NEAR(sh.mean, 0.0, mean_tol * c.heading_noise_deg);
}

TEST(NavErrorModel, CorrelatedNoiseKeepsItsSigmaAndCorrelationTime) {
  NavErrorConfig c = QuietAsv();
  c.position_noise_tau_s = 10.0;
  constexpr int kSamples = 40000;  // 1 Hz: about 2000 independent stretches.
  constexpr double kSigmaRelTol = 0.15;
  constexpr double kCorrelationTol = 0.03;
  NavErrorModel model(c);
  std::vector<double> ex;
  for (int i = 0; i < kSamples; ++i) {
    const TruePose truth = PoseAt(i);
    ex.push_back(model.Measure(truth).x_m - truth.x_m);
  }
  const Stats st = Compute(ex);
  EXPECT_NEAR(st.stddev, c.position_noise_m, kSigmaRelTol * c.position_noise_m);
  double lag1 = 0.0;
  for (int i = 1; i < kSamples; ++i) lag1 += (ex[i] - st.mean) * (ex[i - 1] - st.mean);
  lag1 /= (kSamples - 1) * st.stddev * st.stddev;
  EXPECT_NEAR(lag1, std::exp(-1.0 / c.position_noise_tau_s), kCorrelationTol);
}

TEST(NavErrorModel, DriftFixesAndJumpsDoNotDependOnTheSampleRate) {
  for (VehicleKind k : {VehicleKind::kAsv, VehicleKind::kRov}) {
    NavErrorConfig c = NavErrorConfig::For(k);
    c.random_jumps_per_hour = 60.0;
    NavErrorModel slow(c);
    NavErrorModel fast(c);
    for (int i = 0; i <= 36000; ++i) {  // One hour at 10 Hz and at 1 Hz.
      fast.Measure(PoseAt(i / 10.0));
      if (i % 10 == 0) {
        slow.Measure(PoseAt(i / 10.0));
        ASSERT_NEAR((slow.ins_error_m() - fast.ins_error_m()).norm(), 0.0, 1e-9) << i;
      }
    }
    ASSERT_EQ(slow.random_jumps().size(), fast.random_jumps().size());
    for (size_t j = 0; j < slow.random_jumps().size(); ++j) {
      EXPECT_EQ(slow.random_jumps()[j].start_s, fast.random_jumps()[j].start_s);
      EXPECT_EQ(slow.random_jumps()[j].dx_m, fast.random_jumps()[j].dx_m);
    }
  }
}

TEST(NavErrorModel, SameSeedGivesIdenticalSamples) {
  for (VehicleKind k : {VehicleKind::kAsv, VehicleKind::kRov, VehicleKind::kAuv}) {
    NavErrorConfig c = NavErrorConfig::For(k);
    c.random_jumps_per_hour = 120.0;
    c.seed = 42;
    NavErrorModel a(c);
    NavErrorModel b(c);
    for (int i = 0; i < 3000; ++i) {
      const TruePose truth = PoseAt(i * 0.5);
      ExpectSameSample(a.Measure(truth), b.Measure(truth));
    }
  }
}

TEST(NavErrorModel, DifferentSeedsGiveDifferentSamples) {
  for (VehicleKind k : {VehicleKind::kAsv, VehicleKind::kRov, VehicleKind::kAuv}) {
    NavErrorConfig c = NavErrorConfig::For(k);
    c.seed = 1;
    NavErrorModel a(c);
    c.seed = 2;
    NavErrorModel b(c);
    int differing = 0;
    constexpr int kSamples = 100;
    for (int i = 0; i < kSamples; ++i) {
      const TruePose truth = PoseAt(i);
      const NavSample sa = a.Measure(truth);
      const NavSample sb = b.Measure(truth);
      if (sa.x_m != sb.x_m && sa.y_m != sb.y_m && sa.heading_deg != sb.heading_deg) ++differing;
    }
    EXPECT_EQ(differing, kSamples) << VehicleKindName(k);
  }
}

}  // namespace
}  // namespace fls::sim
