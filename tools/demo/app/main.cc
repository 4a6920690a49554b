// fls-demo: a whole mission on one machine: fls-link-sim, fls-topside and fls-subsea on free
// loopback ports, run to the end, with DIR/report.json.
#include <pthread.h>

#include <csignal>
#include <iostream>

#include "fls/common/cli.h"
#include "fls/common/config_util.h"
#include "fls/demo/mission_runner.h"

namespace po = boost::program_options;

int main(int argc, char** argv) {
  const fls::CliSpec spec{
      "fls-demo",
      "[--scenario NAME] [--frames N] [--bitrate-bps B] [--seed S] [--warp K] [--serve PORT] --out "
      "DIR",
      "Runs a whole mission on this machine: starts fls-link-sim, fls-topside and fls-subsea\n"
      "on free loopback ports, lets the vehicle survey while a scripted operator changes the\n"
      "sonar's range and tilt, asks for a detailed mosaic and sends GO BACK, then stops them\n"
      "and writes DIR/report.json, DIR/global_mosaic.png + .pgw and the daemons' logs in\n"
      "DIR/logs/. Exit 0 only if every partial mosaic sent was received and every command\n"
      "was acknowledged. With --serve PORT, fls-topside's operator console is served on\n"
      "http://127.0.0.1:PORT/ while the mission runs (watch it, click to command the vehicle),\n"
      "and stays up after the mission until Ctrl-C."};
  po::options_description options("Options");
  // clang-format off
  options.add_options()
      ("out", po::value<std::string>(), "output directory (created if missing)")
      ("scenario", po::value<std::string>(), "mcm (default: the whole MCM mission: lawnmower survey, 5,400 bps modem with 5 % loss, range change, detail request, GO BACK to the first detection) or a short scripted run over lawnmower|circle|cross|transect|static")
      ("frames", po::value<unsigned>(), "planned sonar pings at 10 Hz (default: mcm 2210, the whole lawnmower; others 120)")
      ("bitrate-bps", po::value<double>(), "link bit rate each way (default 5400)")
      ("delay-ms", po::value<double>(), "one-way link delay (default: 1,000 m of water, 667 ms)")
      ("seed", po::value<uint64_t>(), "seed of the synthetic seabed (default 1)")
      ("warp", po::value<double>(), "run mission time this many times faster than the wall clock (default 1)")
      ("timeout-s", po::value<double>(), "give up after this much mission time (default: from frames and bit rate)")
      ("modem", po::value<std::string>(), "run the link as modem packets over a shared half-duplex medium: micromodem-rate1|micromodem-rate5|fsk-80bps|optical|clean-5400 (its bit rate replaces --bitrate-bps)")
      ("loss", po::value<double>(), "with --modem: i.i.d. packet loss probability in [0, 1); the daemons' transport repairs it")
      ("insecure-link", "run the link in plaintext, unauthenticated (default: sealed under a key generated for the mission, OUT/link.key; docs/security.md)")
      ("no-go-back", "the scripted operator sends no GO BACK (shorter missions; go_back_executed is then false)")
      ("partial-every", po::value<unsigned>(), "fls-subsea publishes a partial mosaic every N pings (default: mcm 30, others 10)")
      ("send-threshold", po::value<unsigned>(), "fls-subsea sends a partial mosaic whole when its ATR counts at least N objects, else a summary (default 1; 0: every partial whole)")
      ("vehicles", po::value<unsigned>(), "a fleet of N vehicles (1..8, default 1), each its own fls-subsea, fls-link-sim and key, into one fls-topside; outputs per vehicle in OUT/auv-N/")
      ("serve", po::value<unsigned>(), "serve the operator console on this port (0: any free one); open the console_login_url=... it prints (it sets the console's cookie), then console_url=...")
      ("config", po::value<std::string>(), "config file, protobuf text format (fls.config.DemoConfig)")
      ("print-config", "print the effective config and exit");
  // clang-format on
  po::variables_map vm;
  if (auto code = fls::ParseCommandLine(spec, options, argc, argv, &vm)) return *code;
  fls::config::DemoConfig config;
  if (vm.count("config")) {
    if (auto s = fls::LoadTextConfig(vm["config"].as<std::string>(), &config); !s.ok()) {
      return fls::Fail(spec.program, s.message(), fls::kExitUsage);
    }
  }
  if (vm.count("out")) config.set_out_dir(vm["out"].as<std::string>());
  if (vm.count("scenario")) config.set_scenario(vm["scenario"].as<std::string>());
  if (vm.count("frames")) config.set_frames(vm["frames"].as<unsigned>());
  if (vm.count("bitrate-bps")) config.set_bitrate_bps(vm["bitrate-bps"].as<double>());
  if (vm.count("delay-ms")) config.set_delay_ms(vm["delay-ms"].as<double>());
  if (vm.count("seed")) config.set_seed(vm["seed"].as<uint64_t>());
  if (vm.count("warp")) config.set_warp(vm["warp"].as<double>());
  if (vm.count("timeout-s")) config.set_timeout_s(vm["timeout-s"].as<double>());
  if (vm.count("modem")) config.set_modem(vm["modem"].as<std::string>());
  if (vm.count("loss")) config.set_loss(vm["loss"].as<double>());
  if (vm.count("no-go-back")) config.set_go_back(false);
  if (vm.count("insecure-link")) config.set_insecure_link(true);
  if (vm.count("partial-every")) config.set_partial_every(vm["partial-every"].as<unsigned>());
  if (vm.count("send-threshold")) config.set_send_threshold(vm["send-threshold"].as<unsigned>());
  if (vm.count("vehicles")) config.set_vehicles(vm["vehicles"].as<unsigned>());
  if (vm.count("serve")) {
    if (vm["serve"].as<unsigned>() > 65535) {
      return fls::Fail(spec.program, "--serve: port must be 0..65535", fls::kExitUsage);
    }
    config.set_serve_port(vm["serve"].as<unsigned>());
  }
  if (auto s = fls::demo::ValidateConfig(config); !s.ok()) {
    return fls::Fail(spec.program, s.message(), fls::kExitUsage);
  }
  if (vm.count("print-config")) {
    std::cout << fls::ConfigToText(config);
    return fls::kExitOk;
  }
  fls::demo::MissionHooks hooks;
  hooks.on_console = [](const fls::demo::ConsoleAddress& console) {
    // Open the login URL: it sets the console's cookie and goes on to the page.
    std::cout << "fls-demo: console_login_url=" << console.login_url << "\n"
              << "fls-demo: console_url=" << console.url << std::endl;
  };
  hooks.on_mission_done = [&](const fls::demo::MissionOutcome& o) {
    std::cout << "fls-demo: mission " << (o.success ? "complete" : "finished: " + o.why)
              << "; report in " << config.out_dir()
              << "/report.json; the console stays up, Ctrl-C to end" << std::endl;
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    int sig = 0;
    sigwait(&set, &sig);
  };
  if (config.has_serve_port()) {
    // Ctrl-C ends the console (sigwait above), not fls-demo before it has stopped the daemons.
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
  }
  auto outcome = fls::demo::RunMission(config, hooks);
  if (!outcome.ok()) return fls::Fail(spec.program, outcome.status().message(), fls::kExitFailure);
  const auto& r = outcome->report;
  std::cout << "fls-demo: " << r["frames_processed"] << " frames, " << r["partial_mosaics_received"]
            << "/" << r["partial_mosaics_sent"] << " partial mosaics, " << r["commands_acked"]
            << "/" << r["commands_sent"] << " commands acknowledged, "
            << r["bytes_subsea_to_topside"] << " bytes up the link in " << r["mission_time_s"]
            << " s of mission time\n"
            << "fls-demo: results in " << config.out_dir()
            << (r.contains("vehicles")
                    ? " (report.json; each vehicle's global_mosaic.png/.tif/.kml, "
                      "detections.geojson, track.geojson in auv-N/)\n"
                    : " (report.json, global_mosaic.png/.tif/.kml, detections.geojson, "
                      "track.geojson)\n");
  if (!outcome->success) return fls::Fail(spec.program, outcome->why, fls::kExitFailure);
  return fls::kExitOk;
}
