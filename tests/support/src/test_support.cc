#include "fls/testing/test_support.h"

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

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
  const std::string path = SourceDir() + "/../shared/data/oculus/" + name;
  if (!std::filesystem::exists(path)) return std::nullopt;
  return path;
}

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

}  // namespace fls::test
