#include "fls/common/partial_codec.h"

#include <gtest/gtest.h>

#include "fls/common/image_codec.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

constexpr double kJpegPsnrFloorDb = 35.0;

TileMosaic SmoothMosaic() {
  TileMosaic m(0.25, 32);
  cv::Mat v(50, 70, CV_8UC1), mask = cv::Mat::zeros(50, 70, CV_8UC1);
  for (int r = 0; r < 50; ++r) {
    for (int c = 0; c < 70; ++c) {
      v.at<uint8_t>(r, c) = static_cast<uint8_t>(80 + r + c);
      if ((r - 25) * (r - 25) + (c - 35) * (c - 35) < 24 * 24) mask.at<uint8_t>(r, c) = 255;
    }
  }
  m.AddRaster(2950000, -17000000, v, mask);  // Somewhere around a UTM easting/northing.
  return m;
}

TEST(PartialCodec, RoundTripsGeoreferenceMaskAndValues) {
  const TileMosaic m = SmoothMosaic();
  wire::PartialMosaic p;
  ASSERT_OK(EncodePartialImage(m, m.Bounds(), {31, true}, 85, 1, &p));
  EXPECT_DOUBLE_EQ(p.georef().cell_m(), 0.25);
  EXPECT_DOUBLE_EQ(p.georef().top_left_easting_m(), m.EastingOf(m.Bounds().col0));
  EXPECT_DOUBLE_EQ(p.georef().top_left_northing_m(), m.NorthingOf(m.Bounds().row0));
  auto r = DecodePartialImage(p, 1'000'000);
  ASSERT_OK(r);
  EXPECT_EQ(r->col0, m.Bounds().col0);
  EXPECT_EQ(r->row0, m.Bounds().row0);
  cv::Mat v, a;
  m.Render(m.Bounds(), &v, &a);
  EXPECT_EQ(cv::norm(a, r->mask, cv::NORM_INF), 0.0);  // The mask is lossless.
  EXPECT_GT(PsnrDb(v, r->values, a), kJpegPsnrFloorDb);
}

TEST(PartialCodec, DownsamplesToACoarserCellOnTheCoarseGrid) {
  const TileMosaic m = SmoothMosaic();
  wire::PartialMosaic p;
  ASSERT_OK(EncodePartialImage(m, m.Bounds(), {31, true}, 90, 4, &p));
  EXPECT_DOUBLE_EQ(p.georef().cell_m(), 1.0);
  auto r = DecodePartialImage(p, 1'000'000);
  ASSERT_OK(r);  // The corner is on the 1 m grid, or decoding would refuse it.
  EXPECT_LE(p.width_cells(), 18u);
}

TEST(PartialCodec, RefusesEachBrokenField) {
  const TileMosaic m = SmoothMosaic();
  wire::PartialMosaic good;
  ASSERT_OK(EncodePartialImage(m, m.Bounds(), {31, true}, 85, 1, &good));
  struct Case {
    const char* name;
    void (*breakit)(wire::PartialMosaic*);
    const char* expect;
  };
  const Case cases[] = {
      {"zone", [](wire::PartialMosaic* p) { p->mutable_georef()->set_utm_zone(61); }, "utm_zone"},
      {"cell", [](wire::PartialMosaic* p) { p->mutable_georef()->set_cell_m(0); }, "cell_m"},
      {"corner",
       [](wire::PartialMosaic* p) {
         p->mutable_georef()->set_top_left_easting_m(p->georef().top_left_easting_m() + 0.1);
       },
       "cell grid"},
      {"nan", [](wire::PartialMosaic* p) { p->mutable_georef()->set_top_left_northing_m(NAN); },
       "plausible"},
      {"size",
       [](wire::PartialMosaic* p) {
         p->set_width_cells(60000);
         p->set_height_cells(60000);
       },
       "limit"},
      {"width", [](wire::PartialMosaic* p) { p->set_width_cells(p->width_cells() + 1); },
       "header says"},
      {"image", [](wire::PartialMosaic* p) { p->set_image("not a jpeg"); }, "neither JPEG nor PNG"},
      {"mask", [](wire::PartialMosaic* p) { p->set_mask("nope"); }, "mask"},
      {"codec", [](wire::PartialMosaic* p) { p->set_codec(static_cast<wire::ImageCodec>(9)); },
       "codec"},
  };
  for (const Case& c : cases) {
    wire::PartialMosaic p = good;
    c.breakit(&p);
    auto r = DecodePartialImage(p, 1'000'000);
    ASSERT_FALSE(r.ok()) << c.name;
    EXPECT_NE(r.status().message().find(c.expect), std::string::npos)
        << c.name << ": " << r.status().message();
  }
}

}  // namespace
}  // namespace fls
