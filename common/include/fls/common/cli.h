// What every executable shares on its command line: --help, --version, the contract's exit
// codes (0 success, 1 failure at run time, 2 bad usage) and a one-line reason on stderr.
#pragma once

#include <boost/program_options.hpp>
#include <optional>
#include <string>

#include "fls/common/status.h"

namespace fls {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;

// The project's version, e.g. "0.1.0".
const char* VersionString();

struct CliSpec {
  std::string program;   // e.g. "fls-subsea".
  std::string synopsis;  // e.g. "[--config FILE.pb.txt] [--link HOST:PORT]".
  std::string summary;   // One paragraph for --help.
};

// Parses argv against `options` (plus --help and --version, added here) into `*vm`. Returns an
// exit code when the program must stop now (help or version printed: 0; bad usage: 2, with a
// one-line reason on stderr), or nullopt to go on.
std::optional<int> ParseCommandLine(const CliSpec& spec,
                                    boost::program_options::options_description& options, int argc,
                                    char** argv, boost::program_options::variables_map* vm);

// The exit code for a daemon's or tool's failure: a value it was given beyond a documented
// bound (OutOfRange: a cell size for the sonar, say) is bad usage (2), found only once the input
// is open; everything else is a failure at run time (1).
inline int ExitCodeOf(const Status& status) {
  return status.code() == Status::Code::kOutOfRange ? kExitUsage : kExitFailure;
}

// Prints "program: message" on stderr and returns `code`.
int Fail(const std::string& program, const std::string& message, int code);

// Splits "HOST:PORT"; false (with `*error` set) when malformed or the port is not 1..65535.
bool ParseHostPort(const std::string& text, std::string* host, unsigned* port, std::string* error);

}  // namespace fls
