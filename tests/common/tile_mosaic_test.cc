#include "fls/common/tile_mosaic.h"

#include <gtest/gtest.h>

#include "fls/common/mosaic_export.h"

namespace fls {
namespace {

TEST(TileMosaic, AveragesOverlappingRastersByCount) {
  TileMosaic m(0.5, 16);
  m.AddRaster(0, 0, cv::Mat(4, 4, CV_8UC1, cv::Scalar(100)), cv::Mat());
  m.AddRaster(2, 2, cv::Mat(4, 4, CV_8UC1, cv::Scalar(200)), cv::Mat());
  m.AddRaster(2, 2, cv::Mat(1, 1, CV_8UC1, cv::Scalar(30)), cv::Mat());
  cv::Mat v, a;
  m.Render({0, 0, 6, 6}, &v, &a);
  EXPECT_EQ(v.at<uint8_t>(0, 0), 100);
  EXPECT_EQ(v.at<uint8_t>(3, 3), 150);  // (100 + 200) / 2
  EXPECT_EQ(v.at<uint8_t>(2, 2), 110);  // (100 + 200 + 30) / 3
  EXPECT_EQ(v.at<uint8_t>(5, 5), 200);
  EXPECT_EQ(a.at<uint8_t>(0, 5), 0);  // Nothing fell there.
  EXPECT_EQ(v.at<uint8_t>(0, 5), 0);
  EXPECT_EQ(a.at<uint8_t>(5, 5), 255);
}

TEST(TileMosaic, MaskedCellsAreLeftAlone) {
  TileMosaic m(1.0, 8);
  cv::Mat values(2, 2, CV_8UC1, cv::Scalar(90));
  cv::Mat mask = cv::Mat::zeros(2, 2, CV_8UC1);
  mask.at<uint8_t>(1, 1) = 255;
  m.AddRaster(10, 10, values, mask);
  const CellBox b = m.Bounds();
  EXPECT_EQ(b.col0, 11);
  EXPECT_EQ(b.row0, 11);
  EXPECT_EQ(b.width(), 1);
  EXPECT_EQ(b.height(), 1);
}

TEST(TileMosaic, SpansTilesAtNegativeCoordinatesWithoutSeams) {
  TileMosaic m(0.1, 16);
  cv::Mat values(40, 40, CV_8UC1);
  for (int r = 0; r < 40; ++r) {
    for (int c = 0; c < 40; ++c) values.at<uint8_t>(r, c) = static_cast<uint8_t>(r * 3 + c);
  }
  m.AddRaster(-20, -23, values, cv::Mat());
  // Columns -20..19 and rows -23..16 touch tiles -2..1 of 16 cells each way: 4 x 4.
  EXPECT_EQ(m.tile_count(), 16u);
  cv::Mat v, a;
  m.Render({-20, -23, 20, 17}, &v, &a);
  EXPECT_EQ(cv::norm(v, values, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::countNonZero(a), 1600);
}

TEST(TileMosaic, MapsEastingAndNorthingToCellsNorthUp) {
  TileMosaic m(0.5, 16);
  EXPECT_EQ(m.ColOf(10.2), 20);
  EXPECT_EQ(m.ColOf(-0.1), -1);
  EXPECT_EQ(m.RowOf(10.2), -21);  // Rows grow southward.
  EXPECT_DOUBLE_EQ(m.NorthingOf(-21), 10.5);
  EXPECT_DOUBLE_EQ(m.EastingOf(20), 10.0);
}

TEST(TileMosaic, BlendsByTheChosenRule) {
  const cv::Mat one(1, 1, CV_8UC1, cv::Scalar(100)), two(1, 1, CV_8UC1, cv::Scalar(200)),
      three(1, 1, CV_8UC1, cv::Scalar(40));
  const std::pair<Blend, int> expected[] = {{Blend::kMean, 113},      // (100 + 200 + 40) / 3
                                            {Blend::kAverage, 95},    // ((100 + 200) / 2 + 40) / 2
                                            {Blend::kNewOnly, 100}};  // The first stays.
  for (const auto& [blend, value] : expected) {
    TileMosaic m(1.0, 8, blend);
    for (const cv::Mat* v : {&one, &two, &three}) m.AddRaster(3, 3, *v, cv::Mat());
    cv::Mat out, alpha;
    m.Render({3, 3, 4, 4}, &out, &alpha);
    EXPECT_EQ(out.at<uint8_t>(0, 0), value) << static_cast<int>(blend);
  }
  Blend b;
  EXPECT_TRUE(ParseBlend("new_only", &b));
  EXPECT_EQ(b, Blend::kNewOnly);
  EXPECT_FALSE(ParseBlend("median", &b));
}

TEST(TileMosaic, ClearForgetsEverything) {
  TileMosaic m(1.0, 8);
  m.AddRaster(0, 0, cv::Mat(3, 3, CV_8UC1, cv::Scalar(1)), cv::Mat());
  m.Clear();
  EXPECT_TRUE(m.Bounds().empty());
  EXPECT_EQ(m.tile_count(), 0u);
}

TEST(TileMosaic, ACappedMosaicDropsTheCellsOfNewTilesBeyondTheCapAndCountsThem) {
  TileMosaic m(1.0, 16);
  m.set_max_tiles(2);
  // 64 x 16 cells: four tiles side by side; only the first two are made.
  m.AddRaster(0, 0, cv::Mat(16, 64, CV_8UC1, cv::Scalar(90)), cv::Mat());
  EXPECT_EQ(m.tile_count(), 2u);
  EXPECT_EQ(m.tiles_refused(), 2u);
  EXPECT_EQ(m.Bounds().col1, 32);  // The bounds hold what was kept, not what was offered.
  // The tiles it has still take data.
  m.AddRaster(0, 0, cv::Mat(16, 16, CV_8UC1, cv::Scalar(110)), cv::Mat());
  cv::Mat v, a;
  m.Render({0, 0, 64, 16}, &v, &a);
  EXPECT_EQ(v.at<uint8_t>(0, 0), 100);
  EXPECT_EQ(a.at<uint8_t>(0, 40), 0);
  EXPECT_EQ(m.tiles_refused(), 2u);
}

TEST(MosaicExport, TheExportFactorIsTheSmallestThatFitsTheBound) {
  EXPECT_EQ(ExportFactor({0, 0, 100, 100}, 10000), 1);
  EXPECT_EQ(ExportFactor({0, 0, 101, 100}, 10000), 2);
  EXPECT_EQ(ExportFactor({0, 0, 1000000, 1000000}, 64000000), 125);
  const int f = ExportFactor({-7, 3, 99991, 45678}, 1000000);
  EXPECT_LE(static_cast<double>(CeilDiv(99998, f)) * CeilDiv(45675, f), 1e6);
  EXPECT_GT(static_cast<double>(CeilDiv(99998, f - 1)) * CeilDiv(45675, f - 1), 1e6);
}

TEST(MosaicExport, ADecimatedRenderIsTheMeanOfTheCoveredCellsOfEachBlock) {
  TileMosaic m(0.5, 16);
  cv::Mat values(7, 10, CV_8UC1), mask(7, 10, CV_8UC1, cv::Scalar(255));
  for (int y = 0; y < values.rows; ++y) {
    for (int x = 0; x < values.cols; ++x)
      values.at<uint8_t>(y, x) = static_cast<uint8_t>(10 * x + y);
  }
  mask.at<uint8_t>(0, 1) = 0;  // An uncovered cell does not pull its block's mean down.
  m.AddRaster(-3, 5, values, mask);
  const CellBox box = m.Bounds();
  cv::Mat v, a;
  RenderDecimated(
      box, 3, [&](const CellBox& b, cv::Mat* bv, cv::Mat* ba) { m.Render(b, bv, ba); }, &v, &a);
  ASSERT_EQ(v.cols, 4);  // ceil(10 / 3)
  ASSERT_EQ(v.rows, 3);  // ceil(7 / 3)
  for (int by = 0; by < v.rows; ++by) {
    for (int bx = 0; bx < v.cols; ++bx) {
      double sum = 0;
      int n = 0;
      for (int y = by * 3; y < std::min(7, by * 3 + 3); ++y) {
        for (int x = bx * 3; x < std::min(10, bx * 3 + 3); ++x) {
          if (!mask.at<uint8_t>(y, x)) continue;
          sum += values.at<uint8_t>(y, x);
          ++n;
        }
      }
      EXPECT_EQ(a.at<uint8_t>(by, bx), 255);
      EXPECT_NEAR(v.at<uint8_t>(by, bx), sum / n, 0.5 + 1e-6) << bx << ", " << by;
    }
  }
  // Factor 1 is the plain render.
  cv::Mat v1, a1, v0, a0;
  RenderDecimated(
      box, 1, [&](const CellBox& b, cv::Mat* bv, cv::Mat* ba) { m.Render(b, bv, ba); }, &v1, &a1);
  m.Render(box, &v0, &a0);
  EXPECT_EQ(cv::norm(v1, v0, cv::NORM_INF), 0);
}

}  // namespace
}  // namespace fls
