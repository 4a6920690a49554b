#include "fls/common/mosaic_export.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "fls/common/files.h"
#include "fls/common/limits.h"

namespace fls {

std::string WorldFileText(double top_left_easting_m, double top_left_northing_m, double cell_m) {
  char buf[256];
  std::snprintf(buf, sizeof(buf), "%.10f\n0.0000000000\n0.0000000000\n%.10f\n%.6f\n%.6f\n", cell_m,
                -cell_m, top_left_easting_m + cell_m / 2, top_left_northing_m - cell_m / 2);
  return buf;
}

Status WriteRasterPng(const cv::Mat& values, const cv::Mat& alpha, double top_left_easting_m,
                      double top_left_northing_m, double cell_m, const std::string& png_path) {
  cv::Mat bgra;
  const std::vector<cv::Mat> planes = {values, values, values, alpha};
  cv::merge(planes, bgra);
  std::vector<uint8_t> png;
  try {
    if (!cv::imencode(".png", bgra, png))
      return Status::IoError(png_path + ": PNG encoding failed");
  } catch (const cv::Exception& e) {
    return Status::IoError(png_path + ": PNG encoder: " + e.what());
  }
  if (Status s = WriteFileAtomic(png_path, png); !s.ok()) return s;
  const std::string pgw = std::filesystem::path(png_path).replace_extension(".pgw").string();
  return WriteFileAtomic(pgw, WorldFileText(top_left_easting_m, top_left_northing_m, cell_m));
}

int ExportFactor(const CellBox& box, uint64_t max_cells) {
  if (box.empty() || max_cells == 0) return 1;
  const double cells = static_cast<double>(box.width()) * static_cast<double>(box.height());
  int factor = std::max(1, static_cast<int>(std::floor(std::sqrt(cells / max_cells))));
  auto fits = [&](int f) {
    return static_cast<double>(CeilDiv(box.width(), f)) *
               static_cast<double>(CeilDiv(box.height(), f)) <=
           static_cast<double>(max_cells);
  };
  while (!fits(factor)) ++factor;
  return factor;
}

void RenderDecimated(const CellBox& box, int factor, const BoxRenderer& render, cv::Mat* values,
                     cv::Mat* alpha) {
  if (factor <= 1) {
    render(box, values, alpha);
    return;
  }
  const int out_w = static_cast<int>(CeilDiv(box.width(), factor));
  const int out_h = static_cast<int>(CeilDiv(box.height(), factor));
  values->create(out_h, out_w, CV_8UC1);
  alpha->create(out_h, out_w, CV_8UC1);
  // One output row at a time: `factor` rows of cells, `factor` * out_w wide (past the box's
  // edge the renderer draws uncovered cells). INTER_AREA at a whole factor is the block mean.
  const int64_t width = static_cast<int64_t>(out_w) * factor;
  for (int y = 0; y < out_h; ++y) {
    const int64_t row0 = box.row0 + static_cast<int64_t>(y) * factor;
    cv::Mat v, a;
    render({box.col0, row0, box.col0 + width, row0 + factor}, &v, &a);
    cv::Mat covered, sum, cover_mean, sum_mean;
    cv::threshold(a, covered, 0, 1.0, cv::THRESH_BINARY);
    covered.convertTo(covered, CV_32F);
    v.convertTo(sum, CV_32F);
    sum = sum.mul(covered);
    cv::resize(sum, sum_mean, {out_w, 1}, 0, 0, cv::INTER_AREA);
    cv::resize(covered, cover_mean, {out_w, 1}, 0, 0, cv::INTER_AREA);
    uint8_t* vo = values->ptr<uint8_t>(y);
    uint8_t* ao = alpha->ptr<uint8_t>(y);
    const float* sm = sum_mean.ptr<float>(0);
    const float* cm = cover_mean.ptr<float>(0);
    for (int x = 0; x < out_w; ++x) {
      const bool any = cm[x] > 0;
      vo[x] = any ? cv::saturate_cast<uint8_t>(sm[x] / cm[x]) : 0;
      ao[x] = any ? 255 : 0;
    }
  }
}

Status WriteMosaicPng(const TileMosaic& mosaic, const CellBox& box, const std::string& png_path,
                      double origin_easting_m, double origin_northing_m) {
  if (box.empty()) return Status::InvalidArgument(png_path + ": the mosaic is empty");
  const int factor = ExportFactor(box, limits::kMaxExportCells);
  cv::Mat values, alpha;
  RenderDecimated(
      box, factor, [&](const CellBox& b, cv::Mat* v, cv::Mat* a) { mosaic.Render(b, v, a); },
      &values, &alpha);
  return WriteRasterPng(values, alpha, mosaic.EastingOf(box.col0) - origin_easting_m,
                        mosaic.NorthingOf(box.row0) - origin_northing_m, mosaic.cell_m() * factor,
                        png_path);
}

}  // namespace fls
