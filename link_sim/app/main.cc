// fls-link-sim: carries link frames between fls-subsea and fls-topside under a channel model.
#include <iostream>

#include "fls/common/cli.h"
#include "fls/common/config_util.h"
#include "fls/common/log.h"
#include "fls/link_sim/link_sim_app.h"
#include "fls/link_sim/relay.h"

namespace po = boost::program_options;

int main(int argc, char** argv) {
  const fls::CliSpec spec{
      "fls-link-sim",
      "--subsea-port P --topside-port Q [--bitrate-bps B] [--delay-ms D | --distance-m M] "
      "[--stats-json FILE] [--config FILE.pb.txt]",
      "Simulates the acoustic link between the vehicle (fls-subsea connects to the subsea port)\n"
      "and the vessel (fls-topside connects to the topside port): whole frames cross at the\n"
      "configured bit rate, one transmitter per direction, after the one-way delay. Port 0\n"
      "picks a free port; the ports bound are printed on stdout. Stops on SIGINT/SIGTERM and\n"
      "then writes per-direction statistics to --stats-json."};
  po::options_description options("Options");
  // clang-format off
  options.add_options()
      ("config", po::value<std::string>(), "config file, protobuf text format (fls.config.LinkSimConfig)")
      ("print-config", "print the effective config and exit")
      ("subsea-port", po::value<unsigned>(), "TCP port for fls-subsea (0: any free port)")
      ("topside-port", po::value<unsigned>(), "TCP port for fls-topside (0: any free port)")
      ("bind", po::value<std::string>(), "address to listen on (default 127.0.0.1)")
      ("bitrate-bps", po::value<double>(), "bit rate of each direction (default 5400)")
      ("delay-ms", po::value<double>(), "one-way delay in milliseconds")
      ("distance-m", po::value<double>(), "range between vehicle and vessel; delay = distance / 1500 m/s (default 1000)")
      ("warp", po::value<double>(), "run mission time this many times faster than the wall clock")
      ("stats-json", po::value<std::string>(), "write statistics here at exit")
      ("log-level", po::value<std::string>()->default_value("info"), "trace|debug|info|warn|error|off");
  // clang-format on
  po::variables_map vm;
  if (auto code = fls::ParseCommandLine(spec, options, argc, argv, &vm)) return *code;
  if (vm.count("delay-ms") && vm.count("distance-m")) {
    return fls::Fail(spec.program, "--delay-ms and --distance-m exclude each other",
                     fls::kExitUsage);
  }

  fls::config::LinkSimConfig config;
  if (vm.count("config")) {
    if (auto s = fls::LoadTextConfig(vm["config"].as<std::string>(), &config); !s.ok()) {
      return fls::Fail(spec.program, s.message(), fls::kExitUsage);
    }
  }
  if (vm.count("subsea-port")) config.set_subsea_port(vm["subsea-port"].as<unsigned>());
  if (vm.count("topside-port")) config.set_topside_port(vm["topside-port"].as<unsigned>());
  if (vm.count("bind")) config.set_bind_address(vm["bind"].as<std::string>());
  if (vm.count("bitrate-bps")) config.set_bitrate_bps(vm["bitrate-bps"].as<double>());
  if (vm.count("delay-ms")) config.set_delay_ms(vm["delay-ms"].as<double>());
  if (vm.count("distance-m")) {
    config.clear_delay_ms();
    config.set_distance_m(vm["distance-m"].as<double>());
  }
  if (vm.count("warp")) config.set_warp(vm["warp"].as<double>());
  if (vm.count("stats-json")) config.set_stats_json(vm["stats-json"].as<std::string>());
  if (auto s = fls::link_sim::ValidateConfig(config); !s.ok()) {
    return fls::Fail(spec.program, "config: " + s.message(), fls::kExitUsage);
  }
  if (vm.count("print-config")) {
    std::cout << fls::ConfigToText(config);
    return fls::kExitOk;
  }
  if (!fls::InitLogging(spec.program, vm["log-level"].as<std::string>())) {
    return fls::Fail(spec.program, "unknown --log-level", fls::kExitUsage);
  }

  fls::link_sim::LinkSimApp app(config);
  if (auto s = app.Run(); !s.ok()) return fls::Fail(spec.program, s.message(), fls::kExitFailure);
  return fls::kExitOk;
}
