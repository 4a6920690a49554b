#include "fls/common/partial_codec.h"

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "fls/common/image_codec.h"

namespace fls {

Status EncodePartialImage(const TileMosaic& mosaic, const CellBox& box, const GridZone& zone,
                          int jpeg_quality, int scale, wire::PartialMosaic* out) {
  if (box.empty()) return Status::InvalidArgument("empty box");
  if (scale < 1) return Status::InvalidArgument("scale must be >= 1");
  cv::Mat values, alpha;
  mosaic.Render(box, &values, &alpha);
  double cell_m = mosaic.cell_m();
  int64_t col0 = box.col0, row0 = box.row0;
  if (scale > 1) {
    // Area means over the covered cells only, so uncovered cells do not darken the edges.
    cv::Mat vf, af;
    values.convertTo(vf, CV_32F);
    alpha.convertTo(af, CV_32F, 1.0 / 255.0);
    cv::Mat weighted = vf.mul(af);
    const cv::Size size((values.cols + scale - 1) / scale, (values.rows + scale - 1) / scale);
    cv::Mat sum_v, sum_a;
    cv::resize(weighted, sum_v, size, 0, 0, cv::INTER_AREA);
    cv::resize(af, sum_a, size, 0, 0, cv::INTER_AREA);
    values.create(size, CV_8UC1);
    alpha.create(size, CV_8UC1);
    for (int r = 0; r < size.height; ++r) {
      for (int c = 0; c < size.width; ++c) {
        const float a = sum_a.at<float>(r, c);
        const bool covered = a > 0.25f;
        values.at<uint8_t>(r, c) =
            covered ? cv::saturate_cast<uint8_t>(sum_v.at<float>(r, c) / a) : 0;
        alpha.at<uint8_t>(r, c) = covered ? 255 : 0;
      }
    }
    cell_m *= scale;
    col0 = FloorDiv(col0, scale);
    row0 = FloorDiv(row0, scale);
  }
  auto image = EncodeGrey(values, GreyCodec::kJpeg, jpeg_quality);
  if (!image.ok()) return image.status();
  auto mask = EncodeMaskBits(alpha);
  if (!mask.ok()) return mask.status();

  wire::GeoReference* g = out->mutable_georef();
  g->set_utm_zone(zone.utm_zone);
  g->set_utm_north(zone.utm_north);
  g->set_top_left_easting_m(static_cast<double>(col0) * cell_m);
  g->set_top_left_northing_m(-static_cast<double>(row0) * cell_m);
  g->set_cell_m(cell_m);
  out->set_width_cells(static_cast<uint32_t>(values.cols));
  out->set_height_cells(static_cast<uint32_t>(values.rows));
  out->set_codec(wire::CODEC_JPEG);
  out->set_quality(static_cast<uint32_t>(jpeg_quality));
  out->set_image(std::string(image->begin(), image->end()));
  out->set_mask_codec(wire::MASK_BITS_ZSTD);
  out->set_mask(std::string(mask->begin(), mask->end()));
  return Status::Ok();
}

Result<PartialRaster> DecodePartialImage(const wire::PartialMosaic& p, uint64_t max_cells) {
  const std::string what =
      "partial mosaic " + std::to_string(p.id()) + " of vehicle " + std::to_string(p.vehicle_id());
  const wire::GeoReference& g = p.georef();
  if (g.utm_zone() < 1 || g.utm_zone() > 60) {
    return Status::Corruption(what + ": georef.utm_zone " + std::to_string(g.utm_zone()) +
                              " is outside 1..60");
  }
  if (!(g.cell_m() > 1e-4 && g.cell_m() < 1e4)) {
    return Status::Corruption(what + ": georef.cell_m " + std::to_string(g.cell_m()) +
                              " is outside (0.0001, 10000) m");
  }
  if (!std::isfinite(g.top_left_easting_m()) || !std::isfinite(g.top_left_northing_m()) ||
      std::abs(g.top_left_easting_m()) > 1e8 || std::abs(g.top_left_northing_m()) > 1e8) {
    return Status::Corruption(what + ": georef corner is not a plausible UTM coordinate");
  }
  const double col = g.top_left_easting_m() / g.cell_m();
  const double row = -g.top_left_northing_m() / g.cell_m();
  if (std::abs(col - std::round(col)) > 0.01 || std::abs(row - std::round(row)) > 0.01) {
    return Status::Corruption(what + ": georef corner is not on its cell grid");
  }
  const uint64_t cells = static_cast<uint64_t>(p.width_cells()) * p.height_cells();
  if (p.width_cells() == 0 || p.height_cells() == 0 || cells > max_cells ||
      p.width_cells() > 65535 || p.height_cells() > 65535) {
    return Status::Corruption(what + ": size " + std::to_string(p.width_cells()) + "x" +
                              std::to_string(p.height_cells()) + " is empty or over the limit of " +
                              std::to_string(max_cells) + " cells");
  }
  if (p.codec() != wire::CODEC_JPEG && p.codec() != wire::CODEC_PNG) {
    return Status::Corruption(what + ": unknown codec " + std::to_string(p.codec()));
  }
  const int w = static_cast<int>(p.width_cells()), h = static_cast<int>(p.height_cells());
  const std::span<const uint8_t> image(reinterpret_cast<const uint8_t*>(p.image().data()),
                                       p.image().size());
  auto values = DecodeGrey(image, w, h);
  if (!values.ok()) return values.status().WithContext(what);
  PartialRaster out;
  out.zone = {g.utm_zone(), g.utm_north()};
  out.cell_m = g.cell_m();
  out.col0 = static_cast<int64_t>(std::llround(col));
  out.row0 = static_cast<int64_t>(std::llround(row));
  out.values = std::move(values.value());
  if (p.mask_codec() == wire::MASK_NONE) {
    out.mask = cv::Mat(h, w, CV_8UC1, cv::Scalar(255));
  } else if (p.mask_codec() == wire::MASK_BITS_ZSTD) {
    const std::span<const uint8_t> mask(reinterpret_cast<const uint8_t*>(p.mask().data()),
                                        p.mask().size());
    auto m = DecodeMaskBits(mask, w, h);
    if (!m.ok()) return m.status().WithContext(what);
    out.mask = std::move(m.value());
  } else {
    return Status::Corruption(what + ": unknown mask codec " + std::to_string(p.mask_codec()));
  }
  return out;
}

}  // namespace fls
