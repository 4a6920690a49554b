#include "fls/common/tile_mosaic.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace fls {

CellBox CellBox::Union(const CellBox& o) const {
  if (empty()) return o;
  if (o.empty()) return *this;
  return {std::min(col0, o.col0), std::min(row0, o.row0), std::max(col1, o.col1),
          std::max(row1, o.row1)};
}

CellBox CellBox::Intersect(const CellBox& o) const {
  CellBox b{std::max(col0, o.col0), std::max(row0, o.row0), std::min(col1, o.col1),
            std::min(row1, o.row1)};
  if (b.empty()) return {};
  return b;
}

bool ParseBlend(const std::string& name, Blend* blend) {
  if (name == "mean") {
    *blend = Blend::kMean;
  } else if (name == "average") {
    *blend = Blend::kAverage;
  } else if (name == "new_only") {
    *blend = Blend::kNewOnly;
  } else {
    return false;
  }
  return true;
}

TileMosaic::TileMosaic(double cell_m, int tile_cells, Blend blend)
    : cell_m_(cell_m), tile_cells_(tile_cells), blend_(blend) {
  assert(cell_m > 0.0 && tile_cells > 0);
}

int64_t TileMosaic::ColOf(double easting_m) const {
  return static_cast<int64_t>(std::floor(easting_m / cell_m_));
}

int64_t TileMosaic::RowOf(double northing_m) const {
  return static_cast<int64_t>(std::floor(-northing_m / cell_m_));
}

uint64_t TileMosaic::Key(int64_t tx, int64_t ty) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(tx)) << 32) |
         static_cast<uint64_t>(static_cast<uint32_t>(ty));
}

TileMosaic::Tile& TileMosaic::TileAt(int64_t tx, int64_t ty) {
  auto& slot = tiles_[Key(tx, ty)];
  if (!slot) {
    slot = std::make_unique<Tile>();
    slot->sum = cv::Mat::zeros(tile_cells_, tile_cells_, CV_32FC1);
    slot->weight = cv::Mat::zeros(tile_cells_, tile_cells_, CV_32FC1);
  }
  return *slot;
}

const TileMosaic::Tile* TileMosaic::FindTile(int64_t tx, int64_t ty) const {
  const auto it = tiles_.find(Key(tx, ty));
  return it == tiles_.end() ? nullptr : it->second.get();
}

void TileMosaic::AddRaster(int64_t col0, int64_t row0, const cv::Mat& values, const cv::Mat& mask,
                           float weight) {
  assert(values.type() == CV_8UC1 || values.type() == CV_32FC1);
  assert(mask.empty() || (mask.type() == CV_8UC1 && mask.size() == values.size()));
  if (values.empty()) return;
  cv::Mat values_f;
  if (values.type() == CV_32FC1) {
    values_f = values;
  } else {
    values.convertTo(values_f, CV_32FC1);
  }
  const int64_t t = tile_cells_;
  const int64_t col1 = col0 + values.cols;
  const int64_t row1 = row0 + values.rows;
  bool any = false;
  for (int64_t ty = FloorDiv(row0, t); ty * t < row1; ++ty) {
    for (int64_t tx = FloorDiv(col0, t); tx * t < col1; ++tx) {
      // Overlap of the raster with this tile, in grid cells.
      const int64_t c0 = std::max(col0, tx * t), c1 = std::min(col1, (tx + 1) * t);
      const int64_t r0 = std::max(row0, ty * t), r1 = std::min(row1, (ty + 1) * t);
      // Skip tiles the mask leaves empty, so none is allocated for nothing.
      const cv::Rect src(static_cast<int>(c0 - col0), static_cast<int>(r0 - row0),
                         static_cast<int>(c1 - c0), static_cast<int>(r1 - r0));
      if (!mask.empty() && cv::countNonZero(mask(src)) == 0) continue;
      Tile& tile = TileAt(tx, ty);
      const cv::Rect dst(static_cast<int>(c0 - tx * t), static_cast<int>(r0 - ty * t), src.width,
                         src.height);
      for (int y = 0; y < src.height; ++y) {
        const float* v = values_f.ptr<float>(src.y + y) + src.x;
        const uint8_t* m = mask.empty() ? nullptr : mask.ptr<uint8_t>(src.y + y) + src.x;
        float* s = tile.sum.ptr<float>(dst.y + y) + dst.x;
        float* w = tile.weight.ptr<float>(dst.y + y) + dst.x;
        for (int x = 0; x < src.width; ++x) {
          if (m && m[x] == 0) continue;
          switch (blend_) {
            case Blend::kMean:
              s[x] += weight * v[x];
              w[x] += weight;
              break;
            case Blend::kAverage:
              // Mean of the mosaic's value and the new one, kept normalised (weight 1).
              s[x] = w[x] > 0 ? 0.5f * (s[x] / w[x] + v[x]) : v[x];
              w[x] = 1.0f;
              break;
            case Blend::kNewOnly:
              if (w[x] <= 0) {
                s[x] = v[x];
                w[x] = 1.0f;
              }
              break;
          }
        }
      }
      any = true;
    }
  }
  if (!any) return;
  const cv::Rect tight =
      mask.empty() ? cv::Rect(0, 0, values.cols, values.rows) : cv::boundingRect(mask);
  bounds_ = bounds_.Union({col0 + tight.x, row0 + tight.y, col0 + tight.x + tight.width,
                           row0 + tight.y + tight.height});
}

void TileMosaic::Render(const CellBox& box, cv::Mat* values, cv::Mat* alpha) const {
  assert(!box.empty());
  *values = cv::Mat::zeros(static_cast<int>(box.height()), static_cast<int>(box.width()), CV_8UC1);
  *alpha = cv::Mat::zeros(values->size(), CV_8UC1);
  const int64_t t = tile_cells_;
  for (int64_t ty = FloorDiv(box.row0, t); ty * t < box.row1; ++ty) {
    for (int64_t tx = FloorDiv(box.col0, t); tx * t < box.col1; ++tx) {
      const Tile* tile = FindTile(tx, ty);
      if (!tile) continue;
      const int64_t c0 = std::max(box.col0, tx * t), c1 = std::min(box.col1, (tx + 1) * t);
      const int64_t r0 = std::max(box.row0, ty * t), r1 = std::min(box.row1, (ty + 1) * t);
      for (int64_t r = r0; r < r1; ++r) {
        const float* s = tile->sum.ptr<float>(static_cast<int>(r - ty * t));
        const float* w = tile->weight.ptr<float>(static_cast<int>(r - ty * t));
        uint8_t* v = values->ptr<uint8_t>(static_cast<int>(r - box.row0));
        uint8_t* a = alpha->ptr<uint8_t>(static_cast<int>(r - box.row0));
        for (int64_t c = c0; c < c1; ++c) {
          const int64_t tc = c - tx * t;
          if (w[tc] <= 0.0f) continue;
          const float mean = s[tc] / w[tc];
          v[c - box.col0] = static_cast<uint8_t>(std::clamp(std::lround(mean), 0L, 255L));
          a[c - box.col0] = 255;
        }
      }
    }
  }
}

size_t TileMosaic::memory_bytes() const {
  return tiles_.size() * 2 * static_cast<size_t>(tile_cells_) * tile_cells_ * sizeof(float);
}

void TileMosaic::Clear() {
  tiles_.clear();
  bounds_ = {};
}

}  // namespace fls
