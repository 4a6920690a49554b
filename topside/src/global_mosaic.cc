#include "fls/topside/global_mosaic.h"

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "fls/common/files.h"
#include "fls/common/log.h"

namespace fls::topside {
namespace {

// A partial larger than this (4,000 x 4,000 cells) is refused before it is decoded.
constexpr uint64_t kMaxPartialCells = 16'000'000;

}  // namespace

GlobalMosaic::GlobalMosaic(double cell_m, int tile_cells, Blend blend)
    : requested_cell_m_(cell_m), tile_cells_(tile_cells), blend_(blend) {}

Result<GlobalMosaic::AddResult> GlobalMosaic::Add(const wire::PartialMosaic& partial) {
  if (seen_.count({partial.vehicle_id(), partial.id()})) return AddResult::kDuplicate;
  auto decoded = DecodePartialImage(partial, kMaxPartialCells);
  if (!decoded.ok()) return decoded.status();
  PartialRaster& r = decoded.value();
  if (zone_ && (zone_->utm_zone != r.zone.utm_zone || zone_->utm_north != r.zone.utm_north)) {
    return Status::InvalidArgument(
        "partial mosaic " + std::to_string(partial.id()) + " is in UTM zone " +
        std::to_string(r.zone.utm_zone) + (r.zone.utm_north ? "N" : "S") +
        ", the global mosaic in " + std::to_string(zone_->utm_zone) +
        (zone_->utm_north ? "N" : "S") + "; missions across zones are not supported");
  }
  if (!zone_) zone_ = r.zone;
  if (!mosaic_ && partial.detail() && !(requested_cell_m_ > 0)) {
    // No grid yet: a coarse partial sets it; the detail waits (a few only, then it is refused).
    if (early_details_.size() >= kMaxEarlyDetails) {
      return Status::Unavailable("detail mosaic " + std::to_string(partial.id()) +
                                 ": no coarse partial yet to set the grid, and " +
                                 std::to_string(kMaxEarlyDetails) + " details already wait");
    }
    early_details_.push_back(std::move(r));
  } else {
    if (!mosaic_) {
      mosaic_.emplace(requested_cell_m_ > 0 ? requested_cell_m_ : r.cell_m, tile_cells_, blend_);
      SpillLayer(*mosaic_);
    }
    BlendRaster(r, partial.detail());
    for (const PartialRaster& early : early_details_) BlendRaster(early, true);
    early_details_.clear();
  }
  seen_.insert({partial.vehicle_id(), partial.id()});
  ++version_;
  return AddResult::kAdded;
}

void GlobalMosaic::BlendRaster(const PartialRaster& r, bool detail) {
  // A detail mosaic goes into its own layer on the same grid (averaged with other details only).
  if (detail && !detail_) {
    detail_.emplace(mosaic_->cell_m(), tile_cells_, blend_);
    SpillLayer(*detail_);
  }
  TileMosaic& layer = detail ? *detail_ : *mosaic_;
  const double g = layer.cell_m();
  if (std::abs(r.cell_m - g) <= 1e-9 * g) {
    layer.AddRaster(r.col0, r.row0, r.values, r.mask);
  } else {
    // Resample onto the global grid: global cell centre -> partial pixel coordinates.
    const double e0 = static_cast<double>(r.col0) * r.cell_m;
    const double n0 = -static_cast<double>(r.row0) * r.cell_m;
    const double e1 = e0 + r.values.cols * r.cell_m;
    const double n1 = n0 - r.values.rows * r.cell_m;
    const int64_t c0 = layer.ColOf(e0), c1 = layer.ColOf(e1 - 1e-9) + 1;
    const int64_t r0 = layer.RowOf(n0), r1 = layer.RowOf(n1 + 1e-9) + 1;
    const double s = g / r.cell_m;
    // x_partial = ((c0 + x + 0.5) * g - e0) / cell - 0.5, y_partial = (n0 + (r0 + y + 0.5) * g) /
    // cell - 0.5
    const double tx = (static_cast<double>(c0) * g - e0) / r.cell_m + 0.5 * s - 0.5;
    const double ty = (n0 + static_cast<double>(r0) * g) / r.cell_m + 0.5 * s - 0.5;
    const cv::Matx23d m(s, 0, tx, 0, s, ty);
    const cv::Size size(static_cast<int>(c1 - c0), static_cast<int>(r1 - r0));
    cv::Mat values, mask;
    cv::warpAffine(r.values, values, m, size, cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                   cv::BORDER_CONSTANT);
    cv::warpAffine(r.mask, mask, m, size, cv::INTER_NEAREST | cv::WARP_INVERSE_MAP,
                   cv::BORDER_CONSTANT);
    layer.AddRaster(c0, r0, values, mask);
  }
}

Status GlobalMosaic::EnableSpill(const std::string& dir, size_t memory_budget_bytes) {
  spill_dir_ = dir;
  spill_budget_bytes_ = memory_budget_bytes;
  for (auto* layer : {mosaic_ ? &*mosaic_ : nullptr, detail_ ? &*detail_ : nullptr}) {
    if (!layer) continue;
    if (Status s = layer->EnableSpill(spill_dir_, spill_budget_bytes_); !s.ok()) return s;
  }
  // Made now, so that a directory that cannot be made is an error at start, not later.
  return EnsureDirectory(spill_dir_);
}

void GlobalMosaic::SpillLayer(TileMosaic& layer) {
  if (spill_dir_.empty()) return;
  // It worked at EnableSpill; a failure now (the disk gone) leaves this layer in memory.
  if (Status s = layer.EnableSpill(spill_dir_, spill_budget_bytes_); !s.ok()) {
    spdlog::error("global mosaic: tiles stay in memory: {}", s.message());
  }
}

size_t GlobalMosaic::memory_bytes() const {
  return (mosaic_ ? mosaic_->memory_bytes() : 0) + (detail_ ? detail_->memory_bytes() : 0);
}

size_t GlobalMosaic::spilled_tiles() const {
  return (mosaic_ ? mosaic_->spilled_tile_count() : 0) +
         (detail_ ? detail_->spilled_tile_count() : 0);
}

CellBox GlobalMosaic::Bounds() const {
  CellBox box = mosaic_ ? mosaic_->Bounds() : CellBox{};
  if (detail_) box = box.Union(detail_->Bounds());
  return box;
}

void GlobalMosaic::Render(const CellBox& box, cv::Mat* values, cv::Mat* alpha) const {
  if (!mosaic_) {
    *values =
        cv::Mat::zeros(static_cast<int>(box.height()), static_cast<int>(box.width()), CV_8UC1);
    *alpha = values->clone();
    return;
  }
  mosaic_->Render(box, values, alpha);
  if (!detail_ || detail_->Bounds().Intersect(box).empty()) return;
  cv::Mat detail_values, detail_alpha;
  detail_->Render(box, &detail_values, &detail_alpha);
  detail_values.copyTo(*values, detail_alpha);
  cv::max(*alpha, detail_alpha, *alpha);
}

}  // namespace fls::topside
