#include "fls/testing/test_support.h"

#include <sys/wait.h>

#include <array>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/core.hpp>

#include "fls/common/files.h"
#include "fls/common/image_codec.h"
#include "fls/common/partial_codec.h"
#include "fls/common/tile_mosaic.h"

namespace fls::test {

std::string BinDir() {
  const char* d = std::getenv("FLS_BIN_DIR");
  return d ? d : FLS_DEFAULT_BIN_DIR;
}

std::string SourceDir() {
  const char* d = std::getenv("FLS_SOURCE_DIR");
  return d ? d : FLS_DEFAULT_SOURCE_DIR;
}

std::string TempDir(const std::string& tag) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = tag;
  if (info) name += std::string("_") + info->test_suite_name() + "_" + info->name();
  for (char& c : name) {
    if (c == '/') c = '_';
  }
  const auto dir = std::filesystem::temp_directory_path() / ("fls_test_" + name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

std::optional<std::string> OculusCapturePath(const std::string& name) {
  const std::string path = SourceDir() + "/tests/data/oculus/" + name;
  if (!std::filesystem::exists(path)) return std::nullopt;
  return path;
}

nlohmann::json ReadJson(const std::string& path) {
  auto json = ReadJsonFile(path);
  EXPECT_TRUE(json.ok()) << json.status().message();
  return json.ok() ? std::move(json).value() : nlohmann::json::object();
}

std::string ReadText(const std::string& path) {
  auto text = ReadTextFile(path);
  return text.ok() ? std::move(text).value() : std::string();
}

FileSizeLimit::FileSizeLimit(rlim_t bytes) {
  ::signal(SIGXFSZ, SIG_IGN);
  ::getrlimit(RLIMIT_FSIZE, &saved_);
  rlimit l = saved_;
  l.rlim_cur = bytes;
  ::setrlimit(RLIMIT_FSIZE, &l);
}

FileSizeLimit::~FileSizeLimit() { ::setrlimit(RLIMIT_FSIZE, &saved_); }

int RunCommand(const std::string& command, std::string* output) {
  output->clear();
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) output->append(buf.data(), n);
  const int status = ::pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

wire::PartialMosaic ConstantPartial(uint64_t id, int64_t col0, int64_t row0, int w, int h,
                                    uint8_t value, double cell_m) {
  TileMosaic m(cell_m, 64);
  const cv::Mat raster(h, w, CV_8UC1, cv::Scalar(value));
  m.AddRaster(col0, row0, raster, cv::Mat());
  wire::PartialMosaic p;
  EXPECT_OK(EncodePartialImage(m, m.Bounds(), {31, true}, 100, 1, &p));
  auto png = EncodeGrey(raster, GreyCodec::kPng, 0);
  EXPECT_OK(png);
  p.set_codec(wire::CODEC_PNG);
  p.set_image(std::string(png->begin(), png->end()));
  p.set_id(id);
  p.set_vehicle_id(1);
  return p;
}

}  // namespace fls::test
