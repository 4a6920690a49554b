// Saving and restoring a tile mosaic for the vehicle's snapshot: a restored mosaic must render
// and blend bit for bit as the saved one, spilled tiles included, within the memory budget, and
// damaged or mismatched states must be refused leaving the mosaic empty.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "fls/common/byte_codec.h"
#include "fls/common/tile_mosaic.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

namespace fs = std::filesystem;

constexpr int kTileCells = 16;
constexpr size_t kTileBytes = 2 * kTileCells * kTileCells * sizeof(float);
// tile_cells, cell_m, blend, bounds, tiles_refused: where the tile count starts.
constexpr size_t kTileCountAt = 4 + 8 + 1 + 4 * 8 + 8;
constexpr size_t kFirstTileAt = kTileCountAt + 4;

// Random rasters over about 9 x 6 tiles, some crossing negative coordinates: a few 8-bit, most
// float, with random masks and weights, so sums and weights take arbitrary float values.
void AddRandomRasters(uint32_t seed, int count, std::vector<TileMosaic*> mosaics) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> size(1, 40);
  std::uniform_int_distribution<int64_t> col(-60, 80), row(-40, 50);
  std::uniform_real_distribution<float> value(-20.0f, 280.0f), weight(0.25f, 3.0f);
  for (int i = 0; i < count; ++i) {
    const int rows = size(rng), cols = size(rng);
    cv::Mat values(rows, cols, CV_32FC1);
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < cols; ++c) values.at<float>(r, c) = value(rng);
    }
    if (rng() % 4 == 0) values.convertTo(values, CV_8UC1);
    cv::Mat mask;
    if (rng() % 3 != 0) {
      mask = cv::Mat(rows, cols, CV_8UC1);
      for (int r = 0; r < rows; ++r) {
        for (int c = 0; c < cols; ++c) mask.at<uint8_t>(r, c) = rng() % 3 == 0 ? 0 : 255;
      }
    }
    const int64_t col0 = col(rng), row0 = row(rng);
    const float w = weight(rng);
    for (TileMosaic* m : mosaics) m->AddRaster(col0, row0, values, mask, w);
  }
}

bool BitEqual(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && a.isContinuous() && b.isContinuous() &&
         std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

// Expects `m` to hold what `ref` holds: the same bounds, tiles and refusals, and over a box wider
// than the data the same rendered values and alpha and the same raw sums and weights bit for bit.
void ExpectSameContent(const TileMosaic& ref, const TileMosaic& m) {
  const CellBox b = ref.Bounds();
  ASSERT_EQ(b.col0, m.Bounds().col0);
  ASSERT_EQ(b.row0, m.Bounds().row0);
  ASSERT_EQ(b.col1, m.Bounds().col1);
  ASSERT_EQ(b.row1, m.Bounds().row1);
  EXPECT_EQ(ref.tile_count(), m.tile_count());
  EXPECT_EQ(ref.tiles_refused(), m.tiles_refused());
  if (b.empty()) return;
  const CellBox box{b.col0 - 3, b.row0 - 3, b.col1 + 3, b.row1 + 3};
  cv::Mat rv, ra, v, a;
  ASSERT_OK(ref.RenderChecked(box, &rv, &ra));
  ASSERT_OK(m.RenderChecked(box, &v, &a));
  EXPECT_TRUE(BitEqual(rv, v)) << "values differ";
  EXPECT_TRUE(BitEqual(ra, a)) << "alpha differs";
  cv::Mat rs, rw, s, w;
  ASSERT_OK(ref.RenderSums(box, &rs, &rw));
  ASSERT_OK(m.RenderSums(box, &s, &w));
  EXPECT_TRUE(BitEqual(rs, s)) << "sums differ";
  EXPECT_TRUE(BitEqual(rw, w)) << "weights differ";
}

std::vector<uint8_t> Save(const TileMosaic& m) {
  ByteWriter w;
  EXPECT_OK(m.SaveState(w));
  return w.Take();
}

// LoadState over all of `bytes`, which must use them all.
bool Load(TileMosaic& m, std::span<const uint8_t> bytes, std::string* error = nullptr) {
  ByteReader r(bytes);
  const bool ok = m.LoadState(r);
  if (error) *error = r.error();
  EXPECT_EQ(ok, r.ok()) << r.error();
  if (ok) {
    EXPECT_EQ(r.remaining(), 0u);
  }
  return ok;
}

void PutU32(std::vector<uint8_t>& b, size_t at, uint32_t v) { std::memcpy(&b.at(at), &v, 4); }

// One tile of constant `value` at tile (tx, ty).
void AddTile(TileMosaic& m, int64_t tx, int64_t ty, int value) {
  m.AddRaster(tx * kTileCells, ty * kTileCells,
              cv::Mat(kTileCells, kTileCells, CV_8UC1, cv::Scalar(value)), cv::Mat());
}

TEST(TileMosaicState, ARestoredMosaicRendersAndBlendsAsTheOriginal) {
  for (const Blend blend : {Blend::kMean, Blend::kAverage, Blend::kNewOnly}) {
    SCOPED_TRACE(static_cast<int>(blend));
    TileMosaic original(0.5, kTileCells, blend);
    original.set_max_tiles(30);  // Fewer than the rasters reach, so tiles_refused is saved too.
    AddRandomRasters(1234, 200, {&original});
    ASSERT_GT(original.tiles_refused(), 0u);
    const std::vector<uint8_t> state = Save(original);

    TileMosaic restored(0.5, kTileCells, blend);
    restored.set_max_tiles(30);
    ASSERT_TRUE(Load(restored, state));
    ExpectSameContent(original, restored);
    EXPECT_EQ(Save(restored), state);

    // The same rasters afterwards blend identically into both.
    AddRandomRasters(99, 100, {&original, &restored});
    ExpectSameContent(original, restored);
  }
}

TEST(TileMosaicState, TheStateIsTheSameWhateverOrderTheTilesWereMadeIn) {
  TileMosaic forward(1.0, kTileCells), backward(1.0, kTileCells);
  for (int i = 0; i < 40; ++i) AddTile(forward, i % 7 - 3, i / 7 - 2, 10 + i);
  for (int i = 39; i >= 0; --i) AddTile(backward, i % 7 - 3, i / 7 - 2, 10 + i);
  EXPECT_EQ(Save(forward), Save(backward));
}

TEST(TileMosaicState, SpilledTilesAreSavedAndARestoreKeepsWithinTheBudget) {
  const std::string dir = test::TempDir("state_spill");
  TileMosaic ref(0.5, kTileCells);
  TileMosaic original(0.5, kTileCells);
  ASSERT_OK(original.EnableSpill(dir, 3 * kTileBytes));
  AddRandomRasters(5, 150, {&ref, &original});
  ASSERT_GT(original.spilled_tile_count(), original.tile_count() / 2);

  // Saving reads spilled tiles without moving any tile in or out of memory.
  const size_t memory_before = original.memory_bytes();
  const TileMosaic::SpillStats before = original.spill_stats();
  const std::vector<uint8_t> state = Save(original);
  EXPECT_EQ(original.memory_bytes(), memory_before);
  EXPECT_EQ(original.spill_stats().spilled_tiles, before.spilled_tiles);
  EXPECT_EQ(original.spill_stats().tile_reloads, before.tile_reloads);
  EXPECT_EQ(original.spill_stats().tile_writes, before.tile_writes);
  EXPECT_EQ(state, Save(ref));  // The same bytes as the mosaic that never spilled.

  const size_t budget = 2 * kTileBytes;
  TileMosaic restored(0.5, kTileCells);
  ASSERT_OK(restored.EnableSpill(dir, budget));
  ASSERT_TRUE(Load(restored, state));
  EXPECT_GT(restored.spilled_tile_count(), 0u);
  EXPECT_LE(restored.memory_bytes(), budget + restored.tile_bytes());
  EXPECT_EQ(restored.memory_bytes() / kTileBytes + restored.spilled_tile_count(),
            restored.tile_count());
  ExpectSameContent(ref, restored);
  EXPECT_OK(restored.spill_status());

  // Into a mosaic that does not spill, everything is in memory.
  TileMosaic in_memory(0.5, kTileCells);
  ASSERT_TRUE(Load(in_memory, state));
  EXPECT_EQ(in_memory.memory_bytes(), in_memory.tile_count() * kTileBytes);
  ExpectSameContent(ref, in_memory);

  AddRandomRasters(6, 50, {&ref, &restored, &in_memory});
  ExpectSameContent(ref, restored);
  ExpectSameContent(ref, in_memory);
  EXPECT_LE(restored.memory_bytes(), budget);
}

TEST(TileMosaicState, SavingFailsNamingASpilledTileWhoseFileCannotBeRead) {
  const std::string dir = test::TempDir("state_spill");
  TileMosaic m(1.0, kTileCells);
  ASSERT_OK(m.EnableSpill(dir, kTileBytes));
  for (int i = 0; i < 3; ++i) AddTile(m, i, 0, 10 + i);
  const std::string path = m.spill_dir() + "/tile_1_0.bin";
  {
    std::fstream f(path, std::ios::binary | std::ios::in | std::ios::out);
    ASSERT_TRUE(f) << path;
    f.seekp(32 + 100);
    f.put(0x42);
  }
  ByteWriter w;
  const Status st = m.SaveState(w);
  EXPECT_EQ(st.code(), Status::Code::kCorruption) << st.ToString();
  EXPECT_NE(st.message().find("tile_1_0.bin"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("tile (1, 0)"), std::string::npos) << st.message();
}

TEST(TileMosaicState, ALostTileIsRestoredAsLost) {
  const std::string dir = test::TempDir("state_lost");
  TileMosaic m(1.0, kTileCells);
  ASSERT_OK(m.EnableSpill(dir, kTileBytes));
  for (int i = 0; i < 3; ++i) AddTile(m, i, 0, 10 + i);
  ASSERT_TRUE(fs::remove(m.spill_dir() + "/tile_1_0.bin"));
  cv::Mat v, a;
  m.Render(m.Bounds(), &v, &a);
  ASSERT_EQ(m.spill_stats().lost_tiles, 1u);
  const std::vector<uint8_t> state = Save(m);

  const cv::Rect lost(kTileCells, 0, kTileCells, kTileCells);
  auto expect_lost = [&](TileMosaic& restored) {
    EXPECT_EQ(restored.tile_count(), 3u);
    cv::Mat rv, ra;
    EXPECT_EQ(restored.RenderChecked(restored.Bounds(), &rv, &ra).code(), Status::Code::kNotFound);
    EXPECT_TRUE(BitEqual(rv, v));
    EXPECT_TRUE(BitEqual(ra, a));
    EXPECT_EQ(cv::countNonZero(ra(lost)), 0);
    // Rasters on it are still dropped.
    restored.AddRaster(kTileCells, 0, cv::Mat(2, 2, CV_8UC1, cv::Scalar(50)), cv::Mat());
    (void)restored.RenderChecked(restored.Bounds(), &rv, &ra);
    EXPECT_EQ(cv::countNonZero(ra(lost)), 0);
  };

  TileMosaic spilling(1.0, kTileCells);
  ASSERT_OK(spilling.EnableSpill(dir, 0));
  ASSERT_TRUE(Load(spilling, state));
  EXPECT_EQ(spilling.spill_stats().lost_tiles, 1u);
  EXPECT_EQ(spilling.spill_status().code(), Status::Code::kNotFound);
  expect_lost(spilling);

  TileMosaic in_memory(1.0, kTileCells);
  ASSERT_TRUE(Load(in_memory, state));
  expect_lost(in_memory);
  // Spilling turned on afterwards counts it lost and spills only the tiles with data.
  ASSERT_OK(in_memory.EnableSpill(dir, 0));
  EXPECT_EQ(in_memory.spill_stats().lost_tiles, 1u);
  EXPECT_EQ(in_memory.spilled_tile_count(), 2u);
  EXPECT_EQ(in_memory.spill_status().code(), Status::Code::kNotFound);
  expect_lost(in_memory);
}

TEST(TileMosaicState, AMosaicOfAnotherConfigurationRefusesTheStateNamingTheMismatch) {
  TileMosaic original(0.5, kTileCells, Blend::kMean);
  AddRandomRasters(3, 20, {&original});
  const std::vector<uint8_t> state = Save(original);
  struct Case {
    double cell_m;
    int tile_cells;
    Blend blend;
    std::vector<std::string> words;
  };
  const Case cases[] = {{0.25, kTileCells, Blend::kMean, {"cell size", "0.5 m", "0.25 m"}},
                        {0.5, 32, Blend::kMean, {"tiles of 16 cells", "32"}},
                        {0.5, kTileCells, Blend::kAverage, {"blended by mean", "average"}}};
  for (const Case& c : cases) {
    TileMosaic other(c.cell_m, c.tile_cells, c.blend);
    other.AddRaster(0, 0, cv::Mat(3, 3, CV_8UC1, cv::Scalar(7)), cv::Mat());
    std::string error;
    EXPECT_FALSE(Load(other, state, &error));
    for (const std::string& word : c.words) {
      EXPECT_NE(error.find(word), std::string::npos) << error << " should say " << word;
    }
    EXPECT_EQ(other.tile_count(), 0u) << error;
    EXPECT_TRUE(other.Bounds().empty()) << error;
  }
}

TEST(TileMosaicState, AStateWithMoreTilesThanTheCapIsRefused) {
  TileMosaic original(1.0, kTileCells);
  for (int i = 0; i < 5; ++i) AddTile(original, i, 0, 10);
  TileMosaic capped(1.0, kTileCells);
  capped.set_max_tiles(4);
  std::string error;
  EXPECT_FALSE(Load(capped, Save(original), &error));
  EXPECT_NE(error.find("cap of 4"), std::string::npos) << error;
  EXPECT_EQ(capped.tile_count(), 0u);
  capped.set_max_tiles(5);
  EXPECT_TRUE(Load(capped, Save(original)));
}

TEST(TileMosaicState, ATruncatedStateIsRefusedAndLeavesTheMosaicEmpty) {
  const std::string dir = test::TempDir("state_truncated");
  TileMosaic original(1.0, kTileCells);
  for (int i = 0; i < 4; ++i) AddTile(original, i - 2, i % 2, 10 + i);
  const std::vector<uint8_t> state = Save(original);
  ASSERT_EQ(state.size(), kFirstTileAt + 4 * (17 + 2 * (4 + kTileBytes / 2)));

  TileMosaic m(1.0, kTileCells);
  ASSERT_OK(m.EnableSpill(dir, kTileBytes));  // So a partial load has spilled tiles to remove.
  // Every prefix up to the first tile's data, then a sample through the tiles.
  std::vector<size_t> lengths;
  for (size_t n = 0; n < kFirstTileAt + 40; ++n) lengths.push_back(n);
  for (size_t n = kFirstTileAt + 40; n < state.size(); n += 97) lengths.push_back(n);
  lengths.push_back(state.size() - 1);
  for (const size_t n : lengths) {
    AddTile(m, 5, 5, 1);  // Something for the failed load to drop.
    std::string error;
    ASSERT_FALSE(Load(m, std::span(state).first(n), &error)) << n;
    EXPECT_NE(error.find(" at byte "), std::string::npos) << n << ": " << error;
    EXPECT_EQ(m.tile_count(), 0u) << n;
    EXPECT_TRUE(m.Bounds().empty()) << n;
    EXPECT_EQ(m.tiles_refused(), 0u) << n;
    EXPECT_EQ(m.memory_bytes(), 0u) << n;
    EXPECT_TRUE(fs::is_empty(m.spill_dir())) << n;
  }
  ASSERT_TRUE(Load(m, state));
  ExpectSameContent(original, m);
}

TEST(TileMosaicState, AHugeTileCountIsRefusedBeforeAnyTileIsRead) {
  TileMosaic original(1.0, kTileCells);
  AddTile(original, 0, 0, 10);
  std::vector<uint8_t> state = Save(original);
  PutU32(state, kTileCountAt, 0xFFFFFFFFu);
  TileMosaic m(1.0, kTileCells);
  std::string error;
  EXPECT_FALSE(Load(m, state, &error));
  EXPECT_NE(error.find("tile count 4294967295"), std::string::npos) << error;
  EXPECT_NE(error.find("at byte " + std::to_string(kTileCountAt)), std::string::npos) << error;
  EXPECT_EQ(m.tile_count(), 0u);
}

TEST(TileMosaicState, ADamagedTileIsRefused) {
  TileMosaic original(1.0, kTileCells);
  AddTile(original, 0, 0, 10);
  AddTile(original, 1, 0, 20);
  const std::vector<uint8_t> state = Save(original);
  const size_t tile_bytes = 17 + 2 * (4 + kTileBytes / 2);
  struct Case {
    size_t at;
    uint32_t value;
    std::string why;
  };
  const Case cases[] = {
      {kFirstTileAt + 16, 7, "residence 7"},  // Its u8 (and the sum's first 3 bytes).
      {kFirstTileAt + 17, 12, "sum holds 12 bytes"},
      {kFirstTileAt + tile_bytes, 0, "out of order"},  // The second tile's x becomes the first's.
  };
  for (const Case& c : cases) {
    std::vector<uint8_t> damaged = state;
    PutU32(damaged, c.at, c.value);
    TileMosaic m(1.0, kTileCells);
    std::string error;
    EXPECT_FALSE(Load(m, damaged, &error)) << c.why;
    EXPECT_NE(error.find(c.why), std::string::npos) << error;
    EXPECT_EQ(m.tile_count(), 0u);
  }
}

TEST(TileMosaicState, TheEmptyMosaicRoundTrips) {
  const TileMosaic empty(0.2, kTileCells);
  const std::vector<uint8_t> state = Save(empty);
  EXPECT_EQ(state.size(), kFirstTileAt);
  TileMosaic m(0.2, kTileCells);
  AddTile(m, 0, 0, 10);
  ASSERT_TRUE(Load(m, state));
  EXPECT_EQ(m.tile_count(), 0u);
  EXPECT_TRUE(m.Bounds().empty());
  EXPECT_EQ(Save(m), state);
}

}  // namespace
}  // namespace fls
