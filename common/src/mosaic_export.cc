#include "fls/common/mosaic_export.h"

#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "fls/common/files.h"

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

Status WriteMosaicPng(const TileMosaic& mosaic, const CellBox& box, const std::string& png_path,
                      double origin_easting_m, double origin_northing_m) {
  if (box.empty()) return Status::InvalidArgument(png_path + ": the mosaic is empty");
  cv::Mat values, alpha;
  mosaic.Render(box, &values, &alpha);
  return WriteRasterPng(values, alpha, mosaic.EastingOf(box.col0) - origin_easting_m,
                        mosaic.NorthingOf(box.row0) - origin_northing_m, mosaic.cell_m(), png_path);
}

}  // namespace fls
