// Bad operating conditions, through the real executables: a port in use, a missing or
// unreadable input, a config with a wrong field or value end the process at once with one line
// naming what was wrong and where; a full disk while the vehicle spills mosaic tiles is a
// degraded mode that says so and goes on (docs/interfaces.md, "Bad operating conditions").
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "fls/common/files.h"
#include "fls/demo/child_process.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

using std::chrono::milliseconds;

std::string Exe(const std::string& name) { return test::BinDir() + "/" + name; }

// Runs `command`, stdout and stderr together; a process still running after 30 s is killed
// (timeout(1) answers 124), so a hang fails the test instead of stalling the suite.
int RunGuarded(const std::string& command, std::string* out) {
  return test::RunCommand("timeout -k 5 30 " + command + " </dev/null", out);
}

// The last non-empty line of `text`: where the executables put their reason for exiting.
std::string LastLine(const std::string& text) {
  size_t end = text.find_last_not_of('\n');
  if (end == std::string::npos) return "";
  const size_t begin = text.rfind('\n', end);
  return text.substr(begin == std::string::npos ? 0 : begin + 1,
                     end - (begin == std::string::npos ? 0 : begin + 1) + 1);
}

bool Has(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// A TCP port on 127.0.0.1 that this test listens on, so no one else can.
class HeldPort {
 public:
  HeldPort() {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof(a);
    EXPECT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
    EXPECT_EQ(::listen(fd_, 1), 0);
    EXPECT_EQ(::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len), 0);
    port_ = ntohs(a.sin_port);
  }
  ~HeldPort() { ::close(fd_); }
  HeldPort(const HeldPort&) = delete;
  HeldPort& operator=(const HeldPort&) = delete;

  std::string port() const { return std::to_string(port_); }
  std::string address() const { return "127.0.0.1:" + port(); }

 private:
  int fd_ = -1;
  unsigned port_ = 0;
};

TEST(BadConditions, LinkSimWithAPortInUseExitsAtOnceNamingTheAddress) {
  const HeldPort held;
  for (const std::string side : {"--subsea-port", "--topside-port"}) {
    const std::string other = side == "--subsea-port" ? "--topside-port" : "--subsea-port";
    std::string out;
    EXPECT_EQ(
        RunGuarded(Exe("fls-link-sim") + " " + side + " " + held.port() + " " + other + " 0", &out),
        1)
        << out;
    const std::string line = LastLine(out);
    EXPECT_TRUE(Has(line, "fls-link-sim: ")) << out;
    EXPECT_TRUE(Has(line, held.address())) << out;
    EXPECT_TRUE(Has(line, "in use")) << out;
  }
}

TEST(BadConditions, TopsideWithItsConsolePortInUseExitsAtOnceNamingTheAddress) {
  const HeldPort held;
  const std::string dir = test::TempDir("bad_topside_port");
  std::string out;
  EXPECT_EQ(RunGuarded(Exe("fls-topside") + " --out " + dir + "/out --link 127.0.0.1:1 --serve " +
                           held.port(),
                       &out),
            1)
      << out;
  const std::string line = LastLine(out);
  EXPECT_TRUE(Has(line, "fls-topside: ")) << out;
  EXPECT_TRUE(Has(line, held.address())) << out;
  EXPECT_TRUE(Has(line, "in use")) << out;
}

// Each daemon's config file: missing, a directory, unreadable (where the check can work).
class EveryDaemon : public ::testing::TestWithParam<std::string> {
 protected:
  // The daemon with `args`, and what else it needs to get as far as reading its files.
  std::string Command(const std::string& args) const {
    const std::string& exe = GetParam();
    std::string extra;
    if (exe == "fls-topside") extra = " --out " + test::TempDir("bad_topside_out") + "/out";
    return Exe(exe) + " " + args + extra;
  }
};

TEST_P(EveryDaemon, AMissingConfigFileIsOneLineNamingIt) {
  const std::string path = test::TempDir("bad_config") + "/none.pb.txt";
  std::string out;
  EXPECT_EQ(RunGuarded(Command("--config " + path), &out), 2) << out;
  EXPECT_TRUE(Has(LastLine(out), GetParam() + ": " + path + ": cannot open")) << out;
}

TEST_P(EveryDaemon, AConfigThatIsADirectoryIsOneLineNamingIt) {
  const std::string dir = test::TempDir("bad_config_dir");
  std::string out;
  EXPECT_EQ(RunGuarded(Command("--config " + dir), &out), 2) << out;
  EXPECT_TRUE(Has(LastLine(out), GetParam() + ": " + dir + ": ")) << out;
}

TEST_P(EveryDaemon, AnUnreadableConfigFileIsOneLineNamingIt) {
  if (::geteuid() == 0) {
    GTEST_SKIP() << "running as root, who reads a mode-000 file anyway: the check cannot work";
  }
  const std::string path = test::TempDir("bad_config_mode") + "/locked.pb.txt";
  std::ofstream(path) << "\n";
  ASSERT_EQ(::chmod(path.c_str(), 0), 0);
  std::string out;
  EXPECT_EQ(RunGuarded(Command("--config " + path), &out), 2) << out;
  EXPECT_TRUE(Has(LastLine(out), GetParam() + ": " + path + ": cannot open")) << out;
}

TEST_P(EveryDaemon, AWrongFieldNameInTheConfigNamesTheFileLineAndField) {
  const std::string path = test::TempDir("bad_config_field") + "/c.pb.txt";
  std::ofstream(path) << "# a comment\nno_such_field: 3\n";
  std::string out;
  EXPECT_EQ(RunGuarded(Command("--config " + path), &out), 2) << out;
  const std::string line = LastLine(out);
  EXPECT_TRUE(Has(line, GetParam() + ": " + path + ": line 2, column ")) << out;
  EXPECT_TRUE(Has(line, "no_such_field")) << out;
}

INSTANTIATE_TEST_SUITE_P(Daemons, EveryDaemon,
                         ::testing::Values("fls-subsea", "fls-topside", "fls-link-sim"),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (char& c : n) c = c == '-' ? '_' : c;
                           return n;
                         });

TEST(BadConditions, AValueOfTheWrongTypeInTheConfigNamesTheFileLineAndField) {
  const std::string path = test::TempDir("bad_config_value") + "/s.pb.txt";
  std::ofstream(path) << "sim {\n  frames: many\n}\n";
  std::string out;
  EXPECT_EQ(RunGuarded(Exe("fls-subsea") + " --config " + path, &out), 2) << out;
  const std::string line = LastLine(out);
  EXPECT_TRUE(Has(line, "fls-subsea: " + path + ": line 2, column ")) << out;
  EXPECT_TRUE(Has(line, "frames: many")) << out;
}

TEST(BadConditions, AnOutOfRangeValueInTheConfigNamesTheFileAndField) {
  const std::string path = test::TempDir("bad_config_range") + "/s.pb.txt";
  std::ofstream(path) << "partials {\n  jpeg_quality: 0\n}\n";
  std::string out;
  EXPECT_EQ(RunGuarded(Exe("fls-subsea") + " --config " + path, &out), 2) << out;
  const std::string line = LastLine(out);
  EXPECT_TRUE(Has(line, path)) << out;
  EXPECT_TRUE(Has(line, "jpeg_quality")) << out;
}

TEST(BadConditions, AnOutOfRangeValueInTheStationsConfigNamesTheFileLineAndField) {
  const std::string dir = test::TempDir("bad_topside_range");
  const std::string path = dir + "/t.pb.txt";
  std::ofstream(path) << "out_dir: \"" << dir << "/out\"\n"
                      << "link {\n  port: 4002\n  fec_group: 65\n}\n";
  std::string out;
  EXPECT_EQ(RunGuarded(Exe("fls-topside") + " --config " + path, &out), 2) << out;
  EXPECT_EQ(LastLine(out), "fls-topside: config: link.fec_group must be 0..64 (" + path +
                               " line 4 sets link.fec_group)")
      << out;
}

TEST(BadConditions, AMissingOrDirectoryInputIsOneLineNamingIt) {
  const std::string dir = test::TempDir("bad_input");
  for (const std::string& input : std::vector<std::string>{dir + "/none.flsr", dir}) {
    for (const std::string& mode :
         std::vector<std::string>{" --offline --out " + dir + "/out", " --link 127.0.0.1:1"}) {
      std::string out;
      EXPECT_NE(RunGuarded(Exe("fls-subsea") + " --input " + input + mode, &out), 0) << out;
      const std::string line = LastLine(out);
      EXPECT_TRUE(Has(line, "fls-subsea: ")) << out;
      EXPECT_TRUE(Has(line, input + ": cannot open")) << out;
    }
  }
}

TEST(BadConditions, AnUnreadableInputIsOneLineNamingIt) {
  if (::geteuid() == 0) {
    GTEST_SKIP() << "running as root, who reads a mode-000 file anyway: the check cannot work";
  }
  const std::string dir = test::TempDir("bad_input_mode");
  const std::string input = dir + "/locked.flsr";
  std::ofstream(input) << "FLSR";
  ASSERT_EQ(::chmod(input.c_str(), 0), 0);
  std::string out;
  EXPECT_NE(RunGuarded(Exe("fls-subsea") + " --input " + input + " --offline --out " + dir + "/out",
                       &out),
            0)
      << out;
  EXPECT_TRUE(Has(LastLine(out), input + ": cannot open")) << out;
}

TEST(BadConditions, AMissingKeyFileIsOneLineNamingIt) {
  const std::string dir = test::TempDir("bad_key");
  std::string out;
  EXPECT_NE(RunGuarded(Exe("fls-subsea") + " --link 127.0.0.1:1 --key-file " + dir + "/none.key" +
                           " --state-dir " + dir + "/state",
                       &out),
            0)
      << out;
  EXPECT_TRUE(Has(LastLine(out), dir + "/none.key")) << out;
}

// fls-subsea spilling its mosaic under a file size limit smaller than a tile file (as a full
// disk): it says so once, counts the failed writes in its statistics, and finishes the mission.
TEST(BadConditions, AFullDiskWhileSpillingTilesKeepsTheVehicleGoingAndSaysSo) {
  const std::string dir = test::TempDir("bad_spill_full");
  {
    std::ofstream(dir + "/s.pb.txt")
        << "mosaic {\n  memory_budget_mb: 1\n  spill_dir: \"" << dir << "/spill\"\n}\n";
  }
  // Ignored in the shell, SIGXFSZ stays ignored through exec: writes past the limit fail with
  // EFBIG instead of killing the process. ulimit -f counts 1,024-byte blocks: 64 kB is less than
  // one tile file (512 kB) and more than the statistics and log.
  const std::string command =
      "trap '' XFSZ; ulimit -f 64; exec " + Exe("fls-subsea") + " --config " + dir +
      "/s.pb.txt --link 127.0.0.1:1 --frames 150 --cell-m 0.02 --warp 50 --stats-every 1" +
      " --stats-json " + dir + "/subsea.json";
  auto child = demo::ChildProcess::Start("/bin/bash", {"-c", command}, dir + "/subsea.out",
                                         dir + "/subsea.log");
  ASSERT_OK(child);
  // The mission's 15 s of pings take 0.3 s at --warp 50; allow a loaded machine 60 s.
  bool complete = false;
  for (int i = 0; i < 600 && !complete; ++i) {
    if (child->WaitFor(milliseconds(100))) break;  // Ended early: the checks below say why.
    const auto stats = ReadJsonFile(dir + "/subsea.json");  // Not there at first.
    complete = stats.ok() && stats->value("mission_complete", false);
  }
  ASSERT_TRUE(complete) << test::ReadText(dir + "/subsea.log");
  EXPECT_EQ(child->Stop(milliseconds(10000)), 0) << test::ReadText(dir + "/subsea.log");

  const nlohmann::json s = test::ReadJson(dir + "/subsea.json");
  EXPECT_EQ(s.value("frames_processed", 0), 150) << s.dump();
  const nlohmann::json spill = s.value("mosaic_spill", nlohmann::json::object());
  EXPECT_TRUE(spill.value("enabled", false)) << s.dump();
  EXPECT_GE(spill.value("write_failures", 0), 1) << s.dump();
  EXPECT_TRUE(spill.value("writes_paused", false)) << s.dump();
  EXPECT_EQ(spill.value("tile_writes", 1), 0) << s.dump();
  EXPECT_GT(spill.value("memory_bytes", 0), 1 << 20) << "beyond the budget: " << s.dump();
  // Said once, on one line, naming the directory and why.
  const std::string log = test::ReadText(dir + "/subsea.log");
  size_t said = 0;
  for (size_t at = log.find("spilling paused"); at != std::string::npos;
       at = log.find("spilling paused", at + 1)) {
    ++said;
  }
  EXPECT_EQ(said, 1u) << log;
  EXPECT_TRUE(Has(log, dir + "/spill")) << log;
  EXPECT_TRUE(Has(log, "File too large")) << log;
  // No partial tile file was left behind.
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir + "/spill")) {
    EXPECT_FALSE(e.is_regular_file()) << e.path();
  }
}

}  // namespace
}  // namespace fls
