// fls-key: the pre-shared link keys of docs/security.md.
//   fls-key generate FILE   a new random key in FILE (created with mode 0600, never over a file)
//   fls-key check FILE      reads FILE as fls-subsea and fls-topside would; prints its fingerprint
#include <iostream>
#include <string>
#include <vector>

#include "fls/common/cli.h"
#include "fls/common/link/key_store.h"

namespace po = boost::program_options;

int main(int argc, char** argv) {
  const fls::CliSpec spec{
      "fls-key", "generate FILE | check FILE",
      "The link's pre-shared keys, one per vehicle (docs/security.md).\n"
      "  generate FILE  writes a new random 256-bit key to FILE as 64 hex digits, with mode 0600\n"
      "                 (private to this user); refuses to overwrite an existing file.\n"
      "  check FILE     reads FILE as the daemons do (refused if group or others may read or\n"
      "                 write it, if it is not a key, or if it is no secret: fewer than 8\n"
      "                 distinct byte values, as an all-zero key) and prints its fingerprint.\n"
      "Both print the key's fingerprint (16 hex digits of its BLAKE2b hash; not the key), which\n"
      "the daemons log at start, so the two ends can be checked to hold the same key.\n"
      "Give the same file to the vehicle's fls-subsea and to fls-topside (--key-file FILE)."};
  po::options_description options("Options");
  std::vector<char*> flags{argv[0]};
  std::vector<std::string> operands;
  for (int i = 1; i < argc; ++i) {
    if (argv[i][0] == '-') {
      flags.push_back(argv[i]);
    } else {
      operands.emplace_back(argv[i]);
    }
  }
  po::variables_map vm;
  if (auto code =
          fls::ParseCommandLine(spec, options, static_cast<int>(flags.size()), flags.data(), &vm)) {
    return *code;
  }
  if (operands.size() != 2) {
    return fls::Fail(spec.program, "usage: fls-key generate FILE | check FILE", fls::kExitUsage);
  }
  const std::string& command = operands[0];
  const std::string& file = operands[1];
  fls::Result<fls::link::LinkKey> key = fls::Status::InvalidArgument("");
  if (command == "generate") {
    key = fls::link::CreateKeyFile(file);
  } else if (command == "check") {
    key = fls::link::ReadKeyFile(file);
  } else {
    return fls::Fail(spec.program, "unknown command '" + command + "'; valid: generate, check",
                     fls::kExitUsage);
  }
  if (!key.ok()) return fls::Fail(spec.program, key.status().message(), fls::kExitFailure);
  std::cout << "fingerprint " << fls::link::KeyFingerprint(*key) << "\n";
  return fls::kExitOk;
}
