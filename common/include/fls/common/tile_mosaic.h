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
//
// Spilling (off by default, see EnableSpill): with a memory budget, the least-recently-touched
// tiles are written to a scratch directory and freed, and reloaded bit-exact when touched again,
// so a long survey's mosaic fits in bounded memory. A tile file is
//   offset 0  u32 magic 0x54534C46 ("FLST" as little-endian bytes)
//          4  u32 version (1)
//          8  u32 tile_cells
//         12  u32 CRC-32C of bytes [0, 12) chained with bytes [16, end)
//         16  i64 tx, 24 i64 ty (tile coordinates: the tile covers cols [tx, tx+1) * tile_cells,
//             rows [ty, ty+1) * tile_cells)
//         32  sum then weight, each tile_cells^2 float32 row-major,
// all little-endian, named tile_<tx>_<ty>.bin.
#pragma once

#include <cstdint>
#include <list>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <unordered_map>

#include "fls/common/byte_codec.h"
#include "fls/common/status.h"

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
  // Moving keeps the spill files with the new owner; assigning over a spilling mosaic removes
  // that mosaic's files first.
  TileMosaic(TileMosaic&&) noexcept;
  TileMosaic& operator=(TileMosaic&&) noexcept;
  // Removes the spill files this mosaic wrote, and its spill directory.
  ~TileMosaic();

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
  // (255 where any data fell, else 0; the value is 0 there too). Spilled tiles are reloaded;
  // a tile that cannot be reloaded renders as uncovered (alpha 0) and sets spill_status().
  void Render(const CellBox& box, cv::Mat* values, cv::Mat* alpha) const;
  // As Render, but also says whether every tile in `box` could be read: an error names the
  // first tile that could not (its cells are rendered uncovered).
  Status RenderChecked(const CellBox& box, cv::Mat* values, cv::Mat* alpha) const;
  // The raw weighted sums and weights over `box`, both CV_32FC1 (0 where no data fell or a tile
  // is lost), for checks and exports that need more than 8 bits; errors as RenderChecked.
  Status RenderSums(const CellBox& box, cv::Mat* sum, cv::Mat* weight) const;

  // Every tile that received data: in memory, spilled, or lost (see spill_status()).
  size_t tile_count() const { return tiles_.size(); }
  // At most `max_tiles` tiles (0: no cap), so memory and spill files are bounded whatever the
  // rasters' extent: cells that would need a new tile beyond the cap are dropped, and counted.
  void set_max_tiles(size_t max_tiles) { max_tiles_ = max_tiles; }
  size_t max_tiles() const { return max_tiles_; }
  // Times a raster's part was dropped for a tile beyond the cap.
  uint64_t tiles_refused() const { return tiles_refused_; }
  // Bytes of one tile's data (sum and weight).
  size_t tile_bytes() const { return TileBytes(); }
  // Bytes of tile data held in memory (spilled tiles are not counted).
  size_t memory_bytes() const;
  // Drops all data, removes the spill files written so far and resets spill_status(); spilling
  // stays enabled with the same directory and budget.
  void Clear();

  // The contents (not the configuration: cell size, tile size and blend are written only to be
  // checked, max_tiles and spilling not at all), for the vehicle's snapshot. Appends
  //   u32 tile_cells, f64 cell_m, u8 blend (0 mean, 1 average, 2 new_only),
  //   i64 col0, row0, col1, row1 (Bounds()), u64 tiles_refused, u32 tile count,
  // then per tile, sorted by ty then tx: i64 tx, i64 ty, u8 0 (data follows) or 1 (lost), and
  // for data the sum then the weight, each as a u32 byte count (tile_cells^2 * 4) and the raw
  // float32 cells row-major, all little-endian. Spilled tiles are read back from their files
  // one at a time without being brought into memory, so neither what is in memory nor the
  // recency order changes. An error (the spill file's own, with its path) if a spilled tile
  // cannot be read back; `w` then holds a partial state, to be discarded.
  Status SaveState(ByteWriter& w) const;
  // Replaces the contents with a state SaveState wrote, into a mosaic of the same cell size,
  // tile size and blend; max_tiles and spilling stay as this mosaic has them. With spilling on,
  // tiles beyond the budget are spilled as they are loaded, so memory_bytes() stays within the
  // budget plus the one tile being loaded. Renders and further rasters then give bit for bit
  // what they would have on the saved mosaic; a lost tile stays lost (see spill_status(), which
  // reports the first). False with r's error set (naming the field and its offset) when the
  // bytes do not decode, the configuration differs, or the state holds more tiles than
  // max_tiles(); the mosaic is then empty (Clear(), tiles_refused() 0).
  bool LoadState(ByteReader& r);

  // Turns on spilling: whenever the tiles in memory take more than `memory_budget_bytes`, the
  // least-recently-touched ones (added to or rendered) are written under `dir` and freed until
  // the rest fit, checked after each tile an AddRaster or Render touches, so memory_bytes() is
  // at most the budget between calls and one tile more during them (a budget below one tile
  // keeps no tile in memory between calls). Files go to a subdirectory of `dir` of this
  // mosaic's own (spill_dir()), so several mosaics may share `dir`; they are scratch, removed by
  // Clear and the destructor. Calling again changes the budget (the directory must not change).
  // An error if `dir` cannot be created or spilling is already on elsewhere.
  //
  // Not thread-safe: with spilling on, even the const Render moves tiles between disk and
  // memory, so no two calls may overlap. Without it the class behaves exactly as before.
  Status EnableSpill(const std::string& dir, size_t memory_budget_bytes);
  bool spill_enabled() const { return spill_ != nullptr; }
  // The directory this mosaic spills to (under EnableSpill's `dir`); empty when spilling is off.
  std::string spill_dir() const;

  // OK, or the first spill failure since EnableSpill or Clear (each is also logged once):
  //  - a tile file that was missing, short or failed its checks (magic, version, size,
  //    coordinates, CRC-32C) on reload: that tile is lost; it stays counted in tile_count(),
  //    renders as uncovered, and rasters that fall on it are dropped rather than blended into
  //    a tile that no longer holds its past;
  //  - a tile that could not be written (a full disk, a file size limit): it stays in memory,
  //    whole, and spilling pauses (the budget is no longer kept; spill_stats().writes_paused),
  //    tried again each time kSpillRetryTiles more tiles are in memory, and resumed (logged
  //    once) when a write succeeds. Files already written are never touched by a failed write.
  // The first failure stays here after spilling resumes, until Clear.
  Status spill_status() const;

  struct SpillStats {
    size_t spilled_tiles = 0;     // Tiles on disk only, now.
    size_t lost_tiles = 0;        // Tiles whose file could not be read back, now.
    uint64_t tile_writes = 0;     // Tile files written (a tile reloaded and unchanged is not
                                  // written again when it is evicted).
    uint64_t tile_reloads = 0;    // Tiles read back from disk.
    uint64_t write_failures = 0;  // Tile writes that failed (kept since EnableSpill).
    bool writes_paused = false;   // A write failed and none has succeeded since.
  };
  // After a failed tile write, how many more tiles must be in memory before spilling tries again.
  static constexpr size_t kSpillRetryTiles = 16;
  SpillStats spill_stats() const;
  size_t spilled_tile_count() const { return spill_stats().spilled_tiles; }

 private:
  enum class Residence : uint8_t { kMemory, kSpilled, kLost };
  struct Tile {
    cv::Mat sum;     // CV_32FC1, weighted sum of values; empty unless in memory.
    cv::Mat weight;  // CV_32FC1, sum of weights; empty unless in memory.
    Residence residence = Residence::kMemory;
    // In memory and changed since its spill file was written (or it has none).
    bool dirty = true;
    // Its place in the recency list while in memory with spilling on.
    std::list<uint64_t>::iterator lru;
  };
  struct Spill;  // Spilling's state, in the .cc.

  static uint64_t Key(int64_t tx, int64_t ty);
  // The tile to blend into, created or reloaded as needed; nullptr if it is lost.
  Tile* TileAt(int64_t tx, int64_t ty);
  // The tile in memory (reloaded if spilled), or nullptr if absent or lost. Logically const:
  // reloading changes where the data lives, never what it is; the tiles' storage and the
  // recency list are a cache.
  // A failure is also stored in `*status` (if non-null and still OK).
  const Tile* FindTile(int64_t tx, int64_t ty, Status* status = nullptr) const;
  // Marks `tile` (key `key`) most recently used, reloading it if spilled. False if it is lost.
  bool Touch(uint64_t key, Tile* tile, Status* status) const;
  // Spills least-recently-touched tiles until the ones in memory fit the budget.
  void EnforceBudget() const;
  // Calls fn(tile, src, dst) for each tile holding data in `box`: `src` is the part of the tile
  // inside the box (tile cells), `dst` the same cells in box coordinates. The first spill
  // failure met, if any.
  template <typename Fn>
  Status ForEachTileIn(const CellBox& box, Fn&& fn) const;
  Status WriteTile(uint64_t key, const Tile& tile) const;
  Status ReadTile(uint64_t key, Tile* tile) const;
  std::string TilePath(uint64_t key) const;
  void NoteFailure(const Status& status) const;
  size_t TileBytes() const;

  double cell_m_;
  int tile_cells_;
  Blend blend_;
  // Const methods reach tiles non-const through the unique_ptr only to move their data in and
  // out of memory (see FindTile); nothing else about a tile changes in a const method.
  std::unordered_map<uint64_t, std::unique_ptr<Tile>> tiles_;
  CellBox bounds_;
  size_t max_tiles_ = 0;
  uint64_t tiles_refused_ = 0;
  // Null while spilling is off. Const methods update it through the pointer: it is the
  // cache's bookkeeping (see FindTile).
  std::unique_ptr<Spill> spill_;
};

// Removes the spill folders under `dir` (fls_tiles_<pid>_<n>) left by processes that no longer
// run (killed before their destructors could), so a crash does not leave the disk filling up.
// Returns how many it removed. EnableSpill calls it.
size_t RemoveStaleSpillDirs(const std::string& dir);

// Floor and ceiling division for signed grid indices.
inline int64_t FloorDiv(int64_t a, int64_t b) {
  const int64_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}
inline int64_t CeilDiv(int64_t a, int64_t b) { return -FloorDiv(-a, b); }

}  // namespace fls
