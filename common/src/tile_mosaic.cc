#include "fls/common/tile_mosaic.h"

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cassert>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <opencv2/imgproc.hpp>
#include <span>
#include <unordered_set>
#include <utility>
#include <vector>

#include "fls/common/crc32c.h"
#include "fls/common/files.h"
#include "fls/common/log.h"

namespace fls {
namespace {

// Spill files hold raw float32 bytes and a header copied with memcpy: little-endian hosts only.
static_assert(std::endian::native == std::endian::little, "tile spill files assume little-endian");

constexpr uint32_t kSpillMagic = 0x54534C46;  // "FLST" as little-endian bytes.
constexpr uint32_t kSpillVersion = 1;
constexpr size_t kSpillHeaderBytes = 32;
constexpr size_t kSpillCrcOffset = 12;

int64_t TileXOf(uint64_t key) { return static_cast<int32_t>(static_cast<uint32_t>(key >> 32)); }
int64_t TileYOf(uint64_t key) { return static_cast<int32_t>(static_cast<uint32_t>(key)); }

std::string SpillPath(const std::string& dir, uint64_t key) {
  return dir + "/tile_" + std::to_string(TileXOf(key)) + "_" + std::to_string(TileYOf(key)) +
         ".bin";
}

std::span<const uint8_t> BytesOf(const cv::Mat& m) {
  assert(m.isContinuous() && m.type() == CV_32FC1);
  return {m.data, m.total() * m.elemSize()};
}

// CRC-32C of a tile file: the header without its CRC field, then the payload.
uint32_t SpillCrc(const uint8_t* header, const cv::Mat& sum, const cv::Mat& weight) {
  uint32_t crc = Crc32c({header, kSpillCrcOffset});
  crc = Crc32c({header + kSpillCrcOffset + 4, kSpillHeaderBytes - kSpillCrcOffset - 4}, crc);
  crc = Crc32c(BytesOf(sum), crc);
  return Crc32c(BytesOf(weight), crc);
}

// A tile's residence and the blend in SaveState's format, fixed apart from the enums' order.
constexpr uint8_t kStateTileData = 0;
constexpr uint8_t kStateTileLost = 1;
// tx, ty and the residence: what the smallest (lost) tile takes in a state.
constexpr size_t kStateMinTileBytes = 8 + 8 + 1;

uint8_t BlendCode(Blend blend) {
  switch (blend) {
    case Blend::kMean:
      return 0;
    case Blend::kAverage:
      return 1;
    case Blend::kNewOnly:
      return 2;
  }
  return 0;
}

std::string BlendCodeName(uint8_t code) {
  constexpr const char* kNames[] = {"mean", "average", "new_only"};
  return code < std::size(kNames) ? kNames[code] : "code " + std::to_string(code);
}

std::string TileName(uint64_t key) {
  return "tile (" + std::to_string(TileXOf(key)) + ", " + std::to_string(TileYOf(key)) + ")";
}

Status LostTile(uint64_t key) {
  return Status::NotFound(TileName(key) + " was lost when its spill file could not be read back");
}

template <typename T>
void Put(uint8_t* header, size_t offset, T v) {
  std::memcpy(header + offset, &v, sizeof(T));
}
template <typename T>
T Get(const uint8_t* header, size_t offset) {
  T v;
  std::memcpy(&v, header + offset, sizeof(T));
  return v;
}

}  // namespace

struct TileMosaic::Spill {
  std::string parent;  // EnableSpill's `dir`.
  std::string dir;     // This mosaic's own directory under it.
  size_t budget_bytes = 0;
  // Keys of the tiles in memory, most recently touched first.
  std::list<uint64_t> lru;
  // Keys of the tiles with a file under `dir` written by this mosaic.
  std::unordered_set<uint64_t> files;
  Status status;
  // After a failed write, spilling waits until this many tiles are in memory (see EnforceBudget).
  size_t retry_at_tiles = 0;
  uint64_t failures_in_a_row = 0;
  SpillStats stats;

  Spill() = default;
  Spill(const Spill&) = delete;
  Spill& operator=(const Spill&) = delete;
  ~Spill() {
    RemoveFiles();
    std::error_code ec;
    std::filesystem::remove(dir, ec);  // Only if empty: never anything this mosaic did not write.
  }

  void RemoveFiles() {
    for (const uint64_t key : files) {
      std::error_code ec;
      std::filesystem::remove(SpillPath(dir, key), ec);
      if (ec)
        spdlog::warn("tile mosaic: cannot remove spill file {}: {}", SpillPath(dir, key),
                     ec.message());
    }
    files.clear();
  }
};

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

TileMosaic::TileMosaic(TileMosaic&&) noexcept = default;
TileMosaic& TileMosaic::operator=(TileMosaic&&) noexcept = default;
TileMosaic::~TileMosaic() = default;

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

size_t TileMosaic::TileBytes() const {
  return 2 * static_cast<size_t>(tile_cells_) * tile_cells_ * sizeof(float);
}

TileMosaic::Tile* TileMosaic::TileAt(int64_t tx, int64_t ty) {
  const uint64_t key = Key(tx, ty);
  auto& slot = tiles_[key];
  if (!slot) {
    slot = std::make_unique<Tile>();
    slot->sum = cv::Mat::zeros(tile_cells_, tile_cells_, CV_32FC1);
    slot->weight = cv::Mat::zeros(tile_cells_, tile_cells_, CV_32FC1);
    if (spill_) slot->lru = spill_->lru.insert(spill_->lru.begin(), key);
    return slot.get();
  }
  return Touch(key, slot.get(), nullptr) ? slot.get() : nullptr;
}

const TileMosaic::Tile* TileMosaic::FindTile(int64_t tx, int64_t ty, Status* status) const {
  const uint64_t key = Key(tx, ty);
  const auto it = tiles_.find(key);
  if (it == tiles_.end()) return nullptr;
  return Touch(key, it->second.get(), status) ? it->second.get() : nullptr;
}

bool TileMosaic::Touch(uint64_t key, Tile* tile, Status* status) const {
  switch (tile->residence) {
    case Residence::kMemory:
      if (spill_) spill_->lru.splice(spill_->lru.begin(), spill_->lru, tile->lru);
      return true;
    case Residence::kLost:
      // Without spilling too: a restored state may hold a tile lost before it was saved.
      if (status && status->ok()) *status = LostTile(key);
      return false;
    case Residence::kSpilled:
      break;
  }
  assert(spill_);
  --spill_->stats.spilled_tiles;
  const Status read = ReadTile(key, tile);
  if (!read.ok()) {
    tile->residence = Residence::kLost;
    ++spill_->stats.lost_tiles;
    NoteFailure(read.WithContext("tile mosaic: tile (" + std::to_string(TileXOf(key)) + ", " +
                                 std::to_string(TileYOf(key)) +
                                 ") is lost and will render as uncovered"));
    if (status && status->ok()) *status = read;
    return false;
  }
  tile->residence = Residence::kMemory;
  tile->dirty = false;  // Its file still matches it.
  tile->lru = spill_->lru.insert(spill_->lru.begin(), key);
  ++spill_->stats.tile_reloads;
  return true;
}

void TileMosaic::EnforceBudget() const {
  if (!spill_) return;
  // Paused by a failed write (a full disk): try again only once the mosaic has grown by
  // kSpillRetryTiles tiles, so a disk that stays full costs one failed write per that many new
  // tiles, not one per tile touched.
  if (spill_->stats.writes_paused && spill_->lru.size() < spill_->retry_at_tiles) return;
  const size_t tile_bytes = TileBytes();
  while (!spill_->lru.empty() && spill_->lru.size() * tile_bytes > spill_->budget_bytes) {
    const uint64_t key = spill_->lru.back();
    Tile* tile = tiles_.at(key).get();
    assert(tile->residence == Residence::kMemory);
    if (tile->dirty) {
      const Status st = WriteTile(key, *tile);
      if (!st.ok()) {
        // The tile stays in memory, whole; its older file, if any, is untouched (WriteTile
        // writes through a temporary file), and it is not read while the tile is in memory.
        ++spill_->stats.write_failures;
        ++spill_->failures_in_a_row;
        spill_->retry_at_tiles = spill_->lru.size() + kSpillRetryTiles;
        if (!spill_->stats.writes_paused) {
          spill_->stats.writes_paused = true;
          NoteFailure(st.WithContext(
              "tile mosaic: spilling paused, tiles stay in memory beyond the budget (retried "
              "every " +
              std::to_string(kSpillRetryTiles) + " new tiles); free space under " +
              spill_->parent));
        }
        return;
      }
      if (spill_->stats.writes_paused) {
        spdlog::info("tile mosaic: spilling resumed under {} after {} failed tile writes",
                     spill_->parent, spill_->failures_in_a_row);
        spill_->stats.writes_paused = false;
      }
      spill_->failures_in_a_row = 0;
      ++spill_->stats.tile_writes;
    }
    tile->sum.release();
    tile->weight.release();
    tile->residence = Residence::kSpilled;
    tile->dirty = false;
    spill_->lru.pop_back();
    ++spill_->stats.spilled_tiles;
  }
}

std::string TileMosaic::TilePath(uint64_t key) const {
  return spill_ ? SpillPath(spill_->dir, key) : std::string();
}

Status TileMosaic::WriteTile(uint64_t key, const Tile& tile) const {
  uint8_t header[kSpillHeaderBytes] = {};
  Put<uint32_t>(header, 0, kSpillMagic);
  Put<uint32_t>(header, 4, kSpillVersion);
  Put<uint32_t>(header, 8, static_cast<uint32_t>(tile_cells_));
  Put<int64_t>(header, 16, TileXOf(key));
  Put<int64_t>(header, 24, TileYOf(key));
  Put<uint32_t>(header, kSpillCrcOffset, SpillCrc(header, tile.sum, tile.weight));

  // Through a temporary file and a rename: a failed rewrite leaves the old file whole.
  const std::string path = TilePath(key);
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return Status::IoError(tmp + ": cannot create spill file: " + std::strerror(errno));
    out.write(reinterpret_cast<const char*>(header), sizeof(header));
    for (const cv::Mat* m : {&tile.sum, &tile.weight}) {
      const auto bytes = BytesOf(*m);
      out.write(reinterpret_cast<const char*>(bytes.data()),
                static_cast<std::streamsize>(bytes.size()));
    }
    out.flush();
    if (!out) {
      const std::string why = std::strerror(errno);
      std::error_code ignored;
      std::filesystem::remove(tmp, ignored);
      return Status::IoError(tmp + ": spill write failed: " + why);
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    return Status::IoError(path + ": cannot rename spill file into place: " + ec.message());
  }
  spill_->files.insert(key);
  return Status::Ok();
}

Status TileMosaic::ReadTile(uint64_t key, Tile* tile) const {
  const std::string path = TilePath(key);
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound(path + ": cannot open spill file: " + std::strerror(errno));
  uint8_t header[kSpillHeaderBytes];
  in.read(reinterpret_cast<char*>(header), sizeof(header));
  if (in.gcount() != static_cast<std::streamsize>(sizeof(header))) {
    return Status::Corruption(path + ": spill file is " + std::to_string(in.gcount()) +
                              " bytes, shorter than its " + std::to_string(sizeof(header)) +
                              "-byte header");
  }
  if (Get<uint32_t>(header, 0) != kSpillMagic) {
    return Status::Corruption(path + ": not a tile spill file (bad magic at byte 0)");
  }
  if (Get<uint32_t>(header, 4) != kSpillVersion) {
    return Status::Corruption(path + ": spill file version " +
                              std::to_string(Get<uint32_t>(header, 4)) + " at byte 4, expected " +
                              std::to_string(kSpillVersion));
  }
  if (Get<uint32_t>(header, 8) != static_cast<uint32_t>(tile_cells_)) {
    return Status::Corruption(path + ": spill file holds tiles of " +
                              std::to_string(Get<uint32_t>(header, 8)) +
                              " cells (byte 8), this mosaic's are " + std::to_string(tile_cells_));
  }
  if (Get<int64_t>(header, 16) != TileXOf(key) || Get<int64_t>(header, 24) != TileYOf(key)) {
    return Status::Corruption(path + ": spill file holds tile (" +
                              std::to_string(Get<int64_t>(header, 16)) + ", " +
                              std::to_string(Get<int64_t>(header, 24)) + ") at byte 16");
  }
  cv::Mat sum(tile_cells_, tile_cells_, CV_32FC1);
  cv::Mat weight(tile_cells_, tile_cells_, CV_32FC1);
  for (cv::Mat* m : {&sum, &weight}) {
    const auto bytes = BytesOf(*m);
    in.read(reinterpret_cast<char*>(m->data), static_cast<std::streamsize>(bytes.size()));
    if (in.gcount() != static_cast<std::streamsize>(bytes.size())) {
      return Status::Corruption(path + ": spill file is truncated, expected " +
                                std::to_string(kSpillHeaderBytes + TileBytes()) + " bytes");
    }
  }
  if (in.peek() != std::char_traits<char>::eof()) {
    return Status::Corruption(path + ": spill file is longer than the " +
                              std::to_string(kSpillHeaderBytes + TileBytes()) + " bytes expected");
  }
  const uint32_t stored = Get<uint32_t>(header, kSpillCrcOffset);
  const uint32_t computed = SpillCrc(header, sum, weight);
  if (stored != computed) {
    return Status::Corruption(path + ": spill file fails its CRC-32C (stored " +
                              std::to_string(stored) + " at byte 12, computed " +
                              std::to_string(computed) + "); the storage under it may be failing");
  }
  tile->sum = std::move(sum);
  tile->weight = std::move(weight);
  return Status::Ok();
}

void TileMosaic::NoteFailure(const Status& status) const {
  spdlog::error("{}", status.message());
  if (spill_->status.ok()) spill_->status = status;
}

size_t RemoveStaleSpillDirs(const std::string& dir) {
  namespace fs = std::filesystem;
  size_t removed = 0;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    constexpr std::string_view kPrefix = "fls_tiles_";
    if (name.rfind(kPrefix, 0) != 0 || !it->is_directory(ec)) continue;
    // fls_tiles_<pid>_<n>: stale when no process has that pid (one that does may be another
    // process reusing it; then the folder waits for the next sweep).
    const std::string rest = name.substr(kPrefix.size());
    const size_t underscore = rest.find('_');
    if (underscore == std::string::npos || underscore == 0) continue;
    const std::string pid_text = rest.substr(0, underscore);
    if (pid_text.find_first_not_of("0123456789") != std::string::npos) continue;
    const long pid = std::strtol(pid_text.c_str(), nullptr, 10);
    if (pid <= 0 || pid == ::getpid()) continue;
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;
    std::error_code rm;
    fs::remove_all(it->path(), rm);
    if (!rm) ++removed;
  }
  return removed;
}

Status TileMosaic::EnableSpill(const std::string& dir, size_t memory_budget_bytes) {
  if (spill_) {
    if (dir != spill_->parent) {
      return Status::InvalidArgument("tile mosaic already spills under " + spill_->parent +
                                     ", cannot switch to " + dir);
    }
    spill_->budget_bytes = memory_budget_bytes;
    EnforceBudget();
    return Status::Ok();
  }
  Status st = EnsureDirectory(dir);
  if (!st.ok()) return st.WithContext("tile spill directory");
  RemoveStaleSpillDirs(dir);
  // A directory of this mosaic's own, so mosaics and processes sharing `dir` never collide.
  static std::atomic<uint64_t> next_id{0};
  std::string own;
  for (;;) {
    own = dir + "/fls_tiles_" + std::to_string(::getpid()) + "_" + std::to_string(next_id++);
    std::error_code ec;
    if (std::filesystem::create_directory(own, ec)) break;
    if (ec) return Status::IoError(own + ": cannot create tile spill directory: " + ec.message());
  }
  auto spill = std::make_unique<Spill>();
  spill->parent = dir;
  spill->dir = own;
  spill->budget_bytes = memory_budget_bytes;
  uint64_t lost_key = 0;
  for (auto& [key, tile] : tiles_) {
    if (tile->residence == Residence::kLost) {  // Restored as lost without spilling.
      if (spill->stats.lost_tiles++ == 0) lost_key = key;
      continue;
    }
    tile->lru = spill->lru.insert(spill->lru.end(), key);
    tile->dirty = true;
  }
  if (spill->stats.lost_tiles > 0) spill->status = LostTile(lost_key);
  spill_ = std::move(spill);
  EnforceBudget();
  return Status::Ok();
}

std::string TileMosaic::spill_dir() const { return spill_ ? spill_->dir : std::string(); }

Status TileMosaic::spill_status() const { return spill_ ? spill_->status : Status::Ok(); }

TileMosaic::SpillStats TileMosaic::spill_stats() const {
  return spill_ ? spill_->stats : SpillStats{};
}

void TileMosaic::AddRaster(int64_t col0, int64_t row0, const cv::Mat& values, const cv::Mat& mask,
                           float weight) {
  assert(values.type() == CV_8UC1 || values.type() == CV_32FC1);
  assert(mask.empty() || (mask.type() == CV_8UC1 && mask.size() == values.size()));
  if (values.empty()) return;
  const bool eight_bit = values.type() == CV_8UC1;
  const int64_t t = tile_cells_;
  const int64_t col1 = col0 + values.cols;
  const int64_t row1 = row0 + values.rows;
  const cv::Rect tight =
      mask.empty() ? cv::Rect(0, 0, values.cols, values.rows) : cv::boundingRect(mask);
  const CellBox tight_box{col0 + tight.x, row0 + tight.y, col0 + tight.x + tight.width,
                          row0 + tight.y + tight.height};
  CellBox added;
  for (int64_t ty = FloorDiv(row0, t); ty * t < row1; ++ty) {
    for (int64_t tx = FloorDiv(col0, t); tx * t < col1; ++tx) {
      // Overlap of the raster with this tile, in grid cells.
      const int64_t c0 = std::max(col0, tx * t), c1 = std::min(col1, (tx + 1) * t);
      const int64_t r0 = std::max(row0, ty * t), r1 = std::min(row1, (ty + 1) * t);
      // Skip tiles the mask leaves empty, so none is allocated for nothing.
      const cv::Rect src(static_cast<int>(c0 - col0), static_cast<int>(r0 - row0),
                         static_cast<int>(c1 - c0), static_cast<int>(r1 - r0));
      if (!mask.empty() && cv::countNonZero(mask(src)) == 0) continue;
      if (max_tiles_ > 0 && tiles_.size() >= max_tiles_ && !tiles_.count(Key(tx, ty))) {
        ++tiles_refused_;  // A new tile beyond the cap: these cells are dropped.
        continue;
      }
      Tile* tile_ptr = TileAt(tx, ty);
      if (!tile_ptr) continue;  // Lost: blending into it would pass a part for the whole.
      Tile& tile = *tile_ptr;
      tile.dirty = true;
      const cv::Rect dst(static_cast<int>(c0 - tx * t), static_cast<int>(r0 - ty * t), src.width,
                         src.height);
      for (int y = 0; y < src.height; ++y) {
        const uint8_t* v8 = eight_bit ? values.ptr<uint8_t>(src.y + y) + src.x : nullptr;
        const float* vf = eight_bit ? nullptr : values.ptr<float>(src.y + y) + src.x;
        const uint8_t* m = mask.empty() ? nullptr : mask.ptr<uint8_t>(src.y + y) + src.x;
        float* s = tile.sum.ptr<float>(dst.y + y) + dst.x;
        float* w = tile.weight.ptr<float>(dst.y + y) + dst.x;
        if (blend_ == Blend::kMean) {
          // The common case, branch-free so it vectorises: masked-out cells add zero.
          if (eight_bit && m) {
            for (int x = 0; x < src.width; ++x) {
              const float in = m[x] ? weight : 0.0f;
              s[x] += in * static_cast<float>(v8[x]);
              w[x] += in;
            }
          } else {
            for (int x = 0; x < src.width; ++x) {
              const float in = !m || m[x] ? weight : 0.0f;
              s[x] += in * (eight_bit ? static_cast<float>(v8[x]) : vf[x]);
              w[x] += in;
            }
          }
          continue;
        }
        for (int x = 0; x < src.width; ++x) {
          if (m && m[x] == 0) continue;
          const float v = eight_bit ? static_cast<float>(v8[x]) : vf[x];
          if (blend_ == Blend::kAverage) {
            // Mean of the mosaic's value and the new one, kept normalised (weight 1).
            s[x] = w[x] > 0 ? 0.5f * (s[x] / w[x] + v) : v;
            w[x] = 1.0f;
          } else if (w[x] <= 0) {  // kNewOnly.
            s[x] = v;
            w[x] = 1.0f;
          }
        }
      }
      added = added.Union(tight_box.Intersect({c0, r0, c1, r1}));
      EnforceBudget();  // This tile is the most recent: spilled last.
    }
  }
  if (added.empty()) return;
  bounds_ = bounds_.Union(added);
}

void TileMosaic::Render(const CellBox& box, cv::Mat* values, cv::Mat* alpha) const {
  (void)RenderChecked(box, values, alpha);  // Failures are also kept in spill_status().
}

template <typename Fn>
Status TileMosaic::ForEachTileIn(const CellBox& box, Fn&& fn) const {
  Status status;
  const int64_t t = tile_cells_;
  for (int64_t ty = FloorDiv(box.row0, t); ty * t < box.row1; ++ty) {
    for (int64_t tx = FloorDiv(box.col0, t); tx * t < box.col1; ++tx) {
      const Tile* tile = FindTile(tx, ty, &status);
      if (!tile) continue;
      const int64_t c0 = std::max(box.col0, tx * t), c1 = std::min(box.col1, (tx + 1) * t);
      const int64_t r0 = std::max(box.row0, ty * t), r1 = std::min(box.row1, (ty + 1) * t);
      const cv::Rect src(static_cast<int>(c0 - tx * t), static_cast<int>(r0 - ty * t),
                         static_cast<int>(c1 - c0), static_cast<int>(r1 - r0));
      const cv::Rect dst(static_cast<int>(c0 - box.col0), static_cast<int>(r0 - box.row0),
                         src.width, src.height);
      fn(*tile, src, dst);
      EnforceBudget();  // Done with this tile: it may go back to disk.
    }
  }
  return status;
}

Status TileMosaic::RenderChecked(const CellBox& box, cv::Mat* values, cv::Mat* alpha) const {
  assert(!box.empty());
  *values = cv::Mat::zeros(static_cast<int>(box.height()), static_cast<int>(box.width()), CV_8UC1);
  *alpha = cv::Mat::zeros(values->size(), CV_8UC1);
  return ForEachTileIn(box, [&](const Tile& tile, const cv::Rect& src, const cv::Rect& dst) {
    for (int y = 0; y < src.height; ++y) {
      const float* s = tile.sum.ptr<float>(src.y + y) + src.x;
      const float* w = tile.weight.ptr<float>(src.y + y) + src.x;
      uint8_t* v = values->ptr<uint8_t>(dst.y + y) + dst.x;
      uint8_t* a = alpha->ptr<uint8_t>(dst.y + y) + dst.x;
      // Branch-free so it vectorises: the mean rounded half up (as lround for these
      // non-negative values), 0 where nothing fell.
      for (int x = 0; x < src.width; ++x) {
        const bool covered = w[x] > 0.0f;
        const float mean = s[x] / (covered ? w[x] : 1.0f);
        v[x] = covered ? static_cast<uint8_t>(std::clamp(mean, 0.0f, 255.0f) + 0.5f) : 0;
        a[x] = covered ? 255 : 0;
      }
    }
  });
}

Status TileMosaic::RenderSums(const CellBox& box, cv::Mat* sum, cv::Mat* weight) const {
  assert(!box.empty());
  *sum = cv::Mat::zeros(static_cast<int>(box.height()), static_cast<int>(box.width()), CV_32FC1);
  *weight = cv::Mat::zeros(sum->size(), CV_32FC1);
  return ForEachTileIn(box, [&](const Tile& tile, const cv::Rect& src, const cv::Rect& dst) {
    tile.sum(src).copyTo((*sum)(dst));
    tile.weight(src).copyTo((*weight)(dst));
  });
}

size_t TileMosaic::memory_bytes() const {
  return (spill_ ? spill_->lru.size() : tiles_.size()) * TileBytes();
}

void TileMosaic::Clear() {
  tiles_.clear();
  bounds_ = {};
  if (spill_) {
    spill_->RemoveFiles();
    spill_->lru.clear();
    spill_->status = Status::Ok();
    spill_->stats.writes_paused = false;
    spill_->retry_at_tiles = 0;
    spill_->failures_in_a_row = 0;
    spill_->stats.spilled_tiles = 0;
    spill_->stats.lost_tiles = 0;
  }
}

Status TileMosaic::SaveState(ByteWriter& w) const {
  std::vector<uint64_t> keys;
  keys.reserve(tiles_.size());
  for (const auto& [key, tile] : tiles_) keys.push_back(key);
  std::sort(keys.begin(), keys.end(), [](uint64_t a, uint64_t b) {
    return std::pair(TileYOf(a), TileXOf(a)) < std::pair(TileYOf(b), TileXOf(b));
  });
  assert(keys.size() <= UINT32_MAX && TileBytes() / 2 <= UINT32_MAX);

  w.U32(static_cast<uint32_t>(tile_cells_));
  w.F64(cell_m_);
  w.U8(BlendCode(blend_));
  w.I64(bounds_.col0);
  w.I64(bounds_.row0);
  w.I64(bounds_.col1);
  w.I64(bounds_.row1);
  w.U64(tiles_refused_);
  w.U32(static_cast<uint32_t>(keys.size()));
  w.Reserve(keys.size() * (TileBytes() + 32));
  Tile spilled;  // A spilled tile's data, read back for the copy only.
  for (const uint64_t key : keys) {
    const Tile& tile = *tiles_.at(key);
    w.I64(TileXOf(key));
    w.I64(TileYOf(key));
    if (tile.residence == Residence::kLost) {
      w.U8(kStateTileLost);
      continue;
    }
    const Tile* data = &tile;
    if (tile.residence == Residence::kSpilled) {
      const Status st = ReadTile(key, &spilled);
      if (!st.ok()) {
        return st.WithContext("tile mosaic state: cannot save spilled " + TileName(key));
      }
      data = &spilled;
    }
    w.U8(kStateTileData);
    w.Bytes(BytesOf(data->sum));
    w.Bytes(BytesOf(data->weight));
  }
  return Status::Ok();
}

bool TileMosaic::LoadState(ByteReader& r) {
  Clear();  // Frees what is in memory first, so the budget holds during the load.
  tiles_refused_ = 0;
  const auto fail = [this] {
    Clear();
    tiles_refused_ = 0;
    return false;
  };

  const size_t config_at = r.offset();
  uint32_t tile_cells = 0;
  double cell_m = 0.0;
  uint8_t blend = 0;
  if (!r.U32(&tile_cells, "mosaic tile_cells") || !r.F64(&cell_m, "mosaic cell_m") ||
      !r.U8(&blend, "mosaic blend")) {
    return fail();
  }
  if (tile_cells != static_cast<uint32_t>(tile_cells_)) {
    r.FailAt(config_at, "mosaic state has tiles of " + std::to_string(tile_cells) +
                            " cells, this mosaic's are " + std::to_string(tile_cells_));
    return fail();
  }
  if (cell_m != cell_m_) {
    r.FailAt(config_at + 4,
             fmt::format("mosaic state has a cell size of {} m, this mosaic's is {} m", cell_m,
                         cell_m_));
    return fail();
  }
  if (blend != BlendCode(blend_)) {
    r.FailAt(config_at + 12, "mosaic state was blended by " + BlendCodeName(blend) +
                                 ", this mosaic blends by " + BlendCodeName(BlendCode(blend_)));
    return fail();
  }

  const size_t bounds_at = r.offset();
  CellBox bounds;
  uint64_t refused = 0;
  uint32_t count = 0;
  if (!r.I64(&bounds.col0, "mosaic bounds") || !r.I64(&bounds.row0, "mosaic bounds") ||
      !r.I64(&bounds.col1, "mosaic bounds") || !r.I64(&bounds.row1, "mosaic bounds") ||
      !r.U64(&refused, "mosaic tiles_refused") ||
      !r.Count(&count, kStateMinTileBytes, "mosaic tile count")) {
    return fail();
  }
  // Bounds() is either the default box or a non-empty one.
  if (bounds.empty() &&
      (bounds.col0 != 0 || bounds.row0 != 0 || bounds.col1 != 0 || bounds.row1 != 0)) {
    r.FailAt(bounds_at, "mosaic bounds [" + std::to_string(bounds.col0) + ", " +
                            std::to_string(bounds.col1) + ") x [" + std::to_string(bounds.row0) +
                            ", " + std::to_string(bounds.row1) + ") are empty but not zero");
    return fail();
  }
  if (max_tiles_ > 0 && count > max_tiles_) {
    r.FailAt(r.offset() - 4, "mosaic state holds " + std::to_string(count) +
                                 " tiles, more than this mosaic's cap of " +
                                 std::to_string(max_tiles_) + " (set_max_tiles)");
    return fail();
  }

  const size_t matrix_bytes = TileBytes() / 2;
  bool first = true;
  std::pair<int64_t, int64_t> last;  // (ty, tx) of the tile before.
  for (uint32_t i = 0; i < count; ++i) {
    const size_t tile_at = r.offset();
    int64_t tx = 0, ty = 0;
    uint8_t residence = 0;
    if (!r.I64(&tx, "mosaic tile x") || !r.I64(&ty, "mosaic tile y") ||
        !r.U8(&residence, "mosaic tile residence")) {
      return fail();
    }
    const std::string name =
        "tile " + std::to_string(i) + " (" + std::to_string(tx) + ", " + std::to_string(ty) + ")";
    // Keys hold 32-bit tile coordinates; order also rules out a tile given twice.
    if (tx < INT32_MIN || tx > INT32_MAX || ty < INT32_MIN || ty > INT32_MAX) {
      r.FailAt(tile_at, "mosaic state " + name + " is beyond the 32-bit tile grid");
      return fail();
    }
    if (!first && std::pair(ty, tx) <= last) {
      r.FailAt(tile_at, "mosaic state " + name + " is out of order (tiles go by y, then x)");
      return fail();
    }
    first = false;
    last = {ty, tx};
    const uint64_t key = Key(tx, ty);
    if (residence == kStateTileLost) {
      auto tile = std::make_unique<Tile>();
      tile->residence = Residence::kLost;
      tile->dirty = false;
      tiles_[key] = std::move(tile);
      if (spill_) {
        ++spill_->stats.lost_tiles;
        if (spill_->status.ok()) {
          NoteFailure(LostTile(key).WithContext("tile mosaic: restored state"));
        }
      }
      continue;
    }
    if (residence != kStateTileData) {
      r.FailAt(tile_at + 16, "mosaic state " + name + " has residence " +
                                 std::to_string(residence) + ", not 0 (data) or 1 (lost)");
      return fail();
    }
    // A u32 byte count and one matrix's cells, which must fill a tile.
    const auto read_cells = [&](std::span<const uint8_t>* bytes, const char* what) {
      const size_t at = r.offset();
      if (!r.BytesView(bytes, what)) return false;
      if (bytes->size() == matrix_bytes) return true;
      return r.FailAt(at, "mosaic state " + name + ": " + what + " holds " +
                              std::to_string(bytes->size()) + " bytes, expected " +
                              std::to_string(matrix_bytes) + " (" + std::to_string(tile_cells_) +
                              " x " + std::to_string(tile_cells_) + " float32)");
    };
    std::span<const uint8_t> sum, weight;
    if (!read_cells(&sum, "mosaic tile sum") || !read_cells(&weight, "mosaic tile weight")) {
      return fail();
    }
    auto tile = std::make_unique<Tile>();
    tile->sum = cv::Mat(tile_cells_, tile_cells_, CV_32FC1);
    tile->weight = cv::Mat(tile_cells_, tile_cells_, CV_32FC1);
    std::memcpy(tile->sum.data, sum.data(), matrix_bytes);
    std::memcpy(tile->weight.data, weight.data(), matrix_bytes);
    tile->residence = Residence::kMemory;
    tile->dirty = true;  // No file holds it yet.
    if (spill_) tile->lru = spill_->lru.insert(spill_->lru.begin(), key);
    tiles_[key] = std::move(tile);
    EnforceBudget();
  }
  bounds_ = bounds;
  tiles_refused_ = refused;
  return true;
}

}  // namespace fls
