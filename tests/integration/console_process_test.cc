// fls-topside's console as a process: the login URL it prints and the secret it keeps, and
// what it does when idle connections outnumber its file descriptors (ulimit -n at start, or
// lowered while it runs).
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "fls/demo/child_process.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

using std::chrono::milliseconds;
using SteadyClock = std::chrono::steady_clock;

std::string Exe(const std::string& name) { return test::BinDir() + "/" + name; }

uint16_t PortOf(const std::string& url) {
  return static_cast<uint16_t>(std::stoi(url.substr(url.rfind(':') + 1)));
}

// A connection to 127.0.0.1:`port`, closed with the object; -1 when connect failed.
class Connection {
 public:
  explicit Connection(uint16_t port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(port);
    timeval tv{10, 0};  // A test that hangs fails instead.
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
    ::setsockopt(fd_, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) {
      ::close(fd_);
      fd_ = -1;
    }
  }
  ~Connection() {
    if (fd_ >= 0) ::close(fd_);
  }
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;
  bool ok() const { return fd_ >= 0; }

  // Sends `request` and reads the answer to its end (the request says Connection: close).
  std::string Exchange(const std::string& request) {
    if (::send(fd_, request.data(), request.size(), MSG_NOSIGNAL) !=
        static_cast<ssize_t>(request.size())) {
      return "";
    }
    std::string answer;
    char buf[4096];
    for (;;) {
      const ssize_t n = ::recv(fd_, buf, sizeof(buf), 0);
      if (n <= 0) break;
      answer.append(buf, static_cast<size_t>(n));
    }
    return answer;
  }

 private:
  int fd_ = -1;
};

// GET `target` with the console's Host and, if given, the secret; the status line's code, or
// 0 with no answer.
int Get(uint16_t port, const std::string& target, const std::string& token) {
  Connection c(port);
  if (!c.ok()) return 0;
  const std::string answer =
      c.Exchange("GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) + "\r\n" +
                 (token.empty() ? "" : "Authorization: Bearer " + token + "\r\n") +
                 "Connection: close\r\n\r\n");
  if (answer.rfind("HTTP/1.1 ", 0) != 0) return 0;
  return std::stoi(answer.substr(9, 3));
}

// A station with its console on a free port, its link to nowhere (no vehicle is needed).
// `ulimit_n`: the open-file limit it starts with (0: this process's).
Result<demo::ChildProcess> StartTopside(const std::string& dir, int ulimit_n = 0) {
  std::vector<std::string> args = {"--out", dir + "/out", "--link", "127.0.0.1:1", "--serve", "0"};
  if (ulimit_n == 0) {
    return demo::ChildProcess::Start(Exe("fls-topside"), args, dir + "/topside.out",
                                     dir + "/topside.err");
  }
  args.insert(args.begin(), {"-c", "ulimit -n " + std::to_string(ulimit_n) + " && exec \"$@\"",
                             "bash", Exe("fls-topside")});
  return demo::ChildProcess::Start("/bin/bash", args, dir + "/topside.out", dir + "/topside.err");
}

// Waits up to `timeout` for `done`; its last answer.
template <typename F>
bool WaitUntil(F done, std::chrono::seconds timeout) {
  const auto end = SteadyClock::now() + timeout;
  while (!done()) {
    if (SteadyClock::now() > end) return false;
    std::this_thread::sleep_for(milliseconds(50));
  }
  return true;
}

// This process opens hundreds of connections.
void RaiseOwnFileLimit() {
  rlimit l{};
  ASSERT_EQ(::getrlimit(RLIMIT_NOFILE, &l), 0);
  l.rlim_cur = l.rlim_max;
  ASSERT_EQ(::setrlimit(RLIMIT_NOFILE, &l), 0);
}

TEST(ConsoleProcess, PrintsALoginUrlAndKeepsItsSecretMode0600AcrossARestart) {
  const std::string dir = test::TempDir("console_login");
  std::string token;
  for (int life = 0; life < 2; ++life) {
    auto topside = StartTopside(dir);
    ASSERT_TRUE(topside.ok()) << topside.status().ToString();
    auto console = demo::ReadConsole(dir + "/topside.out", *topside);
    ASSERT_TRUE(console.ok()) << console.status().ToString();
    EXPECT_EQ(console->login_url, console->url + "login?token=" + console->token);
    EXPECT_EQ(console->token.size(), 64u);
    if (life == 0) token = console->token;
    EXPECT_EQ(console->token, token) << "life " << life;
    const std::string secret = dir + "/out/state/console.secret";
    EXPECT_EQ(test::ReadText(secret), token + "\n");
    struct stat st {};
    ASSERT_EQ(::stat(secret.c_str(), &st), 0);
    EXPECT_EQ(st.st_mode & 0777, 0600u);
    const uint16_t port = PortOf(console->url);
    EXPECT_EQ(Get(port, "/api/state", ""), 401);
    EXPECT_EQ(Get(port, "/api/state", std::string(64, '0')), 401);
    EXPECT_EQ(Get(port, "/api/state", token), 200);
    EXPECT_EQ(topside->Stop(milliseconds(5000)), 0);
  }
}

// The trial: more idle connections than file descriptors. The console caps its connections
// under the limit, closes the oldest idle, and still answers the operator, during and after.
TEST(ConsoleProcess, MoreIdleConnectionsThanUlimitNAllowsStillLetTheOperatorIn) {
  RaiseOwnFileLimit();
  const std::string dir = test::TempDir("console_ulimit");
  auto topside = StartTopside(dir, 256);
  ASSERT_TRUE(topside.ok()) << topside.status().ToString();
  auto console = demo::ReadConsole(dir + "/topside.out", *topside);
  ASSERT_TRUE(console.ok()) << console.status().ToString();
  const uint16_t port = PortOf(console->url);
  {
    std::vector<std::unique_ptr<Connection>> idle;
    for (int i = 0; i < 600; ++i) {
      idle.push_back(std::make_unique<Connection>(port));
      ASSERT_TRUE(idle.back()->ok()) << "connection " << i;
    }
    EXPECT_EQ(Get(port, "/api/state", console->token), 200);
  }
  EXPECT_EQ(Get(port, "/api/state", console->token), 200);
  const std::string err = test::ReadText(dir + "/topside.err");
  EXPECT_NE(err.find("at most 128 HTTP connections"), std::string::npos) << err;
  EXPECT_LT(err.size(), 4096u) << err;
  EXPECT_EQ(topside->Stop(milliseconds(5000)), 0);
}

// The open-file limit lowered under a running station (the caps no longer fit): accept fails
// with EMFILE; the console closes the oldest idle connection for the one waiting, logs a line
// per 10 s at most, and answers the operator.
TEST(ConsoleProcess, OutOfDescriptorsItLogsLittleAndAnswersAgainOnceConnectionsClose) {
  RaiseOwnFileLimit();
  const std::string dir = test::TempDir("console_emfile");
  auto topside = StartTopside(dir);
  ASSERT_TRUE(topside.ok()) << topside.status().ToString();
  auto console = demo::ReadConsole(dir + "/topside.out", *topside);
  ASSERT_TRUE(console.ok()) << console.status().ToString();
  const uint16_t port = PortOf(console->url);
  ASSERT_EQ(Get(port, "/api/state", console->token), 200);
  size_t open_fds = 0;
  for ([[maybe_unused]] const auto& e :
       std::filesystem::directory_iterator("/proc/" + std::to_string(topside->pid()) + "/fd")) {
    ++open_fds;
  }
  const rlimit low{open_fds + 16, open_fds + 16};
  ASSERT_EQ(::prlimit(topside->pid(), RLIMIT_NOFILE, &low, nullptr), 0);
  {
    std::vector<std::unique_ptr<Connection>> idle;
    for (int i = 0; i < 400; ++i) {
      idle.push_back(std::make_unique<Connection>(port));
      ASSERT_TRUE(idle.back()->ok()) << "connection " << i;
    }
    EXPECT_TRUE(WaitUntil(
        [&] {
          return test::ReadText(dir + "/topside.err").find("Too many open files") !=
                 std::string::npos;
        },
        std::chrono::seconds(20)))
        << test::ReadText(dir + "/topside.err");
    EXPECT_EQ(Get(port, "/api/state", console->token), 200);
  }
  EXPECT_EQ(Get(port, "/api/state", console->token), 200);
  const std::string err = test::ReadText(dir + "/topside.err");
  EXPECT_LT(err.size(), 4096u) << err;
  EXPECT_EQ(topside->Stop(milliseconds(5000)), 0);
}

}  // namespace
}  // namespace fls
