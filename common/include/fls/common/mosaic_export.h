// Writing a mosaic for people and GIS: an 8-bit PNG with alpha (BGRA; alpha 0 where no sonar
// data fell) and an ESRI world file beside it (.pgw) in the mosaic's UTM zone.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "fls/common/status.h"
#include "fls/common/tile_mosaic.h"

namespace fls {

// Fills CV_8UC1 values and alpha (255 where data fell) for a box of cells.
using BoxRenderer = std::function<void(const CellBox& box, cv::Mat* values, cv::Mat* alpha)>;

// The smallest whole number of cells per exported pixel that keeps an export of `box` within
// `max_cells` pixels (1 when it fits as it is).
int ExportFactor(const CellBox& box, uint64_t max_cells);

// `box` rendered through `render` at `factor` cells per pixel (ceil(width / factor) x
// ceil(height / factor)): each pixel is the mean of the covered cells it holds, covered when
// any is. Renders strip by strip, so at most `factor` rows of `box` at full resolution are held
// at once beside the output. `factor` 1 is `render(box)` itself.
void RenderDecimated(const CellBox& box, int factor, const BoxRenderer& render, cv::Mat* values,
                     cv::Mat* alpha);

// The six lines of a world file for a north-up raster whose top-left cell has its top-left
// corner at (easting_m, northing_m): the centre of that cell, as the format wants.
std::string WorldFileText(double top_left_easting_m, double top_left_northing_m, double cell_m);

// Writes `box` of `mosaic` to `png_path` (BGRA) and the world file beside it (same name, .pgw),
// both atomically. The world file's coordinates are the grid's less `origin_*_m` (0 for UTM;
// the origin's UTM coordinate for a world file in the mission-local frame). A box of more than
// limits::kMaxExportCells cells is written at coarser cells (ExportFactor), said in the world
// file. An empty mosaic is an error naming the path.
Status WriteMosaicPng(const TileMosaic& mosaic, const CellBox& box, const std::string& png_path,
                      double origin_easting_m = 0.0, double origin_northing_m = 0.0);

// The same for a raster already rendered: CV_8UC1 values and alpha, top-left corner given.
Status WriteRasterPng(const cv::Mat& values, const cv::Mat& alpha, double top_left_easting_m,
                      double top_left_northing_m, double cell_m, const std::string& png_path);

}  // namespace fls
