// AppendLog: records survive reopening; a torn or damaged tail is cut off and said, and new
// records follow the good ones.
#include "fls/common/append_log.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "fls/common/framing.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

std::vector<uint8_t> Rec(const std::string& s) { return {s.begin(), s.end()}; }

std::vector<std::string> Replay(const std::string& path, std::string* note = nullptr) {
  std::vector<std::string> got;
  auto log = AppendLog::Open(
      path, [&](std::span<const uint8_t> r) { got.emplace_back(r.begin(), r.end()); });
  EXPECT_TRUE(log.ok()) << log.status().ToString();
  if (note && log.ok()) *note = (*log)->replay_note();
  return got;
}

TEST(AppendLog, RecordsComeBackInOrderAfterReopening) {
  const std::string path = test::TempDir("append_log") + "/log";
  {
    auto log = AppendLog::Open(path, [](std::span<const uint8_t>) { FAIL() << "empty at first"; });
    ASSERT_TRUE(log.ok());
    for (const char* r : {"one", "", "three"}) ASSERT_TRUE((*log)->Append(Rec(r)).ok());
    EXPECT_EQ((*log)->records(), 3u);
  }
  EXPECT_EQ(Replay(path), (std::vector<std::string>{"one", "", "three"}));
  {
    auto log = AppendLog::Open(path, [](std::span<const uint8_t>) {});
    ASSERT_TRUE(log.ok());
    ASSERT_TRUE((*log)->Append(Rec("four")).ok());
  }
  EXPECT_EQ(Replay(path), (std::vector<std::string>{"one", "", "three", "four"}));
}

TEST(AppendLog, ATornTailIsCutAndNewRecordsFollowTheGoodOnes) {
  const std::string path = test::TempDir("append_log_torn") + "/log";
  {
    auto log = AppendLog::Open(path, [](std::span<const uint8_t>) {});
    ASSERT_TRUE(log.ok());
    ASSERT_TRUE((*log)->Append(Rec("kept")).ok());
  }
  const auto good_size = std::filesystem::file_size(path);
  {  // A crash halfway through writing the next record.
    const auto frame = EncodeFrame(Rec("lost in the crash"));
    std::ofstream out(path, std::ios::app | std::ios::binary);
    out.write(reinterpret_cast<const char*>(frame.data()), 20);
  }
  std::string note;
  {
    std::vector<std::string> got;
    auto log = AppendLog::Open(
        path, [&](std::span<const uint8_t> r) { got.emplace_back(r.begin(), r.end()); });
    ASSERT_TRUE(log.ok());
    EXPECT_EQ(got, std::vector<std::string>{"kept"});
    note = (*log)->replay_note();
    EXPECT_EQ(std::filesystem::file_size(path), good_size);
    ASSERT_TRUE((*log)->Append(Rec("after")).ok());
  }
  EXPECT_NE(note.find("torn"), std::string::npos) << note;
  EXPECT_NE(note.find("byte " + std::to_string(good_size)), std::string::npos) << note;
  EXPECT_EQ(Replay(path), (std::vector<std::string>{"kept", "after"}));
}

// Writes the records "a", "bbbbbbbb" and "c" to `path`, then flips a byte of the second's
// payload.
void WriteThreeAndDamageTheSecond(const std::string& path) {
  {
    auto log = AppendLog::Open(path, [](std::span<const uint8_t>) {});
    ASSERT_TRUE(log.ok());
    for (const char* r : {"a", "bbbbbbbb", "c"}) ASSERT_TRUE((*log)->Append(Rec(r)).ok());
  }
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  f.seekp(static_cast<std::streamoff>(kFrameHeaderBytes + 1 + kFrameHeaderBytes + 3));
  f.put('X');
}

TEST(AppendLog, ADamagedRecordStopsTheReplayThereAndSaysWhere) {
  const std::string path = test::TempDir("append_log_bad") + "/log";
  ASSERT_NO_FATAL_FAILURE(WriteThreeAndDamageTheSecond(path));
  std::string note;
  EXPECT_EQ(Replay(path, &note), std::vector<std::string>{"a"});
  EXPECT_NE(note.find("bad record"), std::string::npos) << note;
  EXPECT_NE(note.find("1 records before it are kept"), std::string::npos) << note;
}

TEST(AppendLog, AFileItCannotCreateIsAnErrorNamingIt) {
  auto log = AppendLog::Open("/nonexistent/dir/log", [](std::span<const uint8_t>) {});
  ASSERT_FALSE(log.ok());
  EXPECT_NE(log.status().message().find("/nonexistent/dir/log"), std::string::npos);
}

AppendLogOptions Strict() {
  AppendLogOptions o;
  o.strict = true;
  return o;
}

TEST(AppendLog, StrictADamagedRecordIsCorruptionNamingItsIndexAndOffsetAndCutsNothing) {
  const std::string path = test::TempDir("append_log_strict") + "/log";
  ASSERT_NO_FATAL_FAILURE(WriteThreeAndDamageTheSecond(path));
  const auto size = std::filesystem::file_size(path);
  auto log = AppendLog::Open(
      path, [](std::span<const uint8_t>) { return Status::Ok(); }, Strict());
  ASSERT_FALSE(log.ok());
  EXPECT_EQ(log.status().code(), Status::Code::kCorruption);
  EXPECT_NE(log.status().message().find(path + ": record 1 at byte " +
                                        std::to_string(kFrameHeaderBytes + 1) + ": "),
            std::string::npos)
      << log.status().message();
  EXPECT_EQ(std::filesystem::file_size(path), size);  // Left for a person to look at.
}

TEST(AppendLog, StrictStillCutsATornLastRecord) {
  const std::string path = test::TempDir("append_log_strict_torn") + "/log";
  {
    auto log = AppendLog::Open(path, [](std::span<const uint8_t>) {});
    ASSERT_TRUE(log.ok());
    ASSERT_TRUE((*log)->Append(Rec("kept")).ok());
  }
  const auto good_size = std::filesystem::file_size(path);
  {
    const auto frame = EncodeFrame(Rec("lost in the crash"));
    std::ofstream out(path, std::ios::app | std::ios::binary);
    out.write(reinterpret_cast<const char*>(frame.data()), 20);
  }
  auto log = AppendLog::Open(
      path, [](std::span<const uint8_t>) { return Status::Ok(); }, Strict());
  ASSERT_TRUE(log.ok()) << log.status().ToString();
  EXPECT_NE((*log)->replay_note().find("torn last record"), std::string::npos);
  EXPECT_EQ(std::filesystem::file_size(path), good_size);
}

TEST(AppendLog, ARecordTheReaderRefusesEndsOpenNamingIt) {
  const std::string path = test::TempDir("append_log_refused") + "/log";
  {
    auto log = AppendLog::Open(path, [](std::span<const uint8_t>) {});
    ASSERT_TRUE(log.ok());
    for (const char* r : {"a", "b"}) ASSERT_TRUE((*log)->Append(Rec(r)).ok());
  }
  auto log = AppendLog::Open(
      path,
      [](std::span<const uint8_t> r) {
        return r[0] == 'b' ? Status::Corruption("no b here") : Status::Ok();
      },
      AppendLogOptions{});
  ASSERT_FALSE(log.ok());
  EXPECT_NE(log.status().message().find(path + ": record 1 at byte " +
                                        std::to_string(kFrameHeaderBytes + 1) + ": no b here"),
            std::string::npos)
      << log.status().message();
}

TEST(AppendLog, ALockedLogRefusesASecondOpenerUntilTheFirstCloses) {
  const std::string path = test::TempDir("append_log_lock") + "/log";
  AppendLogOptions locked;
  locked.lock = true;
  auto none = [](std::span<const uint8_t>) { return Status::Ok(); };
  auto first = AppendLog::Open(path, none, locked);
  ASSERT_TRUE(first.ok());
  auto second = AppendLog::Open(path, none, locked);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), Status::Code::kUnavailable);
  EXPECT_NE(second.status().message().find(path + ": in use"), std::string::npos);
  first = Status::IoError("closed");  // Drops the first log, and its lock.
  EXPECT_TRUE(AppendLog::Open(path, none, locked).ok());
}

}  // namespace
}  // namespace fls
