#include "fls/common/image_codec.h"

#include <zstd.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <string>

namespace fls {

Result<std::vector<uint8_t>> EncodeGrey(const cv::Mat& image, GreyCodec codec, int quality) {
  if (image.empty() || image.type() != CV_8UC1) {
    return Status::InvalidArgument("EncodeGrey needs a non-empty 8-bit single-channel image");
  }
  std::vector<uint8_t> out;
  std::vector<int> params;
  const char* ext = ".png";
  if (codec == GreyCodec::kJpeg) {
    if (quality < 1 || quality > 100) {
      return Status::InvalidArgument("JPEG quality " + std::to_string(quality) +
                                     " is outside 1..100");
    }
    ext = ".jpg";
    params = {cv::IMWRITE_JPEG_QUALITY, quality};
  }
  try {
    if (!cv::imencode(ext, image, out, params)) {
      return Status::IoError(std::string("OpenCV could not encode ") + ext);
    }
  } catch (const cv::Exception& e) {
    return Status::IoError(std::string("OpenCV ") + ext + " encoder: " + e.what());
  }
  return out;
}

Result<cv::Size> PeekImageSize(std::span<const uint8_t> b) {
  auto be16 = [&](size_t i) { return (static_cast<int>(b[i]) << 8) | b[i + 1]; };
  static constexpr uint8_t kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (b.size() >= 8 && std::equal(kPng, kPng + 8, b.begin())) {
    // The IHDR chunk comes first: length, "IHDR", u32 width, u32 height (big-endian).
    if (b.size() < 24 || b[12] != 'I' || b[13] != 'H' || b[14] != 'D' || b[15] != 'R') {
      return Status::Corruption("PNG without an IHDR header");
    }
    if (b[16] || b[17] || b[20] || b[21]) return Status::Corruption("PNG larger than 65535 cells");
    return cv::Size(be16(18), be16(22));
  }
  if (b.size() >= 2 && b[0] == 0xFF && b[1] == 0xD8) {
    // Walk the JPEG markers to the first start-of-frame.
    size_t i = 2;
    while (i + 4 <= b.size()) {
      if (b[i] != 0xFF)
        return Status::Corruption("JPEG marker expected at byte " + std::to_string(i));
      const uint8_t m = b[i + 1];
      if (m == 0xFF) {
        ++i;
        continue;
      }
      const bool sof = m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC;
      if (sof) {
        if (i + 9 > b.size()) break;
        return cv::Size(be16(i + 7), be16(i + 5));
      }
      if (m == 0xD8 || m == 0x01 || (m >= 0xD0 && m <= 0xD7)) {
        i += 2;
        continue;
      }
      i += 2 + static_cast<size_t>(be16(i + 2));
    }
    return Status::Corruption("JPEG header ends before its frame size");
  }
  return Status::Corruption("image bytes are neither JPEG nor PNG");
}

Result<cv::Mat> DecodeGrey(std::span<const uint8_t> bytes, int width, int height) {
  if (bytes.empty()) return Status::Corruption("empty image bytes");
  auto declared = PeekImageSize(bytes);
  if (!declared.ok()) return declared.status();
  if (declared->width != width || declared->height != height) {
    return Status::Corruption("image declares " + std::to_string(declared->width) + "x" +
                              std::to_string(declared->height) + ", header says " +
                              std::to_string(width) + "x" + std::to_string(height));
  }
  cv::Mat image;
  try {
    const cv::Mat buf(1, static_cast<int>(bytes.size()), CV_8UC1,
                      const_cast<uint8_t*>(bytes.data()));
    image = cv::imdecode(buf, cv::IMREAD_GRAYSCALE);
  } catch (const cv::Exception& e) {
    return Status::Corruption(std::string("image decoder: ") + e.what());
  }
  if (image.empty()) {
    return Status::Corruption("image bytes (" + std::to_string(bytes.size()) +
                              ") are not a decodable JPEG or PNG");
  }
  if (image.cols != width || image.rows != height) {
    return Status::Corruption("image is " + std::to_string(image.cols) + "x" +
                              std::to_string(image.rows) + ", header says " +
                              std::to_string(width) + "x" + std::to_string(height));
  }
  return image;
}

Result<std::vector<uint8_t>> ZstdCompress(std::span<const uint8_t> bytes, int level) {
  std::vector<uint8_t> out(ZSTD_compressBound(bytes.size()));
  const size_t n = ZSTD_compress(out.data(), out.size(), bytes.data(), bytes.size(), level);
  if (ZSTD_isError(n)) return Status::IoError(std::string("zstd: ") + ZSTD_getErrorName(n));
  out.resize(n);
  return out;
}

Result<std::vector<uint8_t>> ZstdDecompress(std::span<const uint8_t> bytes, size_t max_bytes) {
  const unsigned long long size = ZSTD_getFrameContentSize(bytes.data(), bytes.size());
  if (size == ZSTD_CONTENTSIZE_ERROR) return Status::Corruption("not a zstd frame");
  if (size == ZSTD_CONTENTSIZE_UNKNOWN) return Status::Corruption("zstd frame without a size");
  if (size > max_bytes) {
    return Status::Corruption("zstd frame expands to " + std::to_string(size) + " bytes, limit " +
                              std::to_string(max_bytes));
  }
  std::vector<uint8_t> out(static_cast<size_t>(size));
  const size_t n = ZSTD_decompress(out.data(), out.size(), bytes.data(), bytes.size());
  if (ZSTD_isError(n)) return Status::Corruption(std::string("zstd: ") + ZSTD_getErrorName(n));
  if (n != out.size()) return Status::Corruption("zstd frame shorter than its stated size");
  return out;
}

Result<std::vector<uint8_t>> EncodeMaskBits(const cv::Mat& mask) {
  if (mask.empty() || mask.type() != CV_8UC1) {
    return Status::InvalidArgument("EncodeMaskBits needs a non-empty 8-bit mask");
  }
  const size_t row_bytes = (static_cast<size_t>(mask.cols) + 7) / 8;
  std::vector<uint8_t> bits(row_bytes * mask.rows, 0);
  for (int r = 0; r < mask.rows; ++r) {
    const uint8_t* m = mask.ptr<uint8_t>(r);
    uint8_t* b = bits.data() + r * row_bytes;
    for (int c = 0; c < mask.cols; ++c) {
      if (m[c]) b[c >> 3] |= static_cast<uint8_t>(1u << (c & 7));
    }
  }
  return ZstdCompress(bits, 19);
}

Result<cv::Mat> DecodeMaskBits(std::span<const uint8_t> bytes, int width, int height) {
  if (width <= 0 || height <= 0) return Status::Corruption("mask with no cells");
  const size_t row_bytes = (static_cast<size_t>(width) + 7) / 8;
  const size_t expected = row_bytes * static_cast<size_t>(height);
  auto bits = ZstdDecompress(bytes, expected);
  if (!bits.ok()) return bits.status().WithContext("mask");
  if (bits->size() != expected) {
    return Status::Corruption("mask holds " + std::to_string(bits->size()) + " bytes, " +
                              std::to_string(width) + "x" + std::to_string(height) + " needs " +
                              std::to_string(expected));
  }
  cv::Mat mask(height, width, CV_8UC1);
  for (int r = 0; r < height; ++r) {
    const uint8_t* b = bits->data() + r * row_bytes;
    uint8_t* m = mask.ptr<uint8_t>(r);
    for (int c = 0; c < width; ++c) m[c] = (b[c >> 3] >> (c & 7)) & 1 ? 255 : 0;
  }
  return mask;
}

double PsnrDb(const cv::Mat& reference, const cv::Mat& test, const cv::Mat& mask) {
  double sse = 0.0;
  size_t n = 0;
  for (int r = 0; r < reference.rows; ++r) {
    const uint8_t* a = reference.ptr<uint8_t>(r);
    const uint8_t* b = test.ptr<uint8_t>(r);
    const uint8_t* m = mask.empty() ? nullptr : mask.ptr<uint8_t>(r);
    for (int c = 0; c < reference.cols; ++c) {
      if (m && !m[c]) continue;
      const double d = static_cast<double>(a[c]) - b[c];
      sse += d * d;
      ++n;
    }
  }
  if (n == 0 || sse == 0.0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(255.0 * 255.0 / (sse / static_cast<double>(n)));
}

}  // namespace fls
