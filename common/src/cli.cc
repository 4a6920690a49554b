#include "fls/common/cli.h"

#include <charconv>
#include <iostream>

namespace fls {

namespace po = boost::program_options;

const char* VersionString() { return FLS_VERSION_STRING; }

namespace {

template <typename T>
bool Holds(const po::value_semantic* semantic) {
  return dynamic_cast<const po::typed_value<T>*>(semantic) != nullptr;
}

// Boost reads "-1" for an unsigned option as its two's complement (2^32 - 1): refused here.
bool IsUnsigned(const po::value_semantic* s) {
  return Holds<unsigned short>(s) || Holds<unsigned>(s) || Holds<unsigned long>(s) ||
         Holds<unsigned long long>(s);
}

}  // namespace

std::optional<int> ParseCommandLine(const CliSpec& spec, po::options_description& options, int argc,
                                    char** argv, po::variables_map* vm) {
  options.add_options()("help,h", "print this help and exit")("version",
                                                              "print the version and exit");
  try {
    const po::parsed_options parsed = po::command_line_parser(argc, argv).options(options).run();
    for (const po::option& o : parsed.options) {
      const po::option_description* d = options.find_nothrow(o.string_key, false);
      if (d == nullptr || !IsUnsigned(d->semantic().get())) continue;
      for (const std::string& v : o.value) {
        if (v.find('-') != std::string::npos) {
          std::cerr << spec.program << ": --" << o.string_key << " " << v
                    << ": a whole number >= 0 is needed (see " << spec.program << " --help)\n";
          return kExitUsage;
        }
      }
    }
    po::store(parsed, *vm);
    if (vm->count("help")) {
      std::cout << "Usage: " << spec.program << " " << spec.synopsis << "\n\n"
                << spec.summary << "\n\n"
                << options << "\nExit status: 0 success, 1 failure at run time, 2 bad usage.\n";
      return kExitOk;
    }
    if (vm->count("version")) {
      std::cout << spec.program << " " << VersionString() << "\n";
      return kExitOk;
    }
    po::notify(*vm);
  } catch (const po::error& e) {
    std::cerr << spec.program << ": " << e.what() << " (see " << spec.program << " --help)\n";
    return kExitUsage;
  }
  return std::nullopt;
}

int Fail(const std::string& program, const std::string& message, int code) {
  std::cerr << program << ": " << message << "\n";
  return code;
}

bool ParseHostPort(const std::string& text, std::string* host, unsigned* port, std::string* error) {
  const auto colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == text.size()) {
    *error = "'" + text + "' is not HOST:PORT";
    return false;
  }
  unsigned value = 0;
  const char* first = text.data() + colon + 1;
  const char* last = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(first, last, value);
  if (ec != std::errc() || ptr != last || value == 0 || value > 65535) {
    *error = "port in '" + text + "' must be 1..65535";
    return false;
  }
  *host = text.substr(0, colon);
  *port = value;
  return true;
}

}  // namespace fls
