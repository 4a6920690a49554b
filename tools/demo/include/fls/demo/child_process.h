// A child process of fls-demo: started with posix_spawn, its stdout and stderr sent to files,
// signalled and reaped. Owns the process: the destructor kills and reaps one still running.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <optional>
#include <string>
#include <vector>

#include "fls/common/status.h"

namespace fls::demo {

class ChildProcess {
 public:
  // Starts `path` with `args` (argv[1..]); stdout to `stdout_path`, stderr to `stderr_path`.
  static Result<ChildProcess> Start(const std::string& path, const std::vector<std::string>& args,
                                    const std::string& stdout_path, const std::string& stderr_path);
  ChildProcess(ChildProcess&& other) noexcept;
  ChildProcess& operator=(ChildProcess&& other) noexcept;
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;
  ~ChildProcess();

  // The exit code if it has ended (reaping it), else nullopt. A death by signal is 128 + signo.
  std::optional<int> Poll();
  // Waits up to `timeout` for the end; nullopt if still running.
  std::optional<int> WaitFor(std::chrono::milliseconds timeout);
  void Signal(int signo);
  // SIGTERM, then SIGKILL after `grace`; returns the exit code.
  int Stop(std::chrono::milliseconds grace);

  const std::string& name() const { return name_; }
  pid_t pid() const { return pid_; }  // For /proc figures; the process may have ended.
  const std::string& stderr_path() const { return stderr_path_; }

 private:
  ChildProcess(pid_t pid, std::string name, std::string stderr_path)
      : pid_(pid), name_(std::move(name)), stderr_path_(std::move(stderr_path)) {}
  pid_t pid_ = -1;
  std::optional<int> exit_code_;
  std::string name_;
  std::string stderr_path_;
};

// Waits up to 20 s for fls-link-sim's "listening subsea_port=P topside_port=Q" line in its
// stdout file `path`; Unavailable, naming its log, if it exits or stays silent.
Status ReadLinkSimPorts(const std::string& path, ChildProcess& link, unsigned* subsea,
                        unsigned* topside);

// The operator console as fls-topside prints it on stdout.
struct ConsoleAddress {
  std::string url;        // "http://HOST:PORT/": the page, for a browser once logged in.
  std::string login_url;  // "http://HOST:PORT/login?token=SECRET": sets the browser's cookie.
  std::string token;      // SECRET: what a script sends as "Authorization: Bearer SECRET".
};

// Waits (up to 20 s) for fls-topside to print "console_login_url=URL" and "console_url=URL"
// into the file at `path` (its stdout); errors name the file and the process's log when it
// exits first.
Result<ConsoleAddress> ReadConsole(const std::string& path, ChildProcess& topside);

}  // namespace fls::demo
