// fls-subsea: the vehicle's payload daemon: sonar -> mosaic -> partial mosaics -> link; obeys
// commands from the vessel.
#include <unistd.h>

#include <iostream>

#include "fls/common/cli.h"
#include "fls/common/config_util.h"
#include "fls/common/files.h"
#include "fls/common/link_client.h"
#include "fls/common/log.h"
#include "fls/subsea/offline.h"
#include "fls/subsea/subsea_app.h"
#include "fls/subsea/vehicle.h"

namespace po = boost::program_options;

int main(int argc, char** argv) {
  const fls::CliSpec spec{
      "fls-subsea",
      "[--config FILE.pb.txt] [--link HOST:PORT] [options]\n"
      "       fls-subsea --input FILE --offline --out DIR [--cell-m M] [--full-fov]",
      "Runs on the vehicle's payload computer: pings the sonar source (the simulator by default,\n"
      "or a recording / Oculus log replayed with --input), mosaics each frame from navigation,\n"
      "publishes a georeferenced partial mosaic (JPEG + coverage mask) every N frames to the\n"
      "link, and answers the vessel's commands (GO BACK, set range, set tilt, request detail)\n"
      "with acknowledgements. GO BACK interrupts the planned pattern for a second look at a\n"
      "point or a reported detection (a cross through it or a circle around it, --second-look),\n"
      "then resumes the plan where it was left. After the last ping it keeps obeying commands\n"
      "until SIGINT or SIGTERM, then writes --stats-json.\n\n"
      "Restarts: with --state-dir DIR the mission survives a kill. Every input that changed the\n"
      "vehicle (a ping that published, a command, a status) is recorded in DIR/mission.log\n"
      "before its messages go to the link, whose queue is in DIR too, and every\n"
      "--snapshot-every seconds of mission time (15) the whole vehicle is snapshotted to\n"
      "DIR/mission.snapshot. Started again with the same config and DIR, fls-subsea restores\n"
      "the snapshot and replays the log after it with its messages held back (the\n"
      "simulated vehicle waits where its pings stopped; a recording goes on at the next ping)\n"
      "and carries on: nothing it published is lost or sent twice, and a command it had\n"
      "executed is answered again, not executed again (docs/mission.md, \"Restarts\"). A log of\n"
      "another config is refused; a new mission needs a new or empty DIR.\n\n"
      "Offline (post-mission analysis): --offline mosaics the whole --input (a recording or an\n"
      "Oculus log, told apart by its bytes; or the simulated mission without --input) as fast as\n"
      "it goes and writes DIR/mosaic.png + .pgw, DIR/partials/partial_NNNN.png + .pgw and\n"
      "DIR/offline.json, with a progress bar on a terminal. Without navigation in the input the\n"
      "sonar is static at the local origin heading north, and the world files are in that local\n"
      "frame (metres east and north of the origin); otherwise in the origin's UTM zone."};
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
      ("target-kinds", po::value<std::string>(), "simulated mine-like targets: mixed (cylinders, truncated cones, spheres; default) | cylinders")
      ("partial-every", po::value<unsigned>(), "publish a partial mosaic every N frames (default 10)")
      ("jpeg-quality", po::value<unsigned>(), "JPEG quality of partial mosaics, 1..100 (default 85)")
      ("codec", po::value<std::string>(), "partial mosaics as jpeg (default) | webp | jpeg2000 | png (docs/compression.md)")
      ("send-threshold", po::value<unsigned>(), "ATR: objects counted in a partial to send it whole, else a summary (default 1; 0: send all)")
      ("no-atr", "no ATR: every partial is sent, without detections")
      ("second-look", po::value<std::string>(), "GO BACK's second look when the command names none: cross (default; arms of second_look.radius_m, 15 m) | circle (clockwise, second_look.circle_laps laps); a GoBack's radius_m 0 takes second_look.radius_m")
      ("cell-m", po::value<double>(), "mosaic cell in metres (default: twice the range resolution)")
      ("offline", "mosaic the whole input now, without a link, into --out")
      ("out", po::value<std::string>(), "offline: the output directory")
      ("full-fov", "mosaic the whole field of view: no near-range or edge cut (static setups)")
      ("registration", po::value<std::string>(), "nav_only (default) | ncc | phase | auto: refine the navigation against the mosaic (offline: DIR/registration.jsonl says how each ping was placed)")
      ("blend", po::value<std::string>(), "mean (running mean, default) | average (of mosaic and new frame) | new_only")
      ("warp", po::value<double>(), "run mission time this many times faster than the wall clock")
      ("stats-json", po::value<std::string>(), "write counters here at exit")
      ("snapshot-every", po::value<double>(), "with --state-dir: snapshot the whole vehicle every this many seconds of mission time, so a restart replays only the log since (default 15; 0: never)")
      ("stats-every", po::value<double>(), "also write --stats-json every this many seconds of mission time (default: only at exit)")
      ("truth-json", po::value<std::string>(), "write the simulator's ground truth here at exit")
      ("key-file", po::value<std::string>(), "the vehicle's pre-shared link key (64 hex digits, mode 0600; fls-key generate FILE): every packet authenticated and encrypted, forged and replayed ones dropped; needs --state-dir (docs/security.md)")
      ("tag-bytes", po::value<unsigned>(), "bytes of the authentication tag per packet, 8..16 (default 16; both ends the same). A modem whose packets are too small for it (fsk-80bps with 16) is refused, its messages held and reported undeliverable: use 8 there (docs/security.md)")
      ("state-dir", po::value<std::string>(), "keep the link's outgoing queue and received ids here, so a restart loses nothing queued (default: memory only)")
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
  if (vm.count("state-dir")) config.set_state_dir(vm["state-dir"].as<std::string>());
  if (vm.count("key-file")) config.mutable_link()->set_key_file(vm["key-file"].as<std::string>());
  if (vm.count("tag-bytes")) config.mutable_link()->set_tag_bytes(vm["tag-bytes"].as<unsigned>());
  if (vm.count("input")) config.set_input(vm["input"].as<std::string>());
  auto* sim = config.mutable_sim();
  if (vm.count("scenario")) sim->set_scenario(vm["scenario"].as<std::string>());
  if (vm.count("sonar")) sim->set_sonar(vm["sonar"].as<std::string>());
  if (vm.count("frames")) sim->set_frames(vm["frames"].as<unsigned>());
  if (vm.count("ping-rate-hz")) sim->set_ping_rate_hz(vm["ping-rate-hz"].as<double>());
  if (vm.count("seed")) sim->set_seed(vm["seed"].as<uint64_t>());
  if (vm.count("target-kinds")) sim->set_target_kinds(vm["target-kinds"].as<std::string>());
  if (vm.count("partial-every"))
    config.mutable_partials()->set_every_frames(vm["partial-every"].as<unsigned>());
  if (vm.count("jpeg-quality"))
    config.mutable_partials()->set_jpeg_quality(vm["jpeg-quality"].as<unsigned>());
  if (vm.count("codec")) config.mutable_partials()->set_codec(vm["codec"].as<std::string>());
  if (vm.count("send-threshold"))
    config.mutable_atr()->set_send_threshold(vm["send-threshold"].as<unsigned>());
  if (vm.count("no-atr")) config.mutable_atr()->set_enabled(false);
  if (vm.count("second-look"))
    config.mutable_second_look()->set_pattern(vm["second-look"].as<std::string>());
  if (vm.count("cell-m")) config.mutable_mosaic()->set_cell_m(vm["cell-m"].as<double>());
  if (vm.count("blend")) config.mutable_mosaic()->set_blend(vm["blend"].as<std::string>());
  if (vm.count("registration")) {
    config.mutable_mosaic()->set_registration(vm["registration"].as<std::string>());
  }
  if (vm.count("full-fov")) {
    config.mutable_mosaic()->set_near_cut_m(0.0);
    config.mutable_mosaic()->set_edge_cut_deg(0.0);
  }
  const bool offline = vm.count("offline") > 0;
  if (offline && !vm.count("out")) {
    return fls::Fail(spec.program, "--offline needs --out DIR", fls::kExitUsage);
  }
  if (!offline && vm.count("out")) {
    return fls::Fail(spec.program, "--out goes with --offline", fls::kExitUsage);
  }
  if (vm.count("warp")) config.set_warp(vm["warp"].as<double>());
  if (vm.count("stats-json")) config.set_stats_json(vm["stats-json"].as<std::string>());
  if (vm.count("stats-every")) config.set_stats_every_s(vm["stats-every"].as<double>());
  if (vm.count("snapshot-every")) {
    config.set_snapshot_interval_s(vm["snapshot-every"].as<double>());
  }
  if (vm.count("truth-json")) config.set_truth_json(vm["truth-json"].as<std::string>());
  if (auto s = fls::subsea::ValidateConfig(config); !s.ok()) {
    const std::string where =
        vm.count("config")
            ? fls::WhereConfigSets(vm["config"].as<std::string>(), config, s.message())
            : "";
    return fls::Fail(spec.program, "config: " + s.message() + where, fls::kExitUsage);
  }
  if (auto s = fls::ValidateLinkEndpoint(config.link()); !s.ok()) {
    return fls::Fail(spec.program, "config: " + s.message(), fls::kExitUsage);
  }
  if (vm.count("print-config")) {
    std::cout << fls::ConfigToText(config);
    return fls::kExitOk;
  }
  for (const auto& [flag, path] : {std::pair{"--stats-json", config.stats_json()},
                                   std::pair{"--truth-json", config.truth_json()}}) {
    if (path.empty()) continue;
    if (auto s = fls::CheckOutputFile(path); !s.ok()) {
      return fls::Fail(spec.program, std::string(flag) + ": " + s.message(), fls::kExitUsage);
    }
  }
  if (!fls::InitLogging(spec.program, vm["log-level"].as<std::string>())) {
    return fls::Fail(spec.program, "unknown --log-level", fls::kExitUsage);
  }

  if (offline) {
    auto result = fls::subsea::RunOffline(config, vm["out"].as<std::string>(), ::isatty(2) == 1);
    if (!result.ok())
      return fls::Fail(spec.program, result.status().message(), fls::ExitCodeOf(result.status()));
    std::cout << "fls-subsea: " << result->frames << " frames, " << result->partials
              << " partial mosaics; mosaic in " << vm["out"].as<std::string>() << "/mosaic.png\n";
    return fls::kExitOk;
  }
  fls::subsea::SubseaApp app(config);
  if (auto s = app.Run(); !s.ok()) return fls::Fail(spec.program, s.message(), fls::ExitCodeOf(s));
  return fls::kExitOk;
}
