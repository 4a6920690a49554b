#include "fls/demo/child_process.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <thread>

extern char** environ;

namespace fls::demo {

Result<ChildProcess> ChildProcess::Start(const std::string& path,
                                         const std::vector<std::string>& args,
                                         const std::string& stdout_path,
                                         const std::string& stderr_path) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, stdout_path.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, stderr_path.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(path.c_str()));
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  // The child starts with no signal blocked, whatever the caller blocks (fls-demo --serve
  // blocks SIGINT and SIGTERM to wait for them), so the daemons can be stopped.
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t none;
  sigemptyset(&none);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, path.c_str(), &actions, &attr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  if (rc != 0) return Status::IoError(path + ": cannot start: " + std::strerror(rc));
  return ChildProcess(pid, std::filesystem::path(path).filename().string(), stderr_path);
}

ChildProcess::ChildProcess(ChildProcess&& o) noexcept
    : pid_(std::exchange(o.pid_, -1)),
      exit_code_(o.exit_code_),
      name_(std::move(o.name_)),
      stderr_path_(std::move(o.stderr_path_)) {}

ChildProcess& ChildProcess::operator=(ChildProcess&& o) noexcept {
  if (this != &o) {
    if (pid_ > 0 && !exit_code_) Stop(std::chrono::milliseconds(2000));
    pid_ = std::exchange(o.pid_, -1);
    exit_code_ = o.exit_code_;
    name_ = std::move(o.name_);
    stderr_path_ = std::move(o.stderr_path_);
  }
  return *this;
}

ChildProcess::~ChildProcess() {
  if (pid_ > 0 && !exit_code_) Stop(std::chrono::milliseconds(2000));
}

std::optional<int> ChildProcess::Poll() {
  if (exit_code_ || pid_ <= 0) return exit_code_;
  int status = 0;
  const pid_t r = ::waitpid(pid_, &status, WNOHANG);
  if (r == pid_) {
    exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  } else if (r < 0 && errno == ECHILD) {
    exit_code_ = 255;
  }
  return exit_code_;
}

std::optional<int> ChildProcess::WaitFor(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!Poll()) {
    if (std::chrono::steady_clock::now() >= deadline) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return exit_code_;
}

void ChildProcess::Signal(int signo) {
  if (pid_ > 0 && !Poll()) ::kill(pid_, signo);
}

int ChildProcess::Stop(std::chrono::milliseconds grace) {
  Signal(SIGTERM);
  if (auto code = WaitFor(grace)) return *code;
  Signal(SIGKILL);
  return WaitFor(std::chrono::milliseconds(5000)).value_or(255);
}

namespace {

// Waits up to 20 s for a line of the file at `path` (a child's stdout) that matches `re`; its
// groups, or Unavailable naming `what` and the child's log if it exits first or stays silent.
Result<std::vector<std::string>> WaitForLine(const std::string& path, ChildProcess& child,
                                             const std::regex& re, const std::string& what) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (std::chrono::steady_clock::now() < deadline) {
    std::ifstream in(path);
    std::string line;
    std::smatch m;
    while (std::getline(in, line)) {
      if (std::regex_search(line, m, re)) return std::vector<std::string>(m.begin(), m.end());
    }
    if (auto code = child.Poll()) {
      return Status::Unavailable(child.name() + " exited with " + std::to_string(*code) +
                                 " before " + what + "; see " + child.stderr_path());
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return Status::Unavailable(child.name() + " did not report " + what + " within 20 s; see " +
                             child.stderr_path());
}

}  // namespace

Status ReadLinkSimPorts(const std::string& path, ChildProcess& link, unsigned* subsea,
                        unsigned* topside) {
  auto m = WaitForLine(path, link, std::regex("subsea_port=([0-9]+) topside_port=([0-9]+)"),
                       "its ports");
  if (!m.ok()) return m.status();
  *subsea = static_cast<unsigned>(std::stoul((*m)[1]));
  *topside = static_cast<unsigned>(std::stoul((*m)[2]));
  return Status::Ok();
}

Result<ConsoleAddress> ReadConsole(const std::string& path, ChildProcess& topside) {
  // The login line comes first: once console_url= is there, both are.
  auto url = WaitForLine(path, topside, std::regex("console_url=(\\S+)"), "its console");
  if (!url.ok()) return url.status();
  auto login = WaitForLine(path, topside, std::regex("console_login_url=(\\S+token=([0-9a-f]+))"),
                           "its console's login");
  if (!login.ok()) return login.status();
  return ConsoleAddress{(*url)[1], (*login)[1], (*login)[2]};
}

}  // namespace fls::demo
