// fls-topside: the vessel's station: the global mosaic, its exports, and commands to the vehicle.
#include <iostream>

#include "fls/common/cli.h"
#include "fls/common/config_util.h"
#include "fls/common/files.h"
#include "fls/common/link_client.h"
#include "fls/common/log.h"
#include "fls/topside/fleet.h"
#include "fls/topside/station.h"
#include "fls/topside/topside_app.h"

namespace po = boost::program_options;

int main(int argc, char** argv) {
  const fls::CliSpec spec{
      "fls-topside", "[--config FILE.pb.txt] [--link HOST:PORT] [--serve PORT] --out DIR [options]",
      "Runs on the surface vessel: takes partial mosaics from the link, pastes them into the\n"
      "global georeferenced mosaic (DIR/global_mosaic.png + .pgw, rewritten as it grows), and\n"
      "sends commands to the vehicle once it is heard, resending until acknowledged. With\n"
      "--vehicle NAME=HOST:PORT (repeated) one station serves a fleet, each vehicle through its\n"
      "own link, with its own key, mosaic and exports (OUT/NAME). Commands\n"
      "are protobuf text format (fls.wire.Command), e.g.\n"
      "  --command 'set_range { range_m: 40 }'\n"
      "  --command 'go_back { lat_deg: 43.095 lon_deg: 5.9302 radius_m: 15 pattern: CIRCLE }'\n"
      "  --command 'go_back { target_id: 4 radius_m: 15 }'  (a detection the vehicle sent)\n"
      "  --command 'request_detail { box { min_lat_deg: 43.0949 min_lon_deg: 5.9301\n"
      "             max_lat_deg: 43.0951 max_lon_deg: 5.9304 } }'\n"
      "or a file of them (fls.wire.CommandScript: 'command { set_tilt { tilt_deg: 12 } }').\n"
      "With --serve PORT it serves the operator console (a web page: the mosaic on a map, the\n"
      "vehicle, detections, link status; click to send GO BACK, drag a DETAIL box, set range or\n"
      "tilt). Everything it needs is inside the binary: it works with no internet "
      "(docs/console.md).\n"
      "The console needs the station's secret (made at first start in STATE/console.secret,\n"
      "mode 0600; delete it for a new one): open the console_login_url=http://.../login?token=...\n"
      "printed on stdout, or send 'Authorization: Bearer SECRET'."};
  po::options_description options("Options");
  // clang-format off
  options.add_options()
      ("config", po::value<std::string>(), "config file, protobuf text format (fls.config.TopsideConfig)")
      ("print-config", "print the effective config and exit")
      ("link", po::value<std::string>(), "HOST:PORT of the link (fls-link-sim's topside port; default 127.0.0.1:4002)")
      ("out", po::value<std::string>(), "output directory (created if missing)")
      ("command", po::value<std::vector<std::string>>(), "a command to send, text format (repeatable)")
      ("commands-file", po::value<std::string>(), "a file of commands (fls.wire.CommandScript, text format)")
      ("cell-m", po::value<double>(), "global mosaic cell in metres (default: the first partial's)")
      ("exit-when-complete", "exit once the vehicle reports its mission complete, every partial is in (or lost: the vehicle says its link gave it up) and every command answered")
      ("max-runtime-s", po::value<double>(), "give up after this much mission time (exit 1)")
      ("warp", po::value<double>(), "run mission time this many times faster than the wall clock")
      ("stats-json", po::value<std::string>(), "write counters and command states here at exit")
      ("serve", po::value<unsigned>(), "serve the operator console on this port (0: any free one; the URL is printed as console_url=...)")
      ("console-bind", po::value<std::string>(), "ADDR: the address the console listens on (default 127.0.0.1, this machine only; 0.0.0.0 for the ship's network). Wherever it listens, every request needs the station's secret: open the console_login_url printed on stdout (docs/security.md \"The operator console\")")
      ("serve-address", po::value<std::string>(), "the same as --console-bind")
      ("console-max-http", po::value<unsigned>(), "the console's HTTP connections at most (default 256); one more closes the one idle longest")
      ("console-max-websockets", po::value<unsigned>(), "the console's open pages (WebSockets) at most (default 64); one more closes the one idle longest")
      ("serve-after-complete", "with --exit-when-complete: keep the console up after the mission, until SIGINT or SIGTERM")
      ("go-back-first-detection", po::value<double>(), "scripted operator: GO BACK to the first detection that arrives, with this second-look radius in metres")
      ("memory-budget-mb", po::value<double>(), "global mosaic tiles kept in memory, MB, all vehicles together (a vehicle's detail layer gets its share again); the rest wait on disk in STATE/spill (default 0: no limit)")
      ("stats-every", po::value<double>(), "also write --stats-json every this many seconds of mission time (default: only at exit)")
      ("vehicle", po::value<std::vector<std::string>>(), "NAME=HOST:PORT[,key=FILE]: one vehicle of a fleet, each through its own link (its fls-link-sim's topside port) and key; repeatable. Each keeps its mosaic and exports in OUT/NAME and its state in STATE/NAME; the console shows one at a time (docs/console.md \"Several vehicles\"). Without it: the one vehicle on --link")
      ("key-file", po::value<std::string>(), "the vehicle's pre-shared link key (64 hex digits, mode 0600; fls-key generate FILE): every packet authenticated and encrypted, forged and replayed ones dropped; its counters and replay window live in the state directory (docs/security.md)")
      ("tag-bytes", po::value<unsigned>(), "bytes of the authentication tag per packet, 8..16 (default 16; both ends the same). A modem whose packets are too small for it (fsk-80bps with 16) is refused, its messages held and reported undeliverable: use 8 there (docs/security.md)")
      ("state-dir", po::value<std::string>(), "keep the station's state here: the messages received (a restart keeps the global mosaic), the link's outgoing queue and received ids (default OUT/state)")
      ("log-level", po::value<std::string>()->default_value("info"), "trace|debug|info|warn|error|off");
  // clang-format on
  po::variables_map vm;
  if (auto code = fls::ParseCommandLine(spec, options, argc, argv, &vm)) return *code;

  fls::config::TopsideConfig config;
  config.mutable_link()->set_port(4002);
  if (vm.count("config")) {
    if (auto s = fls::LoadTextConfig(vm["config"].as<std::string>(), &config); !s.ok()) {
      return fls::Fail(spec.program, s.message(), fls::kExitUsage);
    }
    if (!config.link().has_port()) config.mutable_link()->set_port(4002);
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
  if (vm.count("out")) config.set_out_dir(vm["out"].as<std::string>());
  if (vm.count("command")) {
    for (const auto& c : vm["command"].as<std::vector<std::string>>()) config.add_command(c);
  }
  if (vm.count("commands-file")) config.set_commands_file(vm["commands-file"].as<std::string>());
  if (vm.count("cell-m")) config.set_cell_m(vm["cell-m"].as<double>());
  if (vm.count("exit-when-complete")) config.set_exit_when_complete(true);
  if (vm.count("max-runtime-s")) config.set_max_runtime_s(vm["max-runtime-s"].as<double>());
  if (vm.count("warp")) config.set_warp(vm["warp"].as<double>());
  if (vm.count("stats-json")) config.set_stats_json(vm["stats-json"].as<std::string>());
  if (vm.count("serve")) {
    const unsigned port = vm["serve"].as<unsigned>();
    if (port > 65535)
      return fls::Fail(spec.program, "--serve: port must be 0..65535", fls::kExitUsage);
    config.set_serve_port(port);
  }
  if (vm.count("serve-address") && vm.count("console-bind")) {
    return fls::Fail(spec.program, "--console-bind and --serve-address are the same flag: give one",
                     fls::kExitUsage);
  }
  if (vm.count("serve-address")) config.set_serve_address(vm["serve-address"].as<std::string>());
  if (vm.count("console-bind")) config.set_serve_address(vm["console-bind"].as<std::string>());
  if (vm.count("console-max-http")) {
    config.set_console_max_http_connections(vm["console-max-http"].as<unsigned>());
  }
  if (vm.count("console-max-websockets")) {
    config.set_console_max_websockets(vm["console-max-websockets"].as<unsigned>());
  }
  if (vm.count("go-back-first-detection")) {
    config.set_go_back_first_detection_radius_m(vm["go-back-first-detection"].as<double>());
  }
  if (vm.count("serve-after-complete")) config.set_serve_after_complete(true);
  if (vm.count("state-dir")) config.set_state_dir(vm["state-dir"].as<std::string>());
  if (vm.count("stats-every")) config.set_stats_every_s(vm["stats-every"].as<double>());
  if (vm.count("memory-budget-mb")) {
    config.set_memory_budget_mb(vm["memory-budget-mb"].as<double>());
  }
  if (vm.count("key-file")) config.mutable_link()->set_key_file(vm["key-file"].as<std::string>());
  if (vm.count("tag-bytes")) config.mutable_link()->set_tag_bytes(vm["tag-bytes"].as<unsigned>());
  if (vm.count("vehicle")) {
    for (const auto& v : vm["vehicle"].as<std::vector<std::string>>()) {
      auto vehicle = fls::topside::ParseVehicleFlag(v);
      if (!vehicle.ok()) {
        return fls::Fail(spec.program, "--vehicle: " + vehicle.status().message(), fls::kExitUsage);
      }
      *config.add_vehicle() = std::move(vehicle).value();
    }
  }
  // --print-config shows what would run, so it does not need the output folder yet.
  fls::config::TopsideConfig checked = config;
  if (vm.count("print-config") && checked.out_dir().empty()) checked.set_out_dir("OUT");
  if (auto s = fls::topside::ValidateConfig(checked); !s.ok()) {
    const std::string where =
        vm.count("config")
            ? fls::WhereConfigSets(vm["config"].as<std::string>(), config, s.message())
            : "";
    return fls::Fail(spec.program, "config: " + s.message() + where, fls::kExitUsage);
  }
  if (auto s = fls::ValidateLinkEndpoint(config.link()); !s.ok()) {
    return fls::Fail(spec.program, "config: " + s.message(), fls::kExitUsage);
  }
  // Commands and the fleet are checked before start too: a typo is bad usage, not a failure
  // at sea.
  if (auto fleet = fls::topside::FleetFromConfig(config); !fleet.ok()) {
    return fls::Fail(spec.program, "config: " + fleet.status().message(), fls::kExitUsage);
  } else {
    for (const auto& v : fleet.value()) {
      if (auto c = fls::topside::LoadCommands(v.config); !c.ok()) {
        return fls::Fail(
            spec.program,
            (v.name.empty() ? "" : "vehicle '" + v.name + "': ") + c.status().message(),
            fls::kExitUsage);
      }
    }
  }
  if (vm.count("print-config")) {
    std::cout << fls::ConfigToText(config);
    return fls::kExitOk;
  }
  if (!config.stats_json().empty()) {
    if (auto s = fls::CheckOutputFile(config.stats_json()); !s.ok()) {
      return fls::Fail(spec.program, "--stats-json: " + s.message(), fls::kExitUsage);
    }
  }
  if (!fls::InitLogging(spec.program, vm["log-level"].as<std::string>())) {
    return fls::Fail(spec.program, "unknown --log-level", fls::kExitUsage);
  }

  fls::topside::TopsideApp app(config);
  if (auto s = app.Run(); !s.ok()) return fls::Fail(spec.program, s.message(), fls::ExitCodeOf(s));
  return fls::kExitOk;
}
