#include "fls/common/image_codec.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>

#include "fls/testing/test_support.h"

namespace fls {
namespace {

cv::Mat Texture(int w, int h) {
  cv::Mat m(h, w, CV_8UC1);
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      m.at<uint8_t>(r, c) = static_cast<uint8_t>(120 + 60 * std::sin(r * 0.2) * std::cos(c * 0.13));
    }
  }
  return m;
}

TEST(ImageCodec, JpegAtQuality85KeepsASmoothMosaicAbove35Db) {
  const cv::Mat image = Texture(200, 120);
  auto bytes = EncodeGrey(image, GreyCodec::kJpeg, 85);
  ASSERT_OK(bytes);
  auto back = DecodeGrey(bytes.value(), 200, 120);
  ASSERT_OK(back);
  EXPECT_GT(PsnrDb(image, back.value()), 35.0);
  EXPECT_LT(bytes->size(), image.total() / 4);  // Much smaller than the raw cells.
}

TEST(ImageCodec, PngIsLossless) {
  const cv::Mat image = Texture(64, 64);
  auto bytes = EncodeGrey(image, GreyCodec::kPng, 0);
  ASSERT_OK(bytes);
  auto back = DecodeGrey(bytes.value(), 64, 64);
  ASSERT_OK(back);
  EXPECT_EQ(cv::norm(image, back.value(), cv::NORM_INF), 0.0);
}

TEST(ImageCodec, RefusesImageOfTheWrongSize) {
  auto bytes = EncodeGrey(Texture(10, 10), GreyCodec::kPng, 0);
  ASSERT_OK(bytes);
  auto back = DecodeGrey(bytes.value(), 11, 10);
  ASSERT_FALSE(back.ok());
  EXPECT_NE(back.status().message().find("10x10"), std::string::npos) << back.status().message();
  EXPECT_NE(back.status().message().find("11x10"), std::string::npos) << back.status().message();
}

TEST(ImageCodec, PeeksTheDeclaredSizeOfJpegAndPng) {
  for (const GreyCodec codec : {GreyCodec::kJpeg, GreyCodec::kPng}) {
    auto bytes = EncodeGrey(Texture(123, 45), codec, 80);
    ASSERT_OK(bytes);
    auto size = PeekImageSize(bytes.value());
    ASSERT_OK(size);
    EXPECT_EQ(size->width, 123);
    EXPECT_EQ(size->height, 45);
  }
}

TEST(ImageCodec, RefusesAStreamDeclaringAHugeImageBeforeDecodingIt) {
  auto bytes = EncodeGrey(Texture(16, 16), GreyCodec::kJpeg, 80);
  ASSERT_OK(bytes);
  std::vector<uint8_t> b = bytes.value();
  // Rewrite the start-of-frame to declare 60000 x 60000 (3.6 GB if decoded).
  for (size_t i = 2; i + 9 < b.size(); ++i) {
    if (b[i] == 0xFF && b[i + 1] == 0xC0) {
      b[i + 5] = b[i + 7] = 0xEA;
      b[i + 6] = b[i + 8] = 0x60;
      break;
    }
  }
  auto r = DecodeGrey(b, 16, 16);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("60000x60000"), std::string::npos) << r.status().message();
}

TEST(ImageCodec, RefusesGarbageAsAnImage) {
  const std::vector<uint8_t> junk(300, 0xAB);
  EXPECT_FALSE(DecodeGrey(junk, 10, 10).ok());
  EXPECT_FALSE(DecodeGrey({}, 10, 10).ok());
}

TEST(ImageCodec, RefusesJpegQualityOutsideRange) {
  EXPECT_FALSE(EncodeGrey(Texture(8, 8), GreyCodec::kJpeg, 0).ok());
  EXPECT_FALSE(EncodeGrey(Texture(8, 8), GreyCodec::kJpeg, 101).ok());
}

TEST(MaskBits, RoundTripsAnyShape) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    const int w = 1 + rng() % 77, h = 1 + rng() % 31;
    cv::Mat mask(h, w, CV_8UC1);
    for (int r = 0; r < h; ++r) {
      for (int c = 0; c < w; ++c) mask.at<uint8_t>(r, c) = (rng() % 3 == 0) ? 255 : 0;
    }
    auto bits = EncodeMaskBits(mask);
    ASSERT_OK(bits);
    auto back = DecodeMaskBits(bits.value(), w, h);
    ASSERT_OK(back);
    EXPECT_EQ(cv::norm(mask, back.value(), cv::NORM_INF), 0.0);
  }
}

TEST(MaskBits, FanShapedMaskCompressesWell) {
  cv::Mat mask = cv::Mat::zeros(400, 600, CV_8UC1);
  cv::ellipse(mask, {300, 400}, {380, 380}, 0, -155, -25, cv::Scalar(255), cv::FILLED);
  auto bits = EncodeMaskBits(mask);
  ASSERT_OK(bits);
  EXPECT_LT(bits->size(), 400u * 600u / 8u / 10u);  // Under a tenth of the plain bit map.
}

TEST(MaskBits, RefusesAMaskOfTheWrongSizeAndZstdBombs) {
  auto bits = EncodeMaskBits(cv::Mat(10, 10, CV_8UC1, cv::Scalar(255)));
  ASSERT_OK(bits);
  EXPECT_FALSE(DecodeMaskBits(bits.value(), 20, 10).ok());
  // A frame that expands to far more than the mask needs is refused before allocating.
  auto big = ZstdCompress(std::vector<uint8_t>(10'000'000, 0));
  ASSERT_OK(big);
  auto r = DecodeMaskBits(big.value(), 8, 8);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("limit"), std::string::npos) << r.status().message();
  EXPECT_FALSE(DecodeMaskBits(std::vector<uint8_t>(40, 1), 8, 8).ok());
}

}  // namespace
}  // namespace fls
