// fls-subsea: the vehicle's payload daemon: sonar -> mosaic -> partial mosaics -> link; obeys
// commands from the vessel.
#include <iostream>

#include "fls/common/cli.h"
#include "fls/common/config_util.h"
#include "fls/common/log.h"
#include "fls/subsea/subsea_app.h"
#include "fls/subsea/vehicle.h"

namespace po = boost::program_options;

int main(int argc, char** argv) {
  const fls::CliSpec spec{
      "fls-subsea", "[--config FILE.pb.txt] [--link HOST:PORT] [options]",
      "Runs on the vehicle's payload computer: pings the sonar source (the simulator by default,\n"
      "or a recording / Oculus log replayed with --input), mosaics each frame from navigation,\n"
      "publishes a georeferenced partial mosaic (JPEG + coverage mask) every N frames to the\n"
      "link, and answers the vessel's commands (GO BACK, set range, set tilt, request detail)\n"
      "with acknowledgements. After the last ping it keeps obeying commands until SIGINT or\n"
      "SIGTERM, then writes --stats-json."};
  po::options_description options("Options");
  // clang-format off
  options.add_options()
      ("config", po::value<std::string>(), "config file, protobuf text format (fls.config.SubseaConfig)")
      ("print-config", "print the effective config and exit")
      ("link", po::value<std::string>(), "HOST:PORT of the link (fls-link-sim's subsea port; default 127.0.0.1:4001)")
      ("vehicle-id", po::value<unsigned>(), "this vehicle's id, 1..65535 (default 1)")
      ("input", po::value<std::string>(), "replay this recording or Oculus log (at 10 Hz) instead of simulating")
      ("scenario", po::value<std::string>(), "simulated mission: lawnmower|circle|cross|transect|static (default transect)")
      ("sonar", po::value<std::string>(), "simulated sonar: blueview-p900-130|reson-7128|oculus-m750d")
      ("frames", po::value<unsigned>(), "pings in the simulated mission (default 120)")
      ("ping-rate-hz", po::value<double>(), "sonar ping rate (default: the sonar model's)")
      ("seed", po::value<uint64_t>(), "seed of the simulated world (default 1)")
      ("partial-every", po::value<unsigned>(), "publish a partial mosaic every N frames (default 10)")
      ("jpeg-quality", po::value<unsigned>(), "JPEG quality of partial mosaics, 1..100 (default 85)")
      ("cell-m", po::value<double>(), "mosaic cell in metres (default: twice the range resolution)")
      ("warp", po::value<double>(), "run mission time this many times faster than the wall clock")
      ("stats-json", po::value<std::string>(), "write counters here at exit")
      ("truth-json", po::value<std::string>(), "write the simulator's ground truth here at exit")
      ("log-level", po::value<std::string>()->default_value("info"), "trace|debug|info|warn|error|off");
  // clang-format on
  po::variables_map vm;
  if (auto code = fls::ParseCommandLine(spec, options, argc, argv, &vm)) return *code;

  fls::config::SubseaConfig config;
  if (vm.count("config")) {
    if (auto s = fls::LoadTextConfig(vm["config"].as<std::string>(), &config); !s.ok()) {
      return fls::Fail(spec.program, s.message(), fls::kExitUsage);
    }
  }
  if (vm.count("link")) {
    std::string host, error;
    unsigned port = 0;
    if (!fls::ParseHostPort(vm["link"].as<std::string>(), &host, &port, &error)) {
      return fls::Fail(spec.program, "--link: " + error, fls::kExitUsage);
    }
    config.mutable_link()->set_host(host);
    config.mutable_link()->set_port(port);
  }
  if (vm.count("vehicle-id")) config.set_vehicle_id(vm["vehicle-id"].as<unsigned>());
  if (vm.count("input")) config.set_input(vm["input"].as<std::string>());
  auto* sim = config.mutable_sim();
  if (vm.count("scenario")) sim->set_scenario(vm["scenario"].as<std::string>());
  if (vm.count("sonar")) sim->set_sonar(vm["sonar"].as<std::string>());
  if (vm.count("frames")) sim->set_frames(vm["frames"].as<unsigned>());
  if (vm.count("ping-rate-hz")) sim->set_ping_rate_hz(vm["ping-rate-hz"].as<double>());
  if (vm.count("seed")) sim->set_seed(vm["seed"].as<uint64_t>());
  if (vm.count("partial-every"))
    config.mutable_partials()->set_every_frames(vm["partial-every"].as<unsigned>());
  if (vm.count("jpeg-quality"))
    config.mutable_partials()->set_jpeg_quality(vm["jpeg-quality"].as<unsigned>());
  if (vm.count("cell-m")) config.mutable_mosaic()->set_cell_m(vm["cell-m"].as<double>());
  if (vm.count("warp")) config.set_warp(vm["warp"].as<double>());
  if (vm.count("stats-json")) config.set_stats_json(vm["stats-json"].as<std::string>());
  if (vm.count("truth-json")) config.set_truth_json(vm["truth-json"].as<std::string>());
  if (auto s = fls::subsea::ValidateConfig(config); !s.ok()) {
    return fls::Fail(spec.program, "config: " + s.message(), fls::kExitUsage);
  }
  if (vm.count("print-config")) {
    std::cout << fls::ConfigToText(config);
    return fls::kExitOk;
  }
  if (!fls::InitLogging(spec.program, vm["log-level"].as<std::string>())) {
    return fls::Fail(spec.program, "unknown --log-level", fls::kExitUsage);
  }

  fls::subsea::SubseaApp app(config);
  if (auto s = app.Run(); !s.ok()) return fls::Fail(spec.program, s.message(), fls::kExitFailure);
  return fls::kExitOk;
}
