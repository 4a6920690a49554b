#include "fls/subsea/projector.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace fls::subsea {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

// A frame with unevenly spaced bearings (denser at the centre, like real FLS heads).
SonarFrame UnevenFrame(int beams, int samples, double range_m, int depth = CV_8UC1) {
  SonarFrame f;
  f.image = cv::Mat::zeros(samples, beams, depth);
  for (int b = 0; b < beams; ++b) {
    const double u = -1.0 + 2.0 * b / (beams - 1);
    f.bearings_deg.push_back(60.0 * std::sin(u * std::numbers::pi / 2));  // asin-like spacing.
  }
  f.range_start_m = 0.0;
  f.range_resolution_m = range_m / samples;
  return f;
}

TEST(Projector, PutsABrightSampleWhereTheGeometrySays) {
  constexpr double kCellM = 0.1;
  constexpr double kToleranceM = 0.1;  // One cell.
  SonarFrame f = UnevenFrame(128, 400, 20.0);
  const int beam = 97, sample = 300;
  f.image.at<uint8_t>(sample, beam) = 255;
  const SonarPose2d pose{500123.4, 4770001.7, 30.0};
  const GridRaster g = ProjectFrame(f, pose, kCellM, {});
  ASSERT_FALSE(g.values.empty());
  // Weighted centroid of the projected spot.
  double sw = 0, se = 0, sn = 0;
  for (int y = 0; y < g.values.rows; ++y) {
    for (int x = 0; x < g.values.cols; ++x) {
      const double w = g.values.at<uint8_t>(y, x);
      sw += w;
      se += w * ((g.col0 + x + 0.5) * kCellM);
      sn += w * (-(g.row0 + y + 0.5) * kCellM);
    }
  }
  ASSERT_GT(sw, 0);
  const double r = (sample + 0.5) * f.range_resolution_m;
  const double a = (pose.heading_deg + f.bearings_deg[beam]) * kDegToRad;
  EXPECT_NEAR(se / sw, pose.easting_m + r * std::sin(a), kToleranceM);
  EXPECT_NEAR(sn / sw, pose.northing_m + r * std::cos(a), kToleranceM);
}

TEST(Projector, CoversTheFanAreaWithinItsCuts) {
  constexpr double kCellM = 0.05;
  SonarFrame f = UnevenFrame(64, 200, 10.0);
  const FanCut cut{2.0, 5.0};
  const GridRaster g = ProjectFrame(f, {0, 0, 123.0}, kCellM, cut);
  const double span = (120.0 - 2 * cut.edge_deg) * kDegToRad;
  const double area = span / 2 * (10.0 * 10.0 - 2.0 * 2.0);
  const double covered = cv::countNonZero(g.mask) * kCellM * kCellM;
  EXPECT_NEAR(covered, area, 0.02 * area);  // 2 % for the cells on the fan's border.
}

TEST(Projector, ScalesSixteenBitImagesToEightBits) {
  SonarFrame f = UnevenFrame(32, 50, 5.0, CV_16UC1);
  f.image.setTo(cv::Scalar(256 * 100));
  const GridRaster g = ProjectFrame(f, {0, 0, 0}, 0.1, {});
  double maxv = 0;
  cv::minMaxLoc(g.values, nullptr, &maxv, nullptr, nullptr, g.mask);
  EXPECT_EQ(maxv, 100);
}

TEST(Projector, NothingLeftAfterTheCutGivesAnEmptyRaster) {
  SonarFrame f = UnevenFrame(32, 50, 5.0);
  EXPECT_TRUE(ProjectFrame(f, {0, 0, 0}, 0.1, {6.0, 0}).values.empty());
  f.bearings_deg.pop_back();  // A table that does not match the image is refused.
  EXPECT_TRUE(ProjectFrame(f, {0, 0, 0}, 0.1, {}).values.empty());
}

TEST(Projector, LeverArmAndPanMoveTheSonar) {
  SonarMount m;
  m.lever_x_m = 2.0;  // Forward.
  m.lever_y_m = 1.0;  // Starboard.
  m.pan_deg = 10.0;
  const SonarPose2d p = SonarPoseFromVehicle(100.0, 200.0, 90.0, m);  // Heading east.
  EXPECT_NEAR(p.easting_m, 102.0, 1e-9);
  EXPECT_NEAR(p.northing_m, 199.0, 1e-9);  // Starboard of an east-going vehicle is south.
  EXPECT_NEAR(p.heading_deg, 100.0, 1e-9);
}

}  // namespace
}  // namespace fls::subsea
