// The contract's command-line behaviour of every executable: --help and --version exit 0,
// bad usage exits 2 with a one-line reason.
#include <gtest/gtest.h>

#include <fstream>

#include "fls/testing/test_support.h"

namespace fls {
namespace {

const char* const kExecutables[] = {"fls-subsea", "fls-link-sim", "fls-topside", "fls-demo",
                                    "fls-sim",    "fls-inspect",  "fls-bench",   "fls-linkbudget"};

std::string Exe(const std::string& name) { return test::BinDir() + "/" + name; }

class EveryExecutable : public ::testing::TestWithParam<const char*> {};

TEST_P(EveryExecutable, AnswersHelpWithUsage) {
  std::string out;
  EXPECT_EQ(test::RunCommand(Exe(GetParam()) + " --help", &out), 0);
  EXPECT_NE(out.find("Usage: "), std::string::npos) << out;
  EXPECT_NE(out.find("--help"), std::string::npos);
}

TEST_P(EveryExecutable, AnswersVersion) {
  std::string out;
  EXPECT_EQ(test::RunCommand(Exe(GetParam()) + " --version", &out), 0);
  EXPECT_NE(out.find(GetParam()), std::string::npos) << out;
}

TEST_P(EveryExecutable, RefusesAnUnknownFlagWithExitTwo) {
  std::string out;
  EXPECT_EQ(test::RunCommand(Exe(GetParam()) + " --no-such-flag", &out), 2);
  EXPECT_NE(out.find("no-such-flag"), std::string::npos) << out;
}

INSTANTIATE_TEST_SUITE_P(Cli, EveryExecutable, ::testing::ValuesIn(kExecutables),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (char& c : n) c = c == '-' ? '_' : c;
                           return n;
                         });

TEST(Cli, BadValuesAreUsageErrorsNamingTheField) {
  std::string out;
  EXPECT_EQ(test::RunCommand(Exe("fls-link-sim") + " --bitrate-bps -5", &out), 2);
  EXPECT_NE(out.find("bitrate_bps"), std::string::npos) << out;
  EXPECT_EQ(test::RunCommand(Exe("fls-link-sim") + " --bitrate-bps fast", &out), 2);
  EXPECT_EQ(test::RunCommand(Exe("fls-subsea") + " --link nowhere", &out), 2);
  EXPECT_NE(out.find("HOST:PORT"), std::string::npos) << out;
  EXPECT_EQ(test::RunCommand(Exe("fls-subsea") + " --jpeg-quality 0", &out), 2);
  EXPECT_NE(out.find("jpeg_quality"), std::string::npos) << out;
  EXPECT_EQ(test::RunCommand(Exe("fls-topside"), &out), 2);
  EXPECT_NE(out.find("out"), std::string::npos) << out;
  EXPECT_EQ(test::RunCommand(Exe("fls-topside") + " --out /tmp/x --command 'set_rnge {}'", &out),
            2);
  EXPECT_NE(out.find("set_rnge"), std::string::npos) << out;
  EXPECT_EQ(test::RunCommand(Exe("fls-demo") + " --out /tmp/x --scenario moon", &out), 2);
  EXPECT_NE(out.find("moon"), std::string::npos) << out;
}

TEST(Cli, MissingConfigFileIsNamed) {
  std::string out;
  EXPECT_EQ(test::RunCommand(Exe("fls-subsea") + " --config /nonexistent/s.pb.txt", &out), 2);
  EXPECT_NE(out.find("/nonexistent/s.pb.txt"), std::string::npos) << out;
}

TEST(Cli, PrintConfigShowsDefaultsAndFlagOverrides) {
  std::string out;
  ASSERT_EQ(test::RunCommand(Exe("fls-subsea") + " --print-config --frames 7", &out), 0);
  EXPECT_NE(out.find("frames: 7"), std::string::npos) << out;
  EXPECT_NE(out.find("jpeg_quality: 85"), std::string::npos) << out;
}

TEST(Cli, APortInUseIsARuntimeFailureNamingThePort) {
  // A relay holds a port; a second relay asked for the same port fails with exit 1 naming it.
  const std::string dir = test::TempDir("cli");
  const std::string exe = Exe("fls-link-sim");
  std::ofstream(dir + "/run.sh") << "set -u\n"
                                 << exe << " --subsea-port 0 --topside-port 0 > " << dir
                                 << "/ports.txt 2>/dev/null &\n"
                                 << "pid=$!\n"
                                 << "for i in $(seq 200); do grep -q topside_port " << dir
                                 << "/ports.txt && break; sleep 0.05; done\n"
                                 << "P=$(sed -n 's/.*subsea_port=\\([0-9]*\\).*/\\1/p' " << dir
                                 << "/ports.txt)\n"
                                 << "echo port=$P\n"
                                 << exe << " --subsea-port $P --topside-port 0\n"
                                 << "rc=$?\nkill $pid\nexit $rc\n";
  std::string out;
  EXPECT_EQ(test::RunCommand("bash " + dir + "/run.sh", &out), 1) << out;
  const auto at = out.find("port=");
  ASSERT_NE(at, std::string::npos) << out;
  const std::string port = out.substr(at + 5, out.find('\n', at) - at - 5);
  ASSERT_FALSE(port.empty()) << out;
  EXPECT_NE(out.find(":" + port + ":"), std::string::npos) << out;
}

}  // namespace
}  // namespace fls
