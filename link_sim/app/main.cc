// fls-link-sim: carries link frames between fls-subsea and fls-topside under a channel model.
#include <iostream>

#include "fls/common/cli.h"
#include "fls/common/config_util.h"
#include "fls/common/files.h"
#include "fls/common/log.h"
#include "fls/link_sim/link_sim_app.h"
#include "fls/link_sim/relay.h"

namespace po = boost::program_options;

namespace {
std::string PresetList() {
  std::string out;
  for (const std::string& n : fls::link_sim::ModemPresetNames())
    out += (out.empty() ? "" : ", ") + n;
  return out;
}
}  // namespace

int main(int argc, char** argv) {
  const fls::CliSpec spec{
      "fls-link-sim",
      "--subsea-port P --topside-port Q [--bitrate-bps B] [--delay-ms D | --distance-m M] "
      "[--modem PRESET [--loss P | --ber B] [--corrupt P] [--seed S] ...] "
      "[--stats-json FILE] [--config FILE.pb.txt]",
      "Simulates the acoustic link between the vehicle (fls-subsea connects to the subsea port)\n"
      "and the vessel (fls-topside connects to the topside port): whole frames cross at the\n"
      "configured bit rate, one transmitter per direction, after the one-way delay. Port 0\n"
      "picks a free port; the ports bound are printed on stdout. Stops on SIGINT/SIGTERM and\n"
      "then writes per-direction statistics to --stats-json.\n"
      "\n"
      "With --modem PRESET, one shared medium (half duplex unless the preset or --full-duplex\n"
      "says otherwise) carries modem packets under the impairments below. fls-subsea and\n"
      "fls-topside send their own packets (the reliable transport: ARQ, priorities, a journal),\n"
      "one per slot the modem grants; a client that sends whole frames has them cut into\n"
      "packets and re-joined, so a lost packet loses its frame. Presets: " +
          PresetList() +
          ".\n"
          "--bitrate-bps, --distance-m and --sound-speed-mps override the preset; --delay-ms does\n"
          "not apply. More impairments (Gilbert-Elliott bursts, range table, outages, reorder "
          "delay)\n"
          "are fields of `impairments { ... }` in the config file. See docs/link.md.\n"
          "\n"
          "Each port keeps its first connection once it has carried a well-formed frame (a\n"
          "modem packet, a control message such as the daemons' keepalive, or a whole frame):\n"
          "a second connection is refused and counted (*_connections_refused in --stats-json),\n"
          "unless the kept one has closed or said nothing for --displace-after-idle-s. One that\n"
          "has carried nothing yet is replaced by a newcomer. Repeated warnings (bad frames,\n"
          "refused packets and connections) are logged at most once per --log-interval-s, with\n"
          "the count of those left out."};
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
      ("sound-speed-mps", po::value<double>(), "propagation speed (default 1500)")
      ("modem", po::value<std::string>(), "run over a modem medium with this preset (default: none, whole frames)")
      ("full-duplex", po::value<bool>(), "with --modem: true|false, overrides the preset's duplex")
      ("loss", po::value<double>(), "with --modem: i.i.d. packet loss probability [0, 1]")
      ("ber", po::value<double>(), "with --modem: bit error rate [0, 1] (longer packets fail more)")
      ("corrupt", po::value<double>(), "with --modem: probability a packet arrives with 1-3 bits flipped")
      ("duplicate", po::value<double>(), "with --modem: probability a packet arrives twice")
      ("reorder", po::value<double>(), "with --modem: probability a packet is held back --reorder-delay-s")
      ("reorder-delay-s", po::value<double>(), "with --modem: how long a reordered packet is held")
      ("seed", po::value<uint64_t>(), "with --modem: seed of every random outcome (default 1)")
      ("live-distance", "with --modem: the range follows the positions the daemons report "
       "(until both are known, --distance-m or the preset's)")
      ("inject", po::value<std::vector<std::string>>()->composing(), "with --modem: an attacker on the channel, repeatable: forged[:N] (N forged commands to the vehicle, default 100), replay[:N] (N captured packets sent again, default 100), corrupt[:P] (flips bits of a fraction P of the packets in flight and fixes their CRC, default 0.05); docs/security.md")
      ("inject-start-s", po::value<double>(), "mission time of the attacker's first transmission (default 20)")
      ("inject-every-s", po::value<double>(), "mission time between the attacker's transmissions (default 1; one forged and one replay each)")
      ("displace-after-idle-s", po::value<double>(), "mission time a kept connection may be silent before a newcomer replaces it (default 30)")
      ("log-interval-s", po::value<double>(), "mission time between two lines of the same repeated warning (default 10)")
      ("stats-json", po::value<std::string>(), "write statistics here at exit")
      ("live-stats", po::value<double>(), "a line of live statistics on stderr every this many "
       "wall seconds when it is a terminal (default 1; 0: none)")
      ("live-stats-lines", "print the live statistics as one line each, terminal or not")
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
  if (vm.count("sound-speed-mps")) config.set_sound_speed_mps(vm["sound-speed-mps"].as<double>());
  if (vm.count("modem")) config.set_modem(vm["modem"].as<std::string>());
  if (!config.modem().empty()) {
    // With a modem these flags override the preset; the frame channel's fields are unused.
    if (vm.count("delay-ms")) {
      return fls::Fail(spec.program, "--delay-ms does not apply with --modem: use --distance-m",
                       fls::kExitUsage);
    }
    if (vm.count("bitrate-bps")) config.set_modem_bitrate_bps(vm["bitrate-bps"].as<double>());
    if (vm.count("distance-m")) config.set_modem_distance_m(vm["distance-m"].as<double>());
    if (vm.count("sound-speed-mps"))
      config.set_modem_sound_speed_mps(vm["sound-speed-mps"].as<double>());
  }
  if (vm.count("full-duplex")) config.set_full_duplex(vm["full-duplex"].as<bool>());
  auto imp = [&config] { return config.mutable_impairments(); };
  if (vm.count("loss")) {
    imp()->clear_bit_error_rate();
    imp()->set_loss_probability(vm["loss"].as<double>());
  }
  if (vm.count("ber")) {
    imp()->clear_loss_probability();
    imp()->set_bit_error_rate(vm["ber"].as<double>());
  }
  if (vm.count("corrupt")) imp()->set_corruption_probability(vm["corrupt"].as<double>());
  if (vm.count("duplicate")) imp()->set_duplicate_probability(vm["duplicate"].as<double>());
  if (vm.count("reorder")) imp()->set_reorder_probability(vm["reorder"].as<double>());
  if (vm.count("reorder-delay-s")) imp()->set_reorder_delay_s(vm["reorder-delay-s"].as<double>());
  if (vm.count("seed")) config.set_seed(vm["seed"].as<uint64_t>());
  if (vm.count("displace-after-idle-s")) {
    config.set_displace_after_idle_s(vm["displace-after-idle-s"].as<double>());
  }
  if (vm.count("log-interval-s")) config.set_log_interval_s(vm["log-interval-s"].as<double>());
  if (vm.count("live-distance")) config.set_live_distance(true);
  if (vm.count("inject")) {
    for (const std::string& spec_text : vm["inject"].as<std::vector<std::string>>()) {
      if (auto s = fls::link_sim::ParseInjectSpec(spec_text, config.mutable_inject()); !s.ok()) {
        return fls::Fail(spec.program, "--inject: " + s.message(), fls::kExitUsage);
      }
    }
  }
  if (vm.count("inject-start-s")) {
    config.mutable_inject()->set_start_s(vm["inject-start-s"].as<double>());
  }
  if (vm.count("inject-every-s")) {
    config.mutable_inject()->set_interval_s(vm["inject-every-s"].as<double>());
  }
  if (vm.count("warp")) config.set_warp(vm["warp"].as<double>());
  if (vm.count("stats-json")) config.set_stats_json(vm["stats-json"].as<std::string>());
  if (vm.count("live-stats")) config.set_live_stats_interval_s(vm["live-stats"].as<double>());
  if (vm.count("live-stats-lines")) config.set_live_stats_lines(true);
  if (auto s = fls::link_sim::ValidateConfig(config); !s.ok()) {
    const std::string where =
        vm.count("config")
            ? fls::WhereConfigSets(vm["config"].as<std::string>(), config, s.message())
            : "";
    return fls::Fail(spec.program, "config: " + s.message() + where, fls::kExitUsage);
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

  fls::link_sim::LinkSimApp app(config);
  if (auto s = app.Run(); !s.ok()) return fls::Fail(spec.program, s.message(), fls::kExitFailure);
  return fls::kExitOk;
}
