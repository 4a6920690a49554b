#include "fls/common/partial_codec.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

namespace fls {
namespace {

wire::ImageCodec WireCodec(GreyCodec codec) {
  switch (codec) {
    case GreyCodec::kJpeg:
      return wire::CODEC_JPEG;
    case GreyCodec::kPng:
      return wire::CODEC_PNG;
    case GreyCodec::kWebp:
      return wire::CODEC_WEBP;
    case GreyCodec::kJpeg2000:
      return wire::CODEC_JPEG2000;
  }
  return wire::CODEC_UNSPECIFIED;
}

bool FromWireCodec(wire::ImageCodec codec, GreyCodec* out) {
  switch (codec) {
    case wire::CODEC_JPEG:
      *out = GreyCodec::kJpeg;
      return true;
    case wire::CODEC_PNG:
      *out = GreyCodec::kPng;
      return true;
    case wire::CODEC_WEBP:
      *out = GreyCodec::kWebp;
      return true;
    case wire::CODEC_JPEG2000:
      *out = GreyCodec::kJpeg2000;
      return true;
    default:
      return false;
  }
}

// Area means of `values` over the covered cells of each scale x scale block (the raster's
// top-left cell starts a block); a coarse cell is covered when over a quarter of its block is.
void Downscale(int scale, cv::Mat* values, cv::Mat* alpha) {
  cv::Mat vf, af;
  values->convertTo(vf, CV_32F);
  alpha->convertTo(af, CV_32F, 1.0 / 255.0);
  cv::Mat weighted = vf.mul(af);
  const cv::Size size((values->cols + scale - 1) / scale, (values->rows + scale - 1) / scale);
  cv::Mat sum_v, sum_a;
  cv::resize(weighted, sum_v, size, 0, 0, cv::INTER_AREA);
  cv::resize(af, sum_a, size, 0, 0, cv::INTER_AREA);
  values->create(size, CV_8UC1);
  alpha->create(size, CV_8UC1);
  for (int r = 0; r < size.height; ++r) {
    const float* sv = sum_v.ptr<float>(r);
    const float* sa = sum_a.ptr<float>(r);
    uint8_t* v = values->ptr<uint8_t>(r);
    uint8_t* a = alpha->ptr<uint8_t>(r);
    for (int c = 0; c < size.width; ++c) {
      const bool covered = sa[c] > 0.25f;
      v[c] = covered ? cv::saturate_cast<uint8_t>(sv[c] / sa[c]) : 0;
      a[c] = covered ? 255 : 0;
    }
  }
}

}  // namespace

void FillUncovered(const cv::Mat& mask, cv::Mat* values) {
  CV_Assert(values->type() == CV_8UC1 && mask.type() == CV_8UC1 && mask.size() == values->size());
  const int w = values->cols, h = values->rows;
  // Pull, finest level: per 4 x 4 block, the sum of covered values and their count (one pass).
  constexpr int kBlock = 4;
  const int bw = (w + kBlock - 1) / kBlock, bh = (h + kBlock - 1) / kBlock;
  cv::Mat vw(bh, bw, CV_32F, cv::Scalar(0)), cw(bh, bw, CV_32F, cv::Scalar(0));
  int64_t covered = 0;
  for (int r = 0; r < h; ++r) {
    const uint8_t* v = values->ptr<uint8_t>(r);
    const uint8_t* m = mask.ptr<uint8_t>(r);
    float* sv = vw.ptr<float>(r / kBlock);
    float* sc = cw.ptr<float>(r / kBlock);
    for (int c = 0; c < w; ++c) {
      const float on = m[c] ? 1.0f : 0.0f;
      sv[c / kBlock] += on * v[c];
      sc[c / kBlock] += on;
    }
  }
  covered = static_cast<int64_t>(cv::sum(cw)[0]);
  if (covered == 0 || covered == static_cast<int64_t>(w) * h) return;
  // Coverage as a fraction of a full block (edge blocks count their own cells).
  std::vector<cv::Mat> sum_v{vw}, frac{cw / static_cast<float>(kBlock * kBlock)};
  sum_v[0] = vw / static_cast<float>(kBlock * kBlock);  // Premultiplied means.
  // Coarser levels: 2 x 2 means of the premultiplied values and of the coverage.
  while (sum_v.back().cols > 1 || sum_v.back().rows > 1) {
    const cv::Mat& a = sum_v.back();
    const cv::Mat& f = frac.back();
    const int nw = (a.cols + 1) / 2, nh = (a.rows + 1) / 2;
    cv::Mat na(nh, nw, CV_32F, cv::Scalar(0)), nf(nh, nw, CV_32F, cv::Scalar(0));
    for (int r = 0; r < a.rows; ++r) {
      const float* pa = a.ptr<float>(r);
      const float* pf = f.ptr<float>(r);
      float* qa = na.ptr<float>(r / 2);
      float* qf = nf.ptr<float>(r / 2);
      for (int c = 0; c < a.cols; ++c) {
        qa[c / 2] += 0.25f * pa[c];
        qf[c / 2] += 0.25f * pf[c];
      }
    }
    sum_v.push_back(na);
    frac.push_back(nf);
  }
  // Push: each level's estimate blends its own masked mean with the coarser estimate as its
  // coverage falls: e = v_premultiplied + (1 - coverage) * e_coarser (bilinear from the parent).
  cv::Mat e = sum_v.back() / cv::max(frac.back(), 1e-6f);
  for (int k = static_cast<int>(sum_v.size()) - 2; k >= 0; --k) {
    const cv::Mat& a = sum_v[k];
    const cv::Mat& f = frac[k];
    cv::Mat up2, next(a.size(), CV_32F);
    cv::resize(e, up2, cv::Size(e.cols * 2, e.rows * 2), 0, 0, cv::INTER_LINEAR);
    for (int r = 0; r < a.rows; ++r) {
      const float* pa = a.ptr<float>(r);
      const float* pf = f.ptr<float>(r);
      const float* pe = up2.ptr<float>(r);
      float* q = next.ptr<float>(r);
      for (int c = 0; c < a.cols; ++c) q[c] = pa[c] + (1.0f - std::min(pf[c], 1.0f)) * pe[c];
    }
    e = next;
  }
  // The finest estimate, bilinear at the cells' own positions, into the uncovered cells.
  cv::Mat e8, up;
  e.convertTo(e8, CV_8U);
  cv::resize(e8, up, cv::Size(bw * kBlock, bh * kBlock), 0, 0, cv::INTER_LINEAR);
  for (int r = 0; r < h; ++r) {
    uint8_t* v = values->ptr<uint8_t>(r);
    const uint8_t* m = mask.ptr<uint8_t>(r);
    const uint8_t* u = up.ptr<uint8_t>(r);
    for (int c = 0; c < w; ++c) v[c] = m[c] ? v[c] : u[c];
  }
}

CellBox BoxAround(const TileMosaic& mosaic, std::span<const GridPoint> points, double margin_m) {
  CellBox box;
  const double m = std::max(0.0, margin_m);
  for (const GridPoint& p : points) {
    const CellBox one{mosaic.ColOf(p.easting_m - m), mosaic.RowOf(p.northing_m + m),
                      mosaic.ColOf(p.easting_m + m) + 1, mosaic.RowOf(p.northing_m - m) + 1};
    box = box.empty() ? one : box.Union(one);
  }
  return box;
}

namespace {

// The box a partial's raster covers: `box` cut to the options' crop, then grown to whole
// coarse cells (coarse cell (c, r) is exactly fine cells [c * scale, (c + 1) * scale) x ...).
Result<std::pair<CellBox, CellBox>> SentBoxes(const CellBox& box, const PartialEncodeOptions& o) {
  if (box.empty()) return Status::InvalidArgument("empty box");
  if (o.scale < 1) return Status::InvalidArgument("scale must be >= 1");
  if (o.mask_zstd_level < 1 || o.mask_zstd_level > 19) {
    return Status::InvalidArgument("mask zstd level must be 1..19");
  }
  CellBox want = box;
  if (!o.crop.empty()) {
    want = box.Intersect(o.crop);
    if (want.empty()) return Status::InvalidArgument("the crop does not overlap the box");
  }
  const int64_t s = o.scale;
  const CellBox render{FloorDiv(want.col0, s) * s, FloorDiv(want.row0, s) * s,
                       CeilDiv(want.col1, s) * s, CeilDiv(want.row1, s) * s};
  return std::pair{want, render};
}

Status EncodeRendered(cv::Mat values, cv::Mat alpha, const CellBox& want, const CellBox& render,
                      double fine_cell_m, const GridZone& zone, const PartialEncodeOptions& o,
                      wire::PartialMosaic* out);

}  // namespace

Status EncodePartialImage(const TileMosaic& mosaic, const CellBox& box, const GridZone& zone,
                          const PartialEncodeOptions& o, wire::PartialMosaic* out) {
  auto boxes = SentBoxes(box, o);
  if (!boxes.ok()) return boxes.status();
  const auto& [want, render] = *boxes;
  cv::Mat values, alpha;
  mosaic.Render(render, &values, &alpha);
  return EncodeRendered(values, alpha, want, render, mosaic.cell_m(), zone, o, out);
}

Status EncodePartialImage(const cv::Mat& values, const cv::Mat& alpha, const CellBox& box,
                          double cell_m, const GridZone& zone, const PartialEncodeOptions& o,
                          wire::PartialMosaic* out) {
  if (values.type() != CV_8UC1 || alpha.type() != CV_8UC1 || values.size() != alpha.size() ||
      values.cols != box.width() || values.rows != box.height()) {
    return Status::InvalidArgument("values and alpha must be CV_8UC1 of the box's size");
  }
  auto boxes = SentBoxes(box, o);
  if (!boxes.ok()) return boxes.status();
  const auto& [want, render] = *boxes;
  // The rendered box's part of `render`; the rest (alignment to coarse cells) stays uncovered.
  cv::Mat v =
      cv::Mat::zeros(static_cast<int>(render.height()), static_cast<int>(render.width()), CV_8UC1);
  cv::Mat a = cv::Mat::zeros(v.size(), CV_8UC1);
  const CellBox common = render.Intersect(box);
  const cv::Rect from(static_cast<int>(common.col0 - box.col0),
                      static_cast<int>(common.row0 - box.row0), static_cast<int>(common.width()),
                      static_cast<int>(common.height()));
  const cv::Rect to(static_cast<int>(common.col0 - render.col0),
                    static_cast<int>(common.row0 - render.row0), from.width, from.height);
  values(from).copyTo(v(to));
  alpha(from).copyTo(a(to));
  return EncodeRendered(v, a, want, render, cell_m, zone, o, out);
}

namespace {

Status EncodeRendered(cv::Mat values, cv::Mat alpha, const CellBox& want, const CellBox& render,
                      double fine_cell_m, const GridZone& zone, const PartialEncodeOptions& o,
                      wire::PartialMosaic* out) {
  const int64_t s = o.scale;
  if (render.col0 != want.col0 || render.row0 != want.row0 || render.col1 != want.col1 ||
      render.row1 != want.row1) {
    // Cells added by the alignment are outside the box: they are not the box's to send.
    cv::Mat outside(alpha.size(), CV_8UC1, cv::Scalar(0));
    outside(cv::Rect(static_cast<int>(want.col0 - render.col0),
                     static_cast<int>(want.row0 - render.row0), static_cast<int>(want.width()),
                     static_cast<int>(want.height())))
        .setTo(255);
    alpha &= outside;
    values &= outside;
  }
  if (s > 1) Downscale(o.scale, &values, &alpha);
  if (o.fill_uncovered) FillUncovered(alpha, &values);
  auto image = EncodeGrey(values, o.codec, o.quality);
  if (!image.ok()) return image.status();
  auto mask = EncodeMaskBits(alpha, o.mask_zstd_level);
  if (!mask.ok()) return mask.status();

  const double cell_m = fine_cell_m * static_cast<double>(s);
  wire::GeoReference* g = out->mutable_georef();
  g->set_utm_zone(zone.utm_zone);
  g->set_utm_north(zone.utm_north);
  g->set_top_left_easting_m(static_cast<double>(render.col0 / s) * cell_m);
  g->set_top_left_northing_m(-static_cast<double>(render.row0 / s) * cell_m);
  g->set_cell_m(cell_m);
  out->set_width_cells(static_cast<uint32_t>(values.cols));
  out->set_height_cells(static_cast<uint32_t>(values.rows));
  out->set_codec(WireCodec(o.codec));
  out->set_quality(static_cast<uint32_t>(o.codec == GreyCodec::kPng ? 0 : o.quality));
  out->set_image(std::string(image->begin(), image->end()));
  out->set_mask_codec(wire::MASK_BITS_ZSTD);
  out->set_mask(std::string(mask->begin(), mask->end()));
  return Status::Ok();
}

}  // namespace

Status EncodePartialImage(const TileMosaic& mosaic, const CellBox& box, const GridZone& zone,
                          int jpeg_quality, int scale, wire::PartialMosaic* out) {
  PartialEncodeOptions o;
  o.codec = GreyCodec::kJpeg;
  o.quality = jpeg_quality;
  o.scale = scale;
  o.fill_uncovered = false;
  o.mask_zstd_level = 19;
  return EncodePartialImage(mosaic, box, zone, o, out);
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
  GreyCodec codec;
  if (!FromWireCodec(p.codec(), &codec)) {
    return Status::Corruption(what + ": unknown codec " + std::to_string(p.codec()));
  }
  const int w = static_cast<int>(p.width_cells()), h = static_cast<int>(p.height_cells());
  const std::span<const uint8_t> image(reinterpret_cast<const uint8_t*>(p.image().data()),
                                       p.image().size());
  auto header = PeekImageHeader(image);
  if (!header.ok()) return header.status().WithContext(what);
  if (header->codec != codec) {
    return Status::Corruption(what + ": codec says " + GreyCodecName(codec) + ", the image is " +
                              GreyCodecName(header->codec));
  }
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

nlohmann::json DetectionJson(const wire::Detection& d) {
  return {{"id", d.id()},
          {"lat_deg", d.lat_deg()},
          {"lon_deg", d.lon_deg()},
          {"x_m", d.x_m()},
          {"y_m", d.y_m()},
          {"length_m", d.length_m()},
          {"width_m", d.width_m()},
          {"orientation_deg", d.orientation_deg()},
          {"mean_echo", d.mean_echo()},
          {"score", d.score()}};
}

}  // namespace fls
