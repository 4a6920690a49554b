// fls-inspect: prints what a recording or an Oculus log holds, one JSON line per frame.
#include <iostream>
#include <string>
#include <vector>

#include "fls/common/cli.h"
#include "fls/inspect/inspect.h"

namespace po = boost::program_options;

int main(int argc, char** argv) {
  const fls::CliSpec spec{
      "fls-inspect", "[--summary] FILE",
      "Reads FILE, a recording (.flsrec, as written by fls-sim) or an Oculus simple-ping log\n"
      "(the format is told from its first bytes), and prints one JSON object per frame on\n"
      "stdout, one per line: ping_id, beams, samples, range_start_m, range_resolution_m,\n"
      "range_max_m, bearing_min_deg, bearing_max_deg, sound_speed_mps, timestamp_s, has_nav\n"
      "(and the navigation when present), format, bits, sonar_model and the sonar settings.\n"
      "On damage the frames before it are printed, then a one-line error on stderr names the\n"
      "file and the byte offset, and the exit status is 1."};
  po::options_description options("Options");
  options.add_options()("summary", "print one JSON object for the whole file instead");

  std::vector<char*> flags;
  std::vector<std::string> files;
  fls::inspect::SplitOperands(argc, argv, &flags, &files);
  po::variables_map vm;
  if (auto code =
          fls::ParseCommandLine(spec, options, static_cast<int>(flags.size()), flags.data(), &vm)) {
    return *code;
  }
  if (files.size() != 1) {
    return fls::Fail(spec.program,
                     files.empty() ? "no FILE given (see fls-inspect --help)"
                                   : "one FILE at a time, got " + std::to_string(files.size()),
                     fls::kExitUsage);
  }

  fls::inspect::InspectOptions inspect_options;
  inspect_options.summary = vm.count("summary") > 0;
  const fls::Status status = fls::inspect::InspectFile(files[0], inspect_options, std::cout);
  std::cout.flush();
  if (!status.ok()) return fls::Fail(spec.program, status.message(), fls::kExitFailure);
  return fls::kExitOk;
}
