#include "fls/common/config_util.h"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace fls
