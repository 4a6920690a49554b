// Spilling tiles to disk under a memory budget: the mosaic must come back bit-exact, stay within
// its budget, report damaged files instead of using them, and clean up after itself.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <span>
#include <vector>

#include "fls/common/crc32c.h"
#include "fls/common/tile_mosaic.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

namespace fs = std::filesystem;

constexpr int kTileCells = 16;
constexpr size_t kTileBytes = 2 * kTileCells * kTileCells * sizeof(float);
constexpr size_t kFileBytes = 32 + kTileBytes;

// Random rasters over about 8 x 6 tiles, some crossing negative coordinates: a few 8-bit, most
// float, with random masks and weights.
class RasterStream {
 public:
  explicit RasterStream(uint32_t seed) : rng_(seed) {}

  void AddNextTo(std::vector<TileMosaic*> mosaics) {
    std::uniform_int_distribution<int> size(1, 40);
    std::uniform_int_distribution<int64_t> col(-60, 80), row(-40, 50);
    std::uniform_real_distribution<float> value(-20.0f, 280.0f), weight(0.25f, 3.0f);
    const int rows = size(rng_), cols = size(rng_);
    cv::Mat values(rows, cols, CV_32FC1);
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < cols; ++c) values.at<float>(r, c) = value(rng_);
    }
    if (rng_() % 4 == 0) values.convertTo(values, CV_8UC1);
    cv::Mat mask;
    if (rng_() % 3 != 0) {
      mask = cv::Mat(rows, cols, CV_8UC1);
      for (int r = 0; r < rows; ++r) {
        for (int c = 0; c < cols; ++c) mask.at<uint8_t>(r, c) = rng_() % 3 == 0 ? 0 : 255;
      }
    }
    const int64_t col0 = col(rng_), row0 = row(rng_);
    const float w = weight(rng_);
    for (TileMosaic* m : mosaics) m->AddRaster(col0, row0, values, mask, w);
  }

 private:
  std::mt19937 rng_;
};

bool BitEqual(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && a.isContinuous() && b.isContinuous() &&
         std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

// Expects `m` to hold exactly what `ref` holds over `box`: rendered values and alpha, and the raw
// float sums and weights bit for bit.
void ExpectSameContent(const TileMosaic& ref, const TileMosaic& m, const CellBox& box) {
  cv::Mat rv, ra, v, a;
  ASSERT_OK(ref.RenderChecked(box, &rv, &ra));
  ASSERT_OK(m.RenderChecked(box, &v, &a));
  EXPECT_EQ(cv::norm(rv, v, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(ra, a, cv::NORM_INF), 0.0);
  cv::Mat rs, rw, s, w;
  ASSERT_OK(ref.RenderSums(box, &rs, &rw));
  ASSERT_OK(m.RenderSums(box, &s, &w));
  EXPECT_TRUE(BitEqual(rs, s)) << "sums differ";
  EXPECT_TRUE(BitEqual(rw, w)) << "weights differ";
}

std::vector<fs::path> FilesIn(const std::string& dir) {
  std::vector<fs::path> files;
  if (!fs::exists(dir)) return files;
  for (const auto& e : fs::directory_iterator(dir)) files.push_back(e.path());
  return files;
}

// A mosaic of `tiles` x 1 tiles along row 0, each filled with its index, spilling everything
// but `resident` tiles.
TileMosaic StripMosaic(const std::string& dir, int tiles, int resident) {
  TileMosaic m(1.0, kTileCells);
  EXPECT_OK(m.EnableSpill(dir, resident * kTileBytes));
  for (int i = 0; i < tiles; ++i) {
    m.AddRaster(int64_t{i} * kTileCells, 0,
                cv::Mat(kTileCells, kTileCells, CV_8UC1, cv::Scalar(10 + i)), cv::Mat());
  }
  return m;
}

class TileSpillBlend : public ::testing::TestWithParam<Blend> {};

TEST_P(TileSpillBlend, RendersBitExactLikeAMosaicWithoutBudget) {
  const std::string dir = test::TempDir("spill");
  TileMosaic ref(0.5, kTileCells, GetParam());
  TileMosaic m(0.5, kTileCells, GetParam());
  ASSERT_OK(m.EnableSpill(dir, 3 * kTileBytes));
  RasterStream stream(1234);
  for (int i = 0; i < 300; ++i) {
    stream.AddNextTo({&ref, &m});
    if (i % 50 == 49) {
      // Renders between rasters reload tiles and reorder the recency list.
      ExpectSameContent(ref, m, {-10, -5, 20, 12});
    }
  }
  ASSERT_EQ(ref.Bounds().col0, m.Bounds().col0);
  ASSERT_EQ(ref.Bounds().row0, m.Bounds().row0);
  ASSERT_EQ(ref.Bounds().col1, m.Bounds().col1);
  ASSERT_EQ(ref.Bounds().row1, m.Bounds().row1);
  EXPECT_EQ(ref.tile_count(), m.tile_count());
  EXPECT_GT(m.spilled_tile_count(), m.tile_count() / 2);
  EXPECT_GT(m.spill_stats().tile_reloads, 0u);
  // A box wider than the data, so cells off the mosaic are compared too.
  const CellBox b = ref.Bounds();
  ExpectSameContent(ref, m, {b.col0 - 3, b.row0 - 3, b.col1 + 3, b.row1 + 3});
  EXPECT_OK(m.spill_status());
}

INSTANTIATE_TEST_SUITE_P(AllBlends, TileSpillBlend,
                         ::testing::Values(Blend::kMean, Blend::kAverage, Blend::kNewOnly),
                         [](const auto& info) {
                           switch (info.param) {
                             case Blend::kMean:
                               return std::string("Mean");
                             case Blend::kAverage:
                               return std::string("Average");
                             case Blend::kNewOnly:
                               return std::string("NewOnly");
                           }
                           return std::string("Unknown");
                         });

TEST(TileSpill, KeepsMemoryWithinBudgetWhileSpilling) {
  const std::string dir = test::TempDir("spill");
  const size_t budget = 5 * kTileBytes;
  TileMosaic m(0.5, kTileCells);
  ASSERT_OK(m.EnableSpill(dir, budget));
  RasterStream stream(99);
  for (int i = 0; i < 200; ++i) {
    stream.AddNextTo({&m});
    EXPECT_LE(m.memory_bytes(), budget) << "after raster " << i;
    if (i % 20 == 0) {
      cv::Mat v, a;
      m.Render(m.Bounds(), &v, &a);
      EXPECT_LE(m.memory_bytes(), budget) << "after rendering at raster " << i;
    }
  }
  const TileMosaic::SpillStats stats = m.spill_stats();
  EXPECT_GT(stats.spilled_tiles, 0u);
  EXPECT_EQ(m.memory_bytes() / kTileBytes + stats.spilled_tiles, m.tile_count());
  // One file per spilled tile, named by its coordinates.
  size_t tile_files = 0;
  for (const auto& p : FilesIn(m.spill_dir())) {
    EXPECT_EQ(p.filename().string().rfind("tile_", 0), 0u) << p;
    EXPECT_EQ(fs::file_size(p), kFileBytes) << p;
    ++tile_files;
  }
  EXPECT_GE(tile_files, stats.spilled_tiles);
}

TEST(TileSpill, WithoutBudgetKeepsEveryTileInMemory) {
  TileMosaic m(1.0, kTileCells);
  RasterStream stream(7);
  for (int i = 0; i < 50; ++i) stream.AddNextTo({&m});
  EXPECT_FALSE(m.spill_enabled());
  EXPECT_TRUE(m.spill_dir().empty());
  EXPECT_EQ(m.spilled_tile_count(), 0u);
  EXPECT_EQ(m.memory_bytes(), m.tile_count() * kTileBytes);
  EXPECT_OK(m.spill_status());
}

TEST(TileSpill, EnablingOnAFilledMosaicSpillsAtOnceAndKeepsItsContent) {
  const std::string dir = test::TempDir("spill");
  TileMosaic ref(1.0, kTileCells);
  TileMosaic m(1.0, kTileCells);
  RasterStream stream(5);
  for (int i = 0; i < 100; ++i) stream.AddNextTo({&ref, &m});
  ASSERT_GT(m.tile_count(), 2u);
  ASSERT_OK(m.EnableSpill(dir, 2 * kTileBytes));
  EXPECT_EQ(m.memory_bytes(), 2 * kTileBytes);
  EXPECT_EQ(m.spilled_tile_count(), m.tile_count() - 2);
  ExpectSameContent(ref, m, ref.Bounds());
  // A new budget for the same directory applies at once; another directory is refused.
  ASSERT_OK(m.EnableSpill(dir, 0));
  EXPECT_EQ(m.memory_bytes(), 0u);
  EXPECT_FALSE(m.EnableSpill(test::TempDir("other"), kTileBytes).ok());
}

TEST(TileSpill, ReloadedTileIsNotRewrittenUntilItChanges) {
  const std::string dir = test::TempDir("spill");
  TileMosaic m = StripMosaic(dir, 4, 1);
  EXPECT_EQ(m.spill_stats().tile_writes, 3u);  // Tiles 0..2; tile 3 is still in memory.
  cv::Mat v, a;
  m.Render(m.Bounds(), &v, &a);  // Pushes tile 3 out for the first time.
  const uint64_t writes = m.spill_stats().tile_writes;
  EXPECT_EQ(writes, 4u);
  const uint64_t reloads = m.spill_stats().tile_reloads;
  for (int i = 0; i < 3; ++i) m.Render(m.Bounds(), &v, &a);
  EXPECT_EQ(m.spill_stats().tile_writes, writes);
  EXPECT_GE(m.spill_stats().tile_reloads, reloads + 9);
  // Changing tile 0 and pushing it out again writes it once more.
  m.AddRaster(0, 0, cv::Mat(1, 1, CV_8UC1, cv::Scalar(200)), cv::Mat());
  m.Render({kTileCells, 0, 4 * kTileCells, kTileCells}, &v, &a);
  EXPECT_EQ(m.spill_stats().tile_writes, writes + 1);
  m.Render({0, 0, 1, 1}, &v, &a);
  EXPECT_EQ(v.at<uint8_t>(0, 0), (10 + 200) / 2);
}

TEST(TileSpill, WritesTheDocumentedFileFormat) {
  const std::string dir = test::TempDir("spill");
  TileMosaic m(1.0, kTileCells);
  ASSERT_OK(m.EnableSpill(dir, 0));
  // One cell of tile (-2, 3) gets 7 with weight 2.
  m.AddRaster(-2 * kTileCells + 5, 3 * kTileCells + 1, cv::Mat(1, 1, CV_32FC1, cv::Scalar(7.0f)),
              cv::Mat(), 2.0f);
  const std::string path = m.spill_dir() + "/tile_-2_3.bin";
  ASSERT_TRUE(fs::exists(path)) << path;
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                             std::istreambuf_iterator<char>());
  ASSERT_EQ(bytes.size(), kFileBytes);
  auto u32 = [&](size_t off) {
    uint32_t v;
    std::memcpy(&v, bytes.data() + off, 4);
    return v;
  };
  auto i64 = [&](size_t off) {
    int64_t v;
    std::memcpy(&v, bytes.data() + off, 8);
    return v;
  };
  EXPECT_EQ(std::string(bytes.begin(), bytes.begin() + 4), "FLST");
  EXPECT_EQ(u32(4), 1u);
  EXPECT_EQ(u32(8), static_cast<uint32_t>(kTileCells));
  EXPECT_EQ(i64(16), -2);
  EXPECT_EQ(i64(24), 3);
  const std::span<const uint8_t> all(bytes);
  EXPECT_EQ(u32(12), Crc32c(all.subspan(16), Crc32c(all.first(12))));
  float sum, weight;
  const size_t cell = 1 * kTileCells + 5;
  std::memcpy(&sum, bytes.data() + 32 + cell * 4, 4);
  std::memcpy(&weight, bytes.data() + 32 + kTileCells * kTileCells * 4 + cell * 4, 4);
  EXPECT_EQ(sum, 14.0f);
  EXPECT_EQ(weight, 2.0f);
}

TEST(TileSpill, ReportsACorruptedSpillFileInsteadOfUsingIt) {
  const std::string dir = test::TempDir("spill");
  TileMosaic m = StripMosaic(dir, 4, 1);
  ASSERT_EQ(m.spilled_tile_count(), 3u);
  const std::string path = m.spill_dir() + "/tile_1_0.bin";
  {
    std::fstream f(path, std::ios::binary | std::ios::in | std::ios::out);
    ASSERT_TRUE(f) << path;
    f.seekp(32 + 100);
    f.put(0x42);  // A payload byte: only the CRC can tell.
  }
  cv::Mat v, a;
  const Status st = m.RenderChecked(m.Bounds(), &v, &a);
  EXPECT_EQ(st.code(), Status::Code::kCorruption) << st.ToString();
  EXPECT_NE(st.message().find("tile_1_0.bin"), std::string::npos) << st.message();
  EXPECT_EQ(m.spill_status().code(), Status::Code::kCorruption);
  EXPECT_EQ(m.spill_stats().lost_tiles, 1u);
  EXPECT_EQ(m.tile_count(), 4u);
  // The damaged tile shows as uncovered; its neighbours are intact.
  const cv::Rect lost(kTileCells, 0, kTileCells, kTileCells);
  EXPECT_EQ(cv::countNonZero(a(lost)), 0);
  EXPECT_EQ(cv::countNonZero(v(lost)), 0);
  EXPECT_EQ(cv::countNonZero(a), 3 * kTileCells * kTileCells);
  EXPECT_EQ(v.at<uint8_t>(0, 0), 10);
  EXPECT_EQ(v.at<uint8_t>(0, 2 * kTileCells), 12);
  // Rasters on the lost tile are dropped, and later renders still say it is missing.
  m.AddRaster(kTileCells, 0, cv::Mat(2, 2, CV_8UC1, cv::Scalar(50)), cv::Mat());
  EXPECT_FALSE(m.RenderChecked(m.Bounds(), &v, &a).ok());
  EXPECT_EQ(cv::countNonZero(a(lost)), 0);
  // Clear forgets the loss.
  m.Clear();
  EXPECT_OK(m.spill_status());
  EXPECT_EQ(m.spill_stats().lost_tiles, 0u);
}

TEST(TileSpill, ReportsAMissingSpillFile) {
  const std::string dir = test::TempDir("spill");
  TileMosaic m = StripMosaic(dir, 3, 1);
  ASSERT_TRUE(fs::remove(m.spill_dir() + "/tile_0_0.bin"));
  cv::Mat v, a;
  m.Render({0, 0, kTileCells, kTileCells}, &v, &a);
  EXPECT_EQ(cv::countNonZero(a), 0);
  EXPECT_EQ(m.spill_status().code(), Status::Code::kNotFound) << m.spill_status().ToString();
  EXPECT_EQ(m.spill_stats().lost_tiles, 1u);
}

TEST(TileSpill, ReportsATruncatedSpillFile) {
  const std::string dir = test::TempDir("spill");
  TileMosaic m = StripMosaic(dir, 3, 1);
  fs::resize_file(m.spill_dir() + "/tile_0_0.bin", kFileBytes - 4);
  cv::Mat s, w;
  const Status st = m.RenderSums({0, 0, kTileCells, kTileCells}, &s, &w);
  EXPECT_EQ(st.code(), Status::Code::kCorruption) << st.ToString();
  EXPECT_EQ(cv::countNonZero(w), 0);
}

TEST(TileSpill, ClearRemovesItsSpillFiles) {
  const std::string dir = test::TempDir("spill");
  TileMosaic m = StripMosaic(dir, 5, 1);
  ASSERT_EQ(FilesIn(m.spill_dir()).size(), 4u);
  m.Clear();
  EXPECT_TRUE(FilesIn(m.spill_dir()).empty());
  EXPECT_EQ(m.tile_count(), 0u);
  EXPECT_EQ(m.spilled_tile_count(), 0u);
  EXPECT_EQ(m.memory_bytes(), 0u);
  // Spilling carries on after Clear.
  for (int i = 0; i < 3; ++i) {
    m.AddRaster(int64_t{i} * kTileCells, 0, cv::Mat(1, 1, CV_8UC1, cv::Scalar(1)), cv::Mat());
  }
  EXPECT_EQ(m.spilled_tile_count(), 2u);
  EXPECT_EQ(FilesIn(m.spill_dir()).size(), 2u);
}

TEST(TileSpill, DestructorRemovesItsFilesAndDirectoryOnly) {
  const std::string dir = test::TempDir("spill");
  const std::string keep = dir + "/not_ours.txt";
  std::ofstream(keep) << "x";
  std::string own;
  {
    TileMosaic m = StripMosaic(dir, 3, 0);
    own = m.spill_dir();
    ASSERT_EQ(FilesIn(own).size(), 3u);
  }
  EXPECT_FALSE(fs::exists(own));
  EXPECT_TRUE(fs::exists(keep));
}

TEST(TileSpill, TwoMosaicsSharingADirectoryDoNotCollide) {
  const std::string dir = test::TempDir("spill");
  TileMosaic a = StripMosaic(dir, 2, 0);
  TileMosaic b(1.0, kTileCells);
  ASSERT_OK(b.EnableSpill(dir, 0));
  b.AddRaster(0, 0, cv::Mat(kTileCells, kTileCells, CV_8UC1, cv::Scalar(99)), cv::Mat());
  EXPECT_NE(a.spill_dir(), b.spill_dir());
  cv::Mat v, al;
  ASSERT_OK(a.RenderChecked({0, 0, 1, 1}, &v, &al));
  EXPECT_EQ(v.at<uint8_t>(0, 0), 10);
  ASSERT_OK(b.RenderChecked({0, 0, 1, 1}, &v, &al));
  EXPECT_EQ(v.at<uint8_t>(0, 0), 99);
}

TEST(TileSpill, MovedMosaicKeepsItsSpilledTiles) {
  const std::string dir = test::TempDir("spill");
  TileMosaic ref(1.0, kTileCells);
  TileMosaic src(1.0, kTileCells);
  ASSERT_OK(src.EnableSpill(dir, kTileBytes));
  RasterStream stream(42);
  for (int i = 0; i < 60; ++i) stream.AddNextTo({&ref, &src});
  const std::string own = src.spill_dir();
  ASSERT_GT(src.spilled_tile_count(), 0u);

  TileMosaic moved(std::move(src));
  EXPECT_EQ(moved.spill_dir(), own);
  ExpectSameContent(ref, moved, ref.Bounds());

  // Assigning over a spilling mosaic removes that mosaic's files; the new content stays.
  TileMosaic other = StripMosaic(dir, 3, 0);
  const std::string other_dir = other.spill_dir();
  other = std::move(moved);
  EXPECT_FALSE(fs::exists(other_dir));
  EXPECT_EQ(other.spill_dir(), own);
  ExpectSameContent(ref, other, ref.Bounds());
}

// Each file in `dir` by name: its size and CRC-32C, short enough to print when they differ.
std::map<std::string, std::pair<size_t, uint32_t>> Contents(const std::string& dir) {
  std::map<std::string, std::pair<size_t, uint32_t>> out;
  for (const fs::path& p : FilesIn(dir)) {
    std::ifstream in(p, std::ios::binary);
    const std::string bytes(std::istreambuf_iterator<char>(in), {});
    out[p.filename().string()] = {
        bytes.size(), Crc32c({reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()})};
  }
  return out;
}

TEST(TileSpill, AFullDiskKeepsTilesInMemoryCorruptsNoFileAndResumesWhenThereIsRoom) {
  const std::string dir = test::TempDir("spill_full_disk");
  TileMosaic ref(1.0, kTileCells);
  TileMosaic m(1.0, kTileCells);
  ASSERT_OK(m.EnableSpill(dir, kTileBytes));
  int next = 0;
  auto add_tile = [&] {
    const cv::Mat v(kTileCells, kTileCells, CV_8UC1, cv::Scalar(10 + next % 200));
    for (TileMosaic* t : {&ref, &m}) t->AddRaster(int64_t{next} * kTileCells, 0, v, cv::Mat());
    ++next;
  };
  for (int i = 0; i < 4; ++i) add_tile();
  ASSERT_EQ(m.spilled_tile_count(), 3u);
  const auto spilled_before = Contents(m.spill_dir());
  ASSERT_EQ(spilled_before.size(), 3u);

  {
    test::FileSizeLimit full(kFileBytes / 2);  // Every tile file would be cut short.
    add_tile();
    EXPECT_TRUE(m.spill_stats().writes_paused);
    EXPECT_EQ(m.spill_stats().write_failures, 1u);
    const Status st = m.spill_status();
    EXPECT_EQ(st.code(), Status::Code::kIoError);
    EXPECT_NE(st.message().find("spilling paused"), std::string::npos) << st.message();
    EXPECT_NE(st.message().find(std::strerror(EFBIG)), std::string::npos) << st.message();
    EXPECT_NE(st.message().find(dir), std::string::npos) << st.message();
    EXPECT_EQ(st.message().find('\n'), std::string::npos) << "one line";
    // While paused, a write is tried again only after kSpillRetryTiles more tiles.
    while (m.memory_bytes() < (1 + TileMosaic::kSpillRetryTiles) * kTileBytes) add_tile();
    EXPECT_EQ(m.spill_stats().write_failures, 1u);
    add_tile();
    EXPECT_EQ(m.spill_stats().write_failures, 2u);
    // The tiles that did not fit stay in memory, whole; what was on disk is untouched and no
    // partial file is left behind.
    EXPECT_EQ(m.memory_bytes(), static_cast<size_t>(next - 3) * kTileBytes);
    EXPECT_EQ(Contents(m.spill_dir()), spilled_before);
    ExpectSameContent(ref, m, ref.Bounds());
  }

  // Room again: the next retry spills and the budget holds again.
  for (int i = 0;
       i <= static_cast<int>(TileMosaic::kSpillRetryTiles) && m.spill_stats().writes_paused; ++i) {
    add_tile();
  }
  EXPECT_FALSE(m.spill_stats().writes_paused);
  EXPECT_EQ(m.spill_stats().write_failures, 2u);
  EXPECT_LE(m.memory_bytes(), kTileBytes);
  EXPECT_EQ(m.spill_stats().lost_tiles, 0u);
  EXPECT_EQ(m.spill_status().code(), Status::Code::kIoError);  // The first failure, kept.
  ExpectSameContent(ref, m, ref.Bounds());
  for (const auto& [name, size_crc] : Contents(m.spill_dir())) {
    EXPECT_EQ(size_crc.first, kFileBytes) << name;
  }
}

}  // namespace
}  // namespace fls
