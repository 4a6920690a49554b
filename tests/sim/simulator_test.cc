#include "fls/sim/simulator.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "fls/sim/sonar_renderer.h"
#include "fls/testing/test_support.h"

namespace fls::sim {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr double kShadowTolerance = 0.10;  // The 10 %.

config::SimulatorConfig Small(uint64_t seed = 1) {
  config::SimulatorConfig c;
  c.set_frames(6);
  c.set_seed(seed);
  c.set_beams(128);
  c.set_samples(256);
  c.set_lane_length_m(40);
  return c;
}

std::unique_ptr<Simulator> Make(const config::SimulatorConfig& c) {
  auto s = Simulator::Create(c, {43.095, 5.93});
  EXPECT_TRUE(s.ok()) << s.status().message();
  return s.ok() ? std::move(s.value()) : nullptr;
}

// Mean of `image` column `beam` over samples [s0, s1).
double ColumnMean(const cv::Mat& image, int beam, int s0, int s1) {
  double sum = 0;
  for (int s = s0; s < s1; ++s) sum += image.at<uint8_t>(s, beam);
  return sum / std::max(1, s1 - s0);
}

TEST(Simulator, SameConfigGivesIdenticalFramesAndAnotherSeedDiffers) {
  auto a = Make(Small(7)), b = Make(Small(7)), c = Make(Small(8));
  for (int i = 0; i < 6; ++i) {
    auto fa = a->Next(), fb = b->Next(), fc = c->Next();
    ASSERT_TRUE(fa && fb && fc);
    EXPECT_EQ(cv::norm(fa->image, fb->image, cv::NORM_INF), 0.0) << "ping " << i;
    EXPECT_EQ(fa->nav->x_m, fb->nav->x_m);
    EXPECT_GT(cv::norm(fa->image, fc->image, cv::NORM_L1), 0.0) << "ping " << i;
  }
  EXPECT_FALSE(a->Next().has_value());
  EXPECT_EQ(a->TruthJson().dump(), b->TruthJson().dump());
}

TEST(Simulator, FramesCarryTheModelsGeometryAndTheSettings) {
  config::SimulatorConfig c = Small();
  c.set_sonar("oculus-m750d");
  auto s = Make(c);
  auto f = s->Next();
  ASSERT_TRUE(f);
  ASSERT_EQ(f->bearings_deg.size(), 128u);
  EXPECT_NEAR(f->bearings_deg.front(), -65.0, 1e-9);
  EXPECT_NEAR(f->bearings_deg.back(), 65.0, 1e-9);
  // Oculus bearings are denser at the centre than at the edges.
  const double centre = f->bearings_deg[65] - f->bearings_deg[64];
  const double edge = f->bearings_deg[1] - f->bearings_deg[0];
  EXPECT_LT(centre, 0.8 * edge);
  EXPECT_TRUE(f->nav.has_value());
  EXPECT_NE(f->nav->lat_deg, 0.0);
  ASSERT_OK(s->SetRange(20));
  auto g = s->Next();
  EXPECT_NEAR(g->range_max_m(), 20.0, 1e-9);
  EXPECT_FALSE(s->SetRange(500).ok());
  EXPECT_FALSE(s->SetTilt(-3).ok());
}

TEST(Simulator, TruthHasTheContractsKeys) {
  auto s = Make(Small());
  s->Next();
  const auto t = s->TruthJson();
  ASSERT_TRUE(t.contains("origin"));
  EXPECT_DOUBLE_EQ(t["origin"]["lat"].get<double>(), 43.095);
  ASSERT_EQ(t["targets"].size(), 5u);
  for (const char* key : {"id", "kind", "lat", "lon", "x_m", "y_m", "length_m", "width_m",
                          "height_m", "orientation_deg"}) {
    EXPECT_TRUE(t["targets"][0].contains(key)) << key;
  }
  EXPECT_EQ(t["frames"].size(), 1u);
}

TEST(Simulator, InjectedDgpsJumpShowsInTheMeasuredNavigation) {
  config::SimulatorConfig c = Small();
  c.set_frames(200);
  c.set_dgps_jump_m(6.0);
  auto s = Make(c);
  double max_error_m = 0, max_error_first_third_m = 0;
  int i = 0;
  while (auto f = s->Next()) {
    const auto& truth = s->true_pose();
    const double e = std::hypot(f->nav->x_m - truth.x_m, f->nav->y_m - truth.y_m);
    max_error_m = std::max(max_error_m, e);
    if (i++ < 60) max_error_first_third_m = std::max(max_error_first_third_m, e);
  }
  EXPECT_GT(max_error_m, 4.5);              // The jump (6 m) mid-mission...
  EXPECT_LT(max_error_first_third_m, 2.0);  // ...and only DGPS noise before it.
}

TEST(Simulator, TwoHeadsShowADarkerSeam) {
  config::SimulatorConfig c = Small();
  c.set_beams(256);
  c.set_samples(512);
  c.set_insonification_variability(0);
  auto s = Make(c);
  auto f = s->Next();
  const auto& b = f->bearings_deg;
  const int seam = static_cast<int>(std::lower_bound(b.begin(), b.end(), 0.0) - b.begin());
  const int s0 = f->samples() / 2, s1 = f->samples();
  const double at_seam =
      (ColumnMean(f->image, seam, s0, s1) + ColumnMean(f->image, seam - 1, s0, s1)) / 2;
  const double beside =
      (ColumnMean(f->image, seam - 12, s0, s1) + ColumnMean(f->image, seam + 12, s0, s1)) / 2;
  EXPECT_LT(at_seam, 0.75 * beside);
}

// The renderer alone over a flat seabed, for geometry checks.
class RendererGeometry : public ::testing::Test {
 protected:
  void SetUp() override {
    model_ = SonarModelByName("reson-7128").value();
    seabed_ = SeabedMap::Generate(SeabedType::kFlat, -80, -80, 80, 80, 0.05, 3);
  }
  SonarModel model_;
  SeabedMap seabed_;
};

// The ground-range length of the shadow behind `o` on the beam through its centre, measured in
// the image: from the object's far edge to where the seabed's echo comes back.
double MeasuredShadowM(const cv::Mat& image, const std::vector<double>& bearings,
                       const PingGeometry& g, const SeabedObject& o, double* leave_out) {
  const double bearing = std::atan2(o.x_m - g.x_m, o.y_m - g.y_m) / kDegToRad - g.heading_deg;
  const int beam = static_cast<int>(std::lower_bound(bearings.begin(), bearings.end(), bearing) -
                                    bearings.begin());
  const double a = (g.heading_deg + bearings[beam]) * kDegToRad;
  double enter = 0, leave = 0;
  EXPECT_TRUE(RayFootprint(o, g.x_m, g.y_m, std::sin(a), std::cos(a), &enter, &leave));
  *leave_out = leave;
  const double res = g.range_m / image.rows;
  auto sample_of = [&](double ground) {
    return static_cast<int>(std::sqrt(ground * ground + g.height_m * g.height_m) / res);
  };
  // The seabed's level just before the object, averaged over neighbouring beams.
  double level = 0;
  for (int db = -3; db <= 3; ++db)
    level += ColumnMean(image, beam + db, sample_of(enter - 4), sample_of(enter - 1));
  level /= 7;
  // Walk out from the far edge until a short running mean is back above 40 % of that level.
  const int window = 6;
  for (int s = sample_of(leave) + 1; s + window < image.rows; ++s) {
    double m = 0;
    for (int db = -1; db <= 1; ++db) m += ColumnMean(image, beam + db, s, s + window);
    if (m / 3 > 0.4 * level) {
      const double r = s * res;
      return std::sqrt(r * r - g.height_m * g.height_m) - leave;
    }
  }
  return -1;
}

TEST_F(RendererGeometry, ShadowLengthFollowsTheGeometryWithinTenPercent) {
  SonarRenderer renderer(model_, 256, 2000, 8, 5, {}, 0.0);
  const PingGeometry g{0, 0, 0, 5.0, 50.0, 8.0};
  for (const auto& [kind, height_m, range_m] :
       {std::tuple{ObjectKind::kCylinder, 0.55, 22.0}, std::tuple{ObjectKind::kSphere, 1.0, 28.0},
        std::tuple{ObjectKind::kTruncatedCone, 0.7, 18.0}}) {
    SeabedObject o;
    o.kind = kind;
    o.x_m = 1.0;
    o.y_m = range_m;
    o.height_m = height_m;
    o.length_m = kind == ObjectKind::kCylinder ? 2.0 : 1.0;
    o.width_m = kind == ObjectKind::kCylinder ? 0.55 : 1.0;
    o.orientation_deg = 90;  // Broadside to the sonar.
    cv::Mat image;
    renderer.Render(seabed_, {o}, g, 0, &image);
    double leave = 0;
    const double measured = MeasuredShadowM(image, renderer.bearings_deg(), g, o, &leave);
    const double expected = leave * height_m / (g.height_m - height_m);
    EXPECT_NEAR(measured, expected, kShadowTolerance * expected)
        << ObjectKindName(kind) << " at " << range_m << " m";
  }
}

TEST_F(RendererGeometry, EchosounderBlobsSitAtTheConfiguredBearings) {
  InterferenceConfig in;
  in.echosounder = true;
  in.echosounder_bearings_deg = {-30.0, 12.0};
  in.echosounder_probability = 1.0;
  SonarRenderer renderer(model_, 256, 1000, 8, 5, in, 0.0);
  const auto& b = renderer.bearings_deg();
  for (uint64_t ping = 0; ping < 5; ++ping) {
    cv::Mat image;
    renderer.Render(seabed_, {}, {0, 0, 0, 5.0, 40.0, 8.0}, ping, &image);
    for (int beam = 0; beam < 256; ++beam) {
      // The brightest short run of this beam.
      double best = 0;
      for (int s = 0; s + 9 < image.rows; s += 3)
        best = std::max(best, ColumnMean(image, beam, s, s + 9));
      const double d = std::min(std::abs(b[beam] + 30.0), std::abs(b[beam] - 12.0));
      if (d < 0.6) {
        EXPECT_GT(best, 150) << "no blob at " << b[beam] << " deg, ping " << ping;
      } else if (d > 3.0) {
        EXPECT_LT(best, 150) << "a blob at " << b[beam] << " deg, ping " << ping;
      }
    }
  }
}

TEST_F(RendererGeometry, DvlStreaksAreLongInRangeAtTheirBearings) {
  InterferenceConfig in;
  in.dvl = true;
  in.dvl_bearings_deg = {20.0};
  SonarRenderer renderer(model_, 256, 1000, 8, 5, in, 0.0);
  const auto& b = renderer.bearings_deg();
  const int beam = static_cast<int>(std::lower_bound(b.begin(), b.end(), 20.0) - b.begin());
  cv::Mat with, without;
  renderer.Render(seabed_, {}, {0, 0, 0, 5.0, 40.0, 8.0}, 3, &with);
  SonarRenderer clean(model_, 256, 1000, 8, 5, {}, 0.0);
  clean.Render(seabed_, {}, {0, 0, 0, 5.0, 40.0, 8.0}, 3, &without);
  int raised = 0;
  for (int s = 0; s + 5 < with.rows; s += 5) {
    if (ColumnMean(with, beam, s, s + 5) > ColumnMean(without, beam, s, s + 5) + 30) raised += 5;
  }
  EXPECT_GT(raised, 0.12 * with.rows);  // At least 15 % of the range is a streak.
  EXPECT_EQ(cv::norm(with.col(beam - 20), without.col(beam - 20), cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace fls::sim
