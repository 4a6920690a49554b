// Shared helpers for the test suites.
#pragma once

#include <gtest/gtest.h>
#include <sys/resource.h>

#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "fls/common/status.h"
#include "fls/proto/wire.pb.h"

namespace fls::test {

// Where the built executables are: $FLS_BIN_DIR, else this build's bin/.
std::string BinDir();
// The repository root: $FLS_SOURCE_DIR, else the tree this build came from.
std::string SourceDir();
// A fresh, empty directory under the system temp dir, unique to this test.
std::string TempDir(const std::string& tag);

// The path of a real Oculus capture in tests/data/oculus/ (BSD-3, its LICENSE beside it), or
// nullopt.
std::optional<std::string> OculusCapturePath(const std::string& name);

// The JSON file at `path` (a daemon's --stats-json, say); on failure an EXPECT fails naming the
// file and an empty object is returned, so the test reports what is missing and goes on.
nlohmann::json ReadJson(const std::string& path);
// The whole file at `path` as text; "" if it cannot be read (a log not written yet).
std::string ReadText(const std::string& path);

// A full disk for this process, as a file size limit: writes past `bytes` fail with EFBIG, as
// they fail with ENOSPC on a full file system (SIGXFSZ is ignored so that they fail rather than
// kill). Lifted at the end of the scope.
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes);
  ~FileSizeLimit();
  FileSizeLimit(const FileSizeLimit&) = delete;
  FileSizeLimit& operator=(const FileSizeLimit&) = delete;

 private:
  rlimit saved_{};
};

// Runs a shell command; returns its exit status (0..255) and captures stdout+stderr.
int RunCommand(const std::string& command, std::string* output);

// A lossless (PNG) partial mosaic of a constant `value` over w x h cells of `cell_m` whose
// top-left cell is (col0, row0), in UTM zone 31N, from vehicle 1.
wire::PartialMosaic ConstantPartial(uint64_t id, int64_t col0, int64_t row0, int w, int h,
                                    uint8_t value, double cell_m = 0.2);

}  // namespace fls::test

// Declares `var`, the path of the real capture `name`, or skips the test saying where it looked.
#define FLS_REAL_DATA_OR_SKIP(var, name)                                             \
  const std::optional<std::string> var##_opt = ::fls::test::OculusCapturePath(name); \
  if (!var##_opt) {                                                                  \
    GTEST_SKIP() << "real Oculus capture " << name << " not found under "            \
                 << ::fls::test::SourceDir() << "/tests/data/oculus/";               \
  }                                                                                  \
  const std::string var = *var##_opt

// EXPECT_OK(status_or_result): shows the message on failure.
#define EXPECT_OK(expr)                                       \
  do {                                                        \
    const auto& _st = (expr);                                 \
    EXPECT_TRUE(_st.ok()) << ::fls::testing_detail::Msg(_st); \
  } while (0)
#define ASSERT_OK(expr)                                       \
  do {                                                        \
    const auto& _st = (expr);                                 \
    ASSERT_TRUE(_st.ok()) << ::fls::testing_detail::Msg(_st); \
  } while (0)

namespace fls::testing_detail {
inline std::string Msg(const Status& s) { return s.ToString(); }
template <typename T>
std::string Msg(const Result<T>& r) {
  return r.status().ToString();
}
// A lossless (PNG) partial mosaic of a constant `value` over w x h cells of `cell_m` whose
// top-left cell is (col0, row0), in UTM zone 31N, from vehicle 1.
wire::PartialMosaic ConstantPartial(uint64_t id, int64_t col0, int64_t row0, int w, int h,
                                    uint8_t value, double cell_m = 0.2);

}  // namespace fls::testing_detail
