#include "fls/topside/global_mosaic.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <random>

#include "fls/common/image_codec.h"
#include "fls/testing/test_support.h"

namespace fls::topside {
namespace {

constexpr double kCellM = 0.2;

wire::PartialMosaic Partial(uint64_t id, int64_t col0, int64_t row0, int w, int h, uint8_t value,
                            double cell_m = kCellM) {
  return test::ConstantPartial(id, col0, row0, w, h, value, cell_m);
}

cv::Mat Rendered(const GlobalMosaic& g) {
  cv::Mat v, a;
  g.mosaic()->Render(g.mosaic()->Bounds(), &v, &a);
  return v;
}

TEST(GlobalMosaic, PlacesPartialsByGeoreferenceInAnyOrder) {
  const std::vector<wire::PartialMosaic> parts = {Partial(1, 3700000, -23800000, 30, 20, 100),
                                                  Partial(2, 3700020, -23799990, 30, 20, 200),
                                                  Partial(3, 3700040, -23800000, 10, 10, 50)};
  cv::Mat reference;
  std::vector<int> order = {0, 1, 2};
  std::mt19937 rng(1);
  for (int trial = 0; trial < 6; ++trial) {
    std::shuffle(order.begin(), order.end(), rng);
    GlobalMosaic g(0);
    for (int i : order) {
      auto r = g.Add(parts[i]);
      ASSERT_OK(r);
    }
    const cv::Mat v = Rendered(g);
    EXPECT_EQ(g.mosaic()->Bounds().col0, 3700000);
    EXPECT_EQ(g.mosaic()->Bounds().width(), 50);
    EXPECT_EQ(v.at<uint8_t>(0, 0), 100);
    EXPECT_EQ(v.at<uint8_t>(15, 25), 150);  // Overlap of 1 and 2: the mean.
    if (reference.empty()) {
      reference = v;
    } else {
      EXPECT_EQ(cv::norm(reference, v, cv::NORM_INF), 0.0) << "order changed the mosaic";
    }
  }
}

TEST(GlobalMosaic, DuplicatesChangeNothing) {
  GlobalMosaic g(0);
  const auto p = Partial(1, 0, 0, 10, 10, 80);
  ASSERT_OK(g.Add(p));
  const cv::Mat before = Rendered(g);
  auto again = g.Add(p);
  ASSERT_OK(again);
  EXPECT_EQ(again.value(), GlobalMosaic::AddResult::kDuplicate);
  EXPECT_EQ(cv::norm(before, Rendered(g), cv::NORM_INF), 0.0);
  EXPECT_EQ(g.partials(), 1u);
}

TEST(GlobalMosaic, ResamplesACoarserPartialOntoTheGlobalGrid) {
  GlobalMosaic g(0);
  ASSERT_OK(g.Add(Partial(1, 1000, 1000, 20, 20, 60)));               // 0.2 m cells.
  ASSERT_OK(g.Add(Partial(2, 250, 250, 5, 5, 160, /*cell_m=*/0.8)));  // The same 4 m square.
  const CellBox b = g.mosaic()->Bounds();
  EXPECT_EQ(b.col0, 1000);
  EXPECT_EQ(b.width(), 20);
  const cv::Mat v = Rendered(g);
  EXPECT_NEAR(v.at<uint8_t>(10, 10), 110, 1);  // Interior: (60 + 160) / 2.
}

TEST(GlobalMosaic, ADetailMosaicOverlaysTheCoarseCellsItCoversInAnyOrder) {
  // Coarse 100 over 40 x 40 cells; a detail of 200 at half the cell (0.1 m) over a 2 m square
  // inside it (10 x 10 coarse cells at 1005..1015); and a later coarse partial of 50 over all.
  auto detail = Partial(2, 2010, 2010, 20, 20, 200, /*cell_m=*/0.1);
  detail.set_detail(true);
  const std::vector<wire::PartialMosaic> parts = {Partial(1, 1000, 1000, 40, 40, 100), detail,
                                                  Partial(3, 1000, 1000, 40, 40, 50)};
  for (const std::vector<int>& order : std::vector<std::vector<int>>{{0, 1, 2}, {1, 2, 0}}) {
    GlobalMosaic g(0);
    for (int i : order) ASSERT_OK(g.Add(parts[i]));
    const CellBox b = g.Bounds();
    ASSERT_EQ(b.col0, 1000);
    ASSERT_EQ(b.width(), 40);
    cv::Mat v, a;
    g.Render(b, &v, &a);
    EXPECT_EQ(v.at<uint8_t>(10, 10), 200) << "the detail alone, not averaged with the coarse";
    EXPECT_EQ(v.at<uint8_t>(6, 6), 200);
    EXPECT_EQ(v.at<uint8_t>(0, 0), 75) << "coarse cells outside the detail: the mean";
    EXPECT_EQ(v.at<uint8_t>(20, 20), 75);
    EXPECT_EQ(cv::countNonZero(a), 40 * 40);
    EXPECT_EQ(g.version(), 3u);
  }
}

TEST(GlobalMosaic, RefusesABrokenPartialAndKeepsWhatItHas) {
  GlobalMosaic g(0);
  ASSERT_OK(g.Add(Partial(1, 0, 0, 10, 10, 80)));
  auto bad = Partial(2, 0, 0, 10, 10, 200);
  bad.set_image("garbage");
  EXPECT_FALSE(g.Add(bad).ok());
  EXPECT_EQ(Rendered(g).at<uint8_t>(5, 5), 80);
  auto other_zone = Partial(3, 0, 0, 10, 10, 200);
  other_zone.mutable_georef()->set_utm_zone(32);
  auto r = g.Add(other_zone);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("zone"), std::string::npos);
}

// A station with a memory budget: the tiles beyond it wait on disk, and what is drawn is what a
// mosaic without a budget draws, cell for cell.
TEST(GlobalMosaic, OverItsMemoryBudgetSpillsTilesAndDrawsTheSame) {
  GlobalMosaic kept(0.0, 64), spilling(0.0, 64);
  ASSERT_OK(spilling.EnableSpill(test::TempDir("global_spill"), 64 * 64 * 8 * 2));  // 2 tiles.
  for (uint64_t i = 0; i < 12; ++i) {
    const auto p = Partial(i + 1, 3700000 + 40 * static_cast<int64_t>(i % 4),
                           -23800000 + 50 * static_cast<int64_t>(i / 4), 90, 70,
                           static_cast<uint8_t>(20 * i + 10));
    ASSERT_OK(kept.Add(p));
    ASSERT_OK(spilling.Add(p));
  }
  ASSERT_GE(kept.mosaic()->tile_count(), 9u);
  EXPECT_EQ(spilling.spilled_tiles(), kept.mosaic()->tile_count() - 2);  // All but the budget's.
  EXPECT_EQ(kept.spilled_tiles(), 0u);
  EXPECT_LE(spilling.memory_bytes(), 3u * 64 * 64 * 8);  // The budget and a tile being used.
  EXPECT_GT(kept.memory_bytes(), 10u * 64 * 64 * 8);
  cv::Mat v1, a1, v2, a2;
  kept.Render(kept.Bounds(), &v1, &a1);
  spilling.Render(spilling.Bounds(), &v2, &a2);
  ASSERT_EQ(v1.size(), v2.size());
  EXPECT_EQ(cv::countNonZero(v1 != v2), 0);
  EXPECT_EQ(cv::countNonZero(a1 != a2), 0);
  EXPECT_GT(cv::countNonZero(a1), 90 * 70);
}

TEST(GlobalMosaic, ASpillDirectoryThatCannotBeMadeIsAnError) {
  GlobalMosaic g(0.0, 64);
  const std::string file = test::TempDir("global_spill_file") + "/file";
  std::ofstream(file) << "x";
  EXPECT_FALSE(g.EnableSpill(file + "/spill", 1024).ok());
}

}  // namespace
}  // namespace fls::topside
