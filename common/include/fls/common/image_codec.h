// Codecs for what crosses the link: 8-bit grey images through OpenCV (JPEG, PNG), coverage
// masks as bits with zstd. Decoders treat their input as untrusted and check every size.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

#include "fls/common/status.h"

namespace fls {

enum class GreyCodec { kJpeg, kPng };

// Encodes a CV_8UC1 image. `quality` is JPEG quality 1..100 (ignored for PNG).
Result<std::vector<uint8_t>> EncodeGrey(const cv::Mat& image, GreyCodec codec, int quality);

// The width and height a JPEG or PNG stream declares in its header, read without decoding;
// an error if the bytes are neither or the header is cut short.
Result<cv::Size> PeekImageSize(std::span<const uint8_t> bytes);

// Decodes a grey image and checks it is `width` x `height`. The size is checked from the
// header first, so a hostile stream cannot make the decoder allocate a huge image.
Result<cv::Mat> DecodeGrey(std::span<const uint8_t> bytes, int width, int height);

// A CV_8UC1 mask (non-zero = data) as one bit per cell, row-major, LSB first, each row padded
// to whole bytes, then zstd-compressed.
Result<std::vector<uint8_t>> EncodeMaskBits(const cv::Mat& mask);

// The inverse: a CV_8UC1 mask of 0 and 255, `width` x `height`, or an error naming the sizes.
Result<cv::Mat> DecodeMaskBits(std::span<const uint8_t> bytes, int width, int height);

// zstd, level 1..19; decompression refuses to produce more than `max_bytes`.
Result<std::vector<uint8_t>> ZstdCompress(std::span<const uint8_t> bytes, int level = 3);
Result<std::vector<uint8_t>> ZstdDecompress(std::span<const uint8_t> bytes, size_t max_bytes);

// Peak signal-to-noise ratio (dB) of `test` against `reference` (CV_8UC1, same size), over
// the cells where `mask` is non-zero (all cells if empty). +inf when identical.
double PsnrDb(const cv::Mat& reference, const cv::Mat& test, const cv::Mat& mask = cv::Mat());

}  // namespace fls
