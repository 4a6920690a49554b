// The mosaic's tile store, shared by the vehicle (live and offline) and the vessel (global).
//
// Cells are squares of `cell_m` on a north-up grid anchored at easting 0, northing 0 of a UTM
// zone: cell (col, row) covers easting [col, col+1) * cell_m and northing (-(row+1), -row] *
// cell_m, so rows grow southward and a rendered box comes out north-up. Two mosaics with the same
// cell size therefore share cell boundaries exactly, wherever they were made.
//
// Only tiles that received data are allocated. Each cell keeps a weighted sum and a weight;
// the blend decides how a new value enters:
//  - kMean (default): the count-weighted running mean of everything that fell there, which
//    removes the most noise;
//  - kAverage: the paper's rule, the average of the mosaic's value and the new one (recent
//    frames weigh more);
//  - kNewOnly: the first value stays (new cells only, as for optical mosaics).
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <unordered_map>

namespace fls {

// A half-open box of cells: [col0, col1) x [row0, row1).
struct CellBox {
  int64_t col0 = 0;
  int64_t row0 = 0;
  int64_t col1 = 0;
  int64_t row1 = 0;

  int64_t width() const { return col1 - col0; }
  int64_t height() const { return row1 - row0; }
  bool empty() const { return col1 <= col0 || row1 <= row0; }
  CellBox Union(const CellBox& o) const;
  CellBox Intersect(const CellBox& o) const;
};

enum class Blend { kMean, kAverage, kNewOnly };
// "mean", "average", "new_only"; false if unknown.
bool ParseBlend(const std::string& name, Blend* blend);

class TileMosaic {
 public:
  // `cell_m` > 0; `tile_cells` > 0 is the side of a tile in cells.
  explicit TileMosaic(double cell_m, int tile_cells = 256, Blend blend = Blend::kMean);
  TileMosaic(const TileMosaic&) = delete;
  TileMosaic& operator=(const TileMosaic&) = delete;
  TileMosaic(TileMosaic&&) = default;
  TileMosaic& operator=(TileMosaic&&) = default;

  double cell_m() const { return cell_m_; }
  Blend blend() const { return blend_; }

  // Grid coordinates of the cell holding a point (UTM easting/northing of the mosaic's zone).
  int64_t ColOf(double easting_m) const;
  int64_t RowOf(double northing_m) const;
  // Easting and northing of the top-left corner of a cell.
  double EastingOf(int64_t col) const { return static_cast<double>(col) * cell_m_; }
  double NorthingOf(int64_t row) const { return -static_cast<double>(row) * cell_m_; }

  // Blends a raster whose top-left cell is (col0, row0). `values` is CV_8UC1 or CV_32FC1;
  // `mask` is CV_8UC1 of the same size (non-zero where the raster holds data), or empty for all.
  // Each covered cell takes the raster's value by the mosaic's blend (kMean: with `weight`).
  void AddRaster(int64_t col0, int64_t row0, const cv::Mat& values, const cv::Mat& mask,
                 float weight = 1.0f);

  // The tight box of the cells that hold data (empty when nothing was added).
  CellBox Bounds() const { return bounds_; }

  // The blended mean over `box` as CV_8UC1 (rounded, clamped) and coverage as CV_8UC1 alpha
  // (255 where any data fell, else 0; the value is 0 there too).
  void Render(const CellBox& box, cv::Mat* values, cv::Mat* alpha) const;

  size_t tile_count() const { return tiles_.size(); }
  size_t memory_bytes() const;
  void Clear();

 private:
  struct Tile {
    cv::Mat sum;     // CV_32FC1, weighted sum of values.
    cv::Mat weight;  // CV_32FC1, sum of weights.
  };
  static uint64_t Key(int64_t tx, int64_t ty);
  Tile& TileAt(int64_t tx, int64_t ty);
  const Tile* FindTile(int64_t tx, int64_t ty) const;

  double cell_m_;
  int tile_cells_;
  Blend blend_;
  std::unordered_map<uint64_t, std::unique_ptr<Tile>> tiles_;
  CellBox bounds_;
};

// Floor division for signed grid indices.
inline int64_t FloorDiv(int64_t a, int64_t b) {
  const int64_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

}  // namespace fls
