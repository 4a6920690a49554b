// The bounds of fls/common/limits.h on sonar frames and mosaic cells, checked against what the
// projector really allocates.
#include "fls/common/limits.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "fls/subsea/projector.h"

namespace fls {
namespace {

SonarFrame Frame(int beams, int samples, double resolution_m, double fov_deg,
                 double range_start_m = 0.0) {
  SonarFrame f;
  f.ping_id = 7;
  f.image = cv::Mat(samples, beams, CV_8UC1, cv::Scalar(100));
  for (int b = 0; b < beams; ++b) {
    f.bearings_deg.push_back(-fov_deg / 2 + fov_deg * b / std::max(1, beams - 1));
  }
  f.range_start_m = range_start_m;
  f.range_resolution_m = resolution_m;
  return f;
}

TEST(Limits, AnOrdinaryFrameIsWithinEveryBound) {
  EXPECT_TRUE(limits::CheckFrame(Frame(256, 703, 0.0716, 130)).ok());
}

TEST(Limits, RefusesEachSizeOutOfBoundsNamingTheFieldAndTheBound) {
  struct Case {
    SonarFrame frame;
    std::string names;
  };
  SonarFrame far_start = Frame(2, 100, 0.1, 20, 1e7);
  SonarFrame nan_bearing = Frame(4, 10, 0.1, 20);
  nan_bearing.bearings_deg[2] = NAN;
  SonarFrame too_wide = Frame(4, 10, 0.1, 200);
  SonarFrame no_sound = Frame(4, 10, 0.1, 20);
  no_sound.sound_speed_mps = 0;
  const Case cases[] = {
      {Frame(limits::kMaxBeams + 1, 10, 0.1, 90), "beams"},
      {Frame(2, limits::kMaxSamples + 1, 0.01, 20), "range samples"},
      {Frame(2, 100, 1000.0, 20), "range_resolution_m 1000"},
      {Frame(2, 100, 0.0, 20), "range_resolution_m 0"},
      {far_start, "range_start_m 1e+07"},
      {Frame(2, 16000, 0.1, 20), "the far range 1600 m"},
      {nan_bearing, "bearing is not a finite number"},
      {too_wide, "field of view"},
      {no_sound, "sound_speed_mps 0"},
  };
  for (const Case& c : cases) {
    const Status s = limits::CheckFrame(c.frame);
    ASSERT_FALSE(s.ok()) << c.names;
    EXPECT_NE(s.message().find(c.names), std::string::npos) << s.message();
    EXPECT_NE(s.message().find("ping 7"), std::string::npos) << s.message();
  }
}

// The bound must hold what the projector allocates, at any heading, or it bounds nothing; and
// it must not be much more than the largest, or it refuses cells that would do.
TEST(Limits, TheFanBoxBoundsTheProjectedRasterAtAnyHeadingAndIsWithinTwiceTheLargest) {
  for (double fov : {20.0, 90.0, 130.0, 170.0}) {
    for (double start : {0.0, 5.0}) {
      const SonarFrame f = Frame(128, 500, 0.1, fov, start);
      const double cell = 0.2;
      const double bound = limits::FanBoxCells(f, cell);
      double largest = 0;
      for (double heading = 0; heading < 360; heading += 7.5) {
        const subsea::GridRaster r =
            subsea::ProjectFrame(f, {.easting_m = 1000.3, .northing_m = -20.7,
                                     .heading_deg = heading, .height_m = 0},
                                 cell, {});
        ASSERT_FALSE(r.values.empty());
        const double cells = static_cast<double>(r.values.total());
        EXPECT_GE(bound, cells) << fov << " deg from " << start << " m, heading " << heading;
        largest = std::max(largest, cells);
      }
      EXPECT_LE(bound, 2.0 * largest) << fov << " deg from " << start << " m";
    }
  }
}

TEST(Limits, RefusesACellFinerThanAQuarterOfTheRangeResolutionAndSaysWhatWouldDo) {
  const SonarFrame f = Frame(256, 703, 0.0716, 130);
  const Status s = limits::CheckCellForFrame(0.0001, f, 1.0, "--cell-m");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("--cell-m 0.0001 m"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("use at least 0.0179 m"), std::string::npos) << s.message();
  EXPECT_TRUE(limits::CheckCellForFrame(0.0179, f, 1.0, "--cell-m").ok());
  EXPECT_TRUE(limits::CheckCellForFrame(2 * 0.0716, f, 1.0, "--cell-m").ok());
}

TEST(Limits, RefusesACellThatWouldPutMoreThanTheBoundOfCellsInOnePing) {
  // 2 cm resolution to 300 m: a quarter of the resolution is 5 mm, but one ping's fan is then
  // billions of cells.
  const SonarFrame f = Frame(512, 15000, 0.02, 130);
  const Status s = limits::CheckCellForFrame(0.005, f, 0.0, "mosaic.cell_m");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("more than the bound"), std::string::npos) << s.message();
  // The cell it suggests is within the bound, and just so.
  const double suggested =
      0.005 * std::sqrt(limits::FanBoxCells(f, 0.005) / limits::kMaxCellsPerPing);
  EXPECT_TRUE(limits::CheckCellForFrame(suggested * 1.01, f, 0.0, "mosaic.cell_m").ok());
  EXPECT_FALSE(limits::CheckCellForFrame(suggested * 0.95, f, 0.0, "mosaic.cell_m").ok());
}

TEST(Limits, RefusesCellsOutsideTheAbsoluteRange) {
  const SonarFrame f = Frame(16, 100, 0.1, 30);
  EXPECT_FALSE(limits::CheckCellForFrame(0, f, 0, "c").ok());
  EXPECT_FALSE(limits::CheckCellForFrame(-1, f, 0, "c").ok());
  EXPECT_FALSE(limits::CheckCellForFrame(NAN, f, 0, "c").ok());
  EXPECT_FALSE(limits::CheckCellForFrame(100, f, 0, "c").ok());
  EXPECT_TRUE(limits::CheckCellForFrame(0.2, f, 0, "c").ok());
}

}  // namespace
}  // namespace fls
