#include "fls/common/config_util.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <filesystem>
#include <fstream>

#include "fls/common/files.h"
#include "fls/common/limits.h"
#include "fls/proto/config.pb.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

TEST(ConfigUtil, ParsesTextFormatOverDefaults) {
  config::SubseaConfig c;
  ASSERT_OK(ParseTextConfig("vehicle_id: 7\nsim { frames: 33 }", "test", &c));
  EXPECT_EQ(c.vehicle_id(), 7u);
  EXPECT_EQ(c.sim().frames(), 33u);
  EXPECT_EQ(c.partials().jpeg_quality(), 85u);  // Default.
}

TEST(ConfigUtil, ErrorNamesTheSourceLineAndColumn) {
  config::SubseaConfig c;
  const Status s = ParseTextConfig("vehicle_id: 7\nsim { framez: 3 }", "mission.pb.txt", &c);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("mission.pb.txt"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("line 2"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("framez"), std::string::npos) << s.message();
}

TEST(ConfigUtil, RefusesAValueOfTheWrongType) {
  config::LinkSimConfig c;
  const Status s = ParseTextConfig("bitrate_bps: \"fast\"", "x", &c);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("line 1"), std::string::npos) << s.message();
}

TEST(ConfigUtil, AValueOfTheWrongTypeIsShownWithItsLineSoTheFieldIsNamed) {
  config::SubseaConfig c;
  const Status s = ParseTextConfig("vehicle_id: 7\nsim {\n  frames: many\n}\n", "s.pb.txt", &c);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("s.pb.txt: line 3, column "), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("(in 'frames: many')"), std::string::npos) << s.message();
}

TEST(ConfigUtil, WhereConfigSetsNamesTheLineOfTheFieldAValidationErrorIsAbout) {
  const std::string path = test::TempDir("config_where") + "/s.pb.txt";
  std::ofstream(path) << "vehicle_id: 7\n\npartials {\n  every_frames: 4\n  jpeg_quality: 0\n}\n";
  const config::SubseaConfig prototype;
  EXPECT_EQ(WhereConfigSets(path, prototype, "partials.jpeg_quality must be 1..100"),
            " (" + path + " line 5 sets partials.jpeg_quality)");
  EXPECT_EQ(WhereConfigSets(path, prototype, "vehicle_id must be 1..65535"),
            " (" + path + " line 1 sets vehicle_id)");
  // Not in the file (a default or a flag's value): nothing to point at but the message's own
  // enclosing field, if the file sets that.
  EXPECT_EQ(WhereConfigSets(path, prototype, "partials.codec 'x' is not known"),
            " (" + path + " line 3 sets partials)");
  EXPECT_EQ(WhereConfigSets(path, prototype, "mosaic.cell_m must be in [0, 100)"), "");
  EXPECT_EQ(WhereConfigSets(path + ".none", prototype, "vehicle_id must be 1..65535"), "");
}

TEST(ConfigUtil, ADirectoryIsRefusedNotReadAsAnEmptyConfig) {
  const std::string dir = test::TempDir("config_dir");
  config::LinkSimConfig c;
  const Status s = LoadTextConfig(dir, &c);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), dir + ": cannot open config file: it is a directory");
}

TEST(ConfigUtil, MissingFileIsNamed) {
  config::LinkSimConfig c;
  const Status s = LoadTextConfig("/nonexistent/link.pb.txt", &c);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("/nonexistent/link.pb.txt"), std::string::npos);
}

TEST(ConfigUtil, PrintedConfigShowsEveryDefaultAndParsesBack) {
  config::LinkSimConfig c;
  c.set_bitrate_bps(80);
  const std::string text = ConfigToText(c);
  EXPECT_NE(text.find("bitrate_bps: 80"), std::string::npos) << text;
  EXPECT_NE(text.find("topside_port: 4002"), std::string::npos) << text;
  EXPECT_NE(text.find("max_queued_frames: 10000"), std::string::npos) << text;
  config::LinkSimConfig back;
  ASSERT_OK(ParseTextConfig(text, "printed", &back));
  EXPECT_EQ(back.bitrate_bps(), 80);
  EXPECT_TRUE(back.has_topside_port());
}

TEST(ConfigUtil, RefusesDevicesPipesAndDirectoriesAsConfigsNamingWhatTheyAre) {
  config::SubseaConfig c;
  for (const auto& [path, kind] :
       {std::pair{"/dev/zero", "a character device"},
        std::pair{"/dev/urandom", "a character device"}, std::pair{"/tmp", "a directory"}}) {
    const Status s = LoadTextConfig(path, &c);
    ASSERT_FALSE(s.ok()) << path;
    EXPECT_EQ(s.code(), Status::Code::kInvalidArgument) << path;
    EXPECT_NE(s.message().find(kind), std::string::npos) << s.message();
    EXPECT_NE(s.message().find(path), std::string::npos) << s.message();
  }
  const std::string fifo = test::TempDir("config_fifo") + "/config.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const Status s = LoadTextConfig(fifo, &c);  // Would block for ever if it were opened.
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("a pipe"), std::string::npos) << s.message();
}

TEST(ConfigUtil, RefusesAConfigLargerThanTheBound) {
  const std::string path = test::TempDir("config_big") + "/big.pb.txt";
  {
    std::ofstream out(path);
    const std::string line = "# a comment that makes the file long\n";
    for (uint64_t n = 0; n <= limits::kMaxTextFileBytes; n += line.size()) out << line;
    out << "vehicle_id: 3\n";
  }
  config::SubseaConfig c;
  const Status s = LoadTextConfig(path, &c);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("the limit is " + std::to_string(limits::kMaxTextFileBytes)),
            std::string::npos)
      << s.message();
  // With a larger bound it is read.
  auto text = ReadConfigText(path, limits::kMaxTextFileBytes * 2);
  ASSERT_OK(text);
  ASSERT_OK(ParseTextConfig(*text, path, &c));
  EXPECT_EQ(c.vehicle_id(), 3u);
}

TEST(Files, ADurableWriteReplacesTheFileWholeAndLeavesNoTemporary) {
  const std::string dir = test::TempDir("files_durable");
  const std::string path = dir + "/state.bin";
  const std::vector<uint8_t> a(1000, 1), b(10, 2);
  ASSERT_OK(WriteFileDurable(path, a));
  ASSERT_OK(WriteFileDurable(path, b));
  auto got = ReadFileBytes(path);
  ASSERT_OK(got);
  EXPECT_EQ(*got, b);
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir),
                          std::filesystem::directory_iterator()),
            1);
  const Status s = WriteFileDurable(dir + "/missing/state.bin", a);
  EXPECT_EQ(s.code(), Status::Code::kIoError);
  EXPECT_NE(s.message().find("missing/state.bin.tmp."), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("cannot create"), std::string::npos) << s.message();
}

TEST(Files, AnOutputPathIsCheckedBeforeAnythingIsWritten) {
  const std::string dir = test::TempDir("output_check");
  EXPECT_OK(CheckOutputFile(dir + "/stats.json"));
  const Status is_dir = CheckOutputFile(dir);
  ASSERT_FALSE(is_dir.ok());
  EXPECT_NE(is_dir.message().find("is a directory"), std::string::npos) << is_dir.message();
  const Status no_parent = CheckOutputFile(dir + "/missing/stats.json");
  ASSERT_FALSE(no_parent.ok());
  EXPECT_NE(no_parent.message().find("does not exist"), std::string::npos) << no_parent.message();
  // Writing onto a directory says so (it once said "cannot rename into place: Success").
  const Status write = WriteJsonFile(dir, nlohmann::json::object());
  ASSERT_FALSE(write.ok());
  EXPECT_NE(write.message().find("it is a directory"), std::string::npos) << write.message();
}

}  // namespace
}  // namespace fls
