// Shared helpers for the test suites.
#pragma once

#include <gtest/gtest.h>

#include <string>

#include "fls/common/status.h"

namespace fls::test {

// Where the built executables are: $FLS_BIN_DIR, else this build's bin/.
std::string BinDir();
// The repository root: $FLS_SOURCE_DIR, else the tree this build came from.
std::string SourceDir();
// A fresh, empty directory under the system temp dir, unique to this test.
std::string TempDir(const std::string& tag);

// Runs a shell command; returns its exit status (0..255) and captures stdout+stderr.
int RunCommand(const std::string& command, std::string* output);

}  // namespace fls::test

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
}  // namespace fls::testing_detail
