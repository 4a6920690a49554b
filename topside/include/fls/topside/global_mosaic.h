// The vessel's global mosaic: partial mosaics pasted by their georeference, in any order,
// blended with the same count-weighted running mean as on the vehicle. A partial whose cell
// differs from the global cell is resampled onto the global grid. Detail mosaics (answers to
// RequestDetail) are kept in a layer of their own on the same grid and overlay the coarse
// cells they cover: where a detail mosaic has data, the rendered mosaic shows it alone. The
// grid's cell comes from the first coarse partial (or the constructor): a detail mosaic that
// arrives before any is kept aside and blended once the grid exists.
#pragma once

#include <cstdint>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "fls/common/partial_codec.h"
#include "fls/common/status.h"
#include "fls/common/tile_mosaic.h"
#include "fls/proto/wire.pb.h"

namespace fls::topside {

class GlobalMosaic {
 public:
  // `cell_m` 0: take the first partial mosaic's cell.
  explicit GlobalMosaic(double cell_m, int tile_cells = 256, Blend blend = Blend::kMean);

  enum class AddResult { kAdded, kDuplicate };
  // Decodes and blends `partial`. A partial already added (same vehicle and id) is a
  // duplicate and changes nothing. Errors name the partial and the field; nothing is blended.
  Result<AddResult> Add(const wire::PartialMosaic& partial);

  bool empty() const { return Bounds().empty(); }
  // The cells that hold data, coarse or detail (empty before the first partial).
  CellBox Bounds() const;
  // The mosaic over `box` as CV_8UC1 values and CV_8UC1 alpha (255 where data fell): the detail
  // layer where it has data, the coarse mosaic elsewhere. Nothing is drawn before the first add.
  void Render(const CellBox& box, cv::Mat* values, cv::Mat* alpha) const;
  // The coarse layer (partials that are not detail mosaics); null before the first partial.
  const TileMosaic* mosaic() const { return mosaic_ ? &*mosaic_ : nullptr; }
  // The detail layer; null before the first detail mosaic.
  const TileMosaic* detail() const { return detail_ ? &*detail_ : nullptr; }
  // Keeps at most `memory_budget_bytes` of each layer's tiles in memory, the rest spilled under
  // `dir` (TileMosaic::EnableSpill), from now on and for layers made later. Error: the
  // directory cannot be made.
  Status EnableSpill(const std::string& dir, size_t memory_budget_bytes);
  // Tiles in memory (bytes) and on disk, both layers.
  size_t memory_bytes() const;
  size_t spilled_tiles() const;

  // Grows by one with every partial added (a cache key for renderings of the mosaic).
  uint64_t version() const { return version_; }
  std::optional<GridZone> zone() const { return zone_; }
  uint64_t partials() const { return seen_.size(); }

 private:
  double requested_cell_m_;
  int tile_cells_;
  Blend blend_;
  std::optional<TileMosaic> mosaic_;
  std::optional<TileMosaic> detail_;
  std::vector<PartialRaster> early_details_;  // Before the grid exists (at most kMaxEarly).
  static constexpr size_t kMaxEarlyDetails = 16;
  void BlendRaster(const PartialRaster& r, bool detail);
  uint64_t version_ = 0;
  std::optional<GridZone> zone_;
  std::set<std::pair<uint32_t, uint64_t>> seen_;  // (vehicle, partial id).
  std::string spill_dir_;                         // Empty: no spilling.
  size_t spill_budget_bytes_ = 0;
  void SpillLayer(TileMosaic& layer);
};

}  // namespace fls::topside
