// The vessel's global mosaic: partial mosaics pasted by their georeference, in any order,
// blended with the same count-weighted running mean as on the vehicle. A partial whose cell
// differs from the global cell is resampled onto the global grid.
#pragma once

#include <cstdint>
#include <optional>
#include <set>
#include <utility>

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

  bool empty() const { return !mosaic_ || mosaic_->Bounds().empty(); }
  const TileMosaic* mosaic() const { return mosaic_ ? &*mosaic_ : nullptr; }
  std::optional<GridZone> zone() const { return zone_; }
  uint64_t partials() const { return seen_.size(); }

 private:
  double requested_cell_m_;
  int tile_cells_;
  Blend blend_;
  std::optional<TileMosaic> mosaic_;
  std::optional<GridZone> zone_;
  std::set<std::pair<uint32_t, uint64_t>> seen_;  // (vehicle, partial id).
};

}  // namespace fls::topside
