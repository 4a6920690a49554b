// fls-sim: simulates a forward-looking sonar mission and writes a recording, its ground truth
// and a preview.
#include <iostream>

#include "fls/common/cli.h"
#include "fls/common/config_util.h"
#include "fls/sim/simulator.h"
#include "fls/simtool/sim_tool.h"

namespace po = boost::program_options;

int main(int argc, char** argv) {
  const fls::CliSpec spec{
      "fls-sim",
      "--scenario lawnmower|circle|cross|transect|static [--sonar MODEL] --frames N --seed S "
      "--out FILE [--truth FILE.json] [--preview FILE.png]",
      "Simulates a forward-looking sonar on a vehicle: the scenario's trajectory over a\n"
      "generated seabed with mine-like objects (cylinders, truncated cones, spheres) and rocks,\n"
      "with their highlights and shadows, speckle, changing insonification, optional echosounder\n"
      "and DVL interference, and navigation errors (DGPS noise and jumps, INS drift with USBL\n"
      "fixes). Writes the frames and the measured navigation as a recording (read by fls-inspect\n"
      "and fls-subsea --input), the ground truth as JSON, and a preview PNG (polar and fan views\n"
      "with the true targets marked). The same flags give identical bytes.\n"
      "Sonars: blueview-p900-130 (130 deg, 50 m, two heads), reson-7128 (128 deg, up to 100 m,\n"
      "finer range), oculus-m750d (130 deg, uneven bearings, up to 40 Hz)."};
  po::options_description options("Options");
  options.add_options()("scenario", po::value<std::string>(),
                        "lawnmower|circle|cross|transect|static (default transect)")(
      "sonar", po::value<std::string>(), "blueview-p900-130|reson-7128|oculus-m750d")(
      "frames", po::value<unsigned>(), "pings (default 120)")(
      "seed", po::value<uint64_t>(), "seed (default 1)")("out", po::value<std::string>(),
                                                         "the recording to write")(
      "truth", po::value<std::string>(), "write the ground truth here (JSON)")(
      "preview", po::value<std::string>(), "write a preview PNG here")(
      "preview-frame", po::value<int>(),
      "ping to preview (default: the one with most targets in view)")(
      "seabed", po::value<std::string>(), "ripples|rock|seagrass|flat (default ripples)")(
      "vehicle", po::value<std::string>(), "asv|rov|auv (default: asv, rov for cross)")(
      "range-m", po::value<double>(), "sonar range (default: the model's)")(
      "tilt-deg", po::value<double>(), "sonar tilt down from horizontal (default: the model's)")(
      "beams", po::value<unsigned>(), "beams (default: the model's)")(
      "samples", po::value<unsigned>(), "range samples (default: the model's)")(
      "heads", po::value<unsigned>(), "sonar heads (default: the model's)")(
      "bits", po::value<unsigned>(), "8 or 16 (default 8)")("ping-rate-hz", po::value<double>(),
                                                            "ping rate (default: the model's)")(
      "targets", po::value<unsigned>(), "mine-like objects (default 5)")(
      "clutter", po::value<unsigned>(), "rocks (default 8)")(
      "echosounder", "add echosounder interference (a blob per head)")(
      "dvl", "add DVL interference (streaks in range)")(
      "dgps-jump-m", po::value<double>(), "inject a DGPS jump of this size mid-mission")(
      "no-nav-errors", "measured navigation = true navigation")(
      "origin-lat", po::value<double>(), "mission origin latitude (default 43.095)")(
      "origin-lon", po::value<double>(), "mission origin longitude (default 5.93)")(
      "config", po::value<std::string>(),
      "simulator config, protobuf text format (fls.config.SimulatorConfig)")(
      "print-config", "print the effective simulator config and exit")("quiet",
                                                                       "no progress on stderr");
  po::variables_map vm;
  if (auto code = fls::ParseCommandLine(spec, options, argc, argv, &vm)) return *code;
  fls::simtool::SimToolOptions o;
  if (vm.count("config")) {
    if (auto s = fls::LoadTextConfig(vm["config"].as<std::string>(), &o.sim); !s.ok()) {
      return fls::Fail(spec.program, s.message(), fls::kExitUsage);
    }
  }
  auto& c = o.sim;
  if (vm.count("scenario")) c.set_scenario(vm["scenario"].as<std::string>());
  if (vm.count("sonar")) c.set_sonar(vm["sonar"].as<std::string>());
  if (vm.count("frames")) c.set_frames(vm["frames"].as<unsigned>());
  if (vm.count("seed")) c.set_seed(vm["seed"].as<uint64_t>());
  if (vm.count("seabed")) c.set_seabed(vm["seabed"].as<std::string>());
  if (vm.count("vehicle")) c.set_vehicle(vm["vehicle"].as<std::string>());
  if (vm.count("range-m")) c.set_range_m(vm["range-m"].as<double>());
  if (vm.count("tilt-deg")) c.set_tilt_deg(vm["tilt-deg"].as<double>());
  if (vm.count("beams")) c.set_beams(vm["beams"].as<unsigned>());
  if (vm.count("samples")) c.set_samples(vm["samples"].as<unsigned>());
  if (vm.count("heads")) c.set_heads(vm["heads"].as<unsigned>());
  if (vm.count("bits")) c.set_bits(vm["bits"].as<unsigned>());
  if (vm.count("ping-rate-hz")) c.set_ping_rate_hz(vm["ping-rate-hz"].as<double>());
  if (vm.count("targets")) c.set_targets(vm["targets"].as<unsigned>());
  if (vm.count("clutter")) c.set_clutter(vm["clutter"].as<unsigned>());
  if (vm.count("echosounder")) c.set_echosounder(true);
  if (vm.count("dvl")) c.set_dvl(true);
  if (vm.count("dgps-jump-m")) c.set_dgps_jump_m(vm["dgps-jump-m"].as<double>());
  if (vm.count("no-nav-errors")) c.set_nav_errors(false);
  if (vm.count("origin-lat")) o.origin.lat_deg = vm["origin-lat"].as<double>();
  if (vm.count("origin-lon")) o.origin.lon_deg = vm["origin-lon"].as<double>();
  if (auto s = fls::sim::ValidateSimulatorConfig(c); !s.ok()) {
    return fls::Fail(spec.program, "config: " + s.message(), fls::kExitUsage);
  }
  if (vm.count("print-config")) {
    std::cout << fls::ConfigToText(c);
    return fls::kExitOk;
  }
  if (!vm.count("out")) return fls::Fail(spec.program, "--out FILE is required", fls::kExitUsage);
  o.out_path = vm["out"].as<std::string>();
  if (vm.count("truth")) o.truth_path = vm["truth"].as<std::string>();
  if (vm.count("preview")) o.preview_path = vm["preview"].as<std::string>();
  if (vm.count("preview-frame")) o.preview_frame = vm["preview-frame"].as<int>();
  o.quiet = vm.count("quiet") > 0;
  if (auto s = fls::simtool::RunSimTool(o); !s.ok())
    return fls::Fail(spec.program, s.message(), fls::kExitFailure);
  return fls::kExitOk;
}
