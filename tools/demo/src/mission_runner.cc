#include "fls/demo/mission_runner.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include "fls/common/files.h"
#include "fls/common/geo.h"
#include "fls/common/link/key_store.h"
#include "fls/demo/child_process.h"
#include "fls/link_sim/medium.h"
#include "fls/sim/trajectory.h"

namespace fls::demo {
namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;

// Partial mosaics at 20 cm cells: light enough for a 5,400 bps link; details on request.
constexpr double kDemoCellM = 0.2;

std::string BinDir(const config::DemoConfig& c) {
  return c.bin_dir().empty() ? ExecutableDir() : c.bin_dir();
}

std::string Fmt(double v) {
  std::ostringstream s;
  s.precision(10);
  s << v;
  return s.str();
}

// The scripted operator: change the range and the tilt, ask for a detailed mosaic of an area
// ahead of the start, and send the vehicle back for a second look at a point.
// Mission time allowed for the scripted GO BACK's second look (a cross of 15 m half-legs at
// the ASV's ~11 m turn radius: ~240 s), and for a vehicle that pings slower than 10 Hz under
// --warp.
constexpr double kGoBackAllowanceS = 600.0;
// The MCM mission: the range the operator sets, and the GO BACK's second-look radius (a cross
// of 15 m half-legs, flyable at the ASV's ~11 m turn radius).
constexpr double kMcmRangeM = 30.0;
constexpr double kMcmGoBackRadiusM = 15.0;
constexpr uint32_t kMcmPartialEvery = 30;
// The mine field: cylindrical ground mines, the elongated echo the crude ATR (the paper's)
// looks for; it does not find spheres or truncated cones (docs/atr.md).
constexpr const char* kMcmTargetKinds = "cylinders";

// The MCM mission's operator: one range change (further, for a wider swath), a detailed mosaic
// of an area of the first lane; GO BACK goes to the first detection (fls-topside
// --go-back-first-detection).
Result<std::string> McmCommands() {
  const config::SubseaConfig defaults;
  auto frame = geo::LocalFrame::Create({defaults.origin_lat_deg(), defaults.origin_lon_deg()});
  if (!frame.ok()) return frame.status();
  auto a = frame->ToLatLon({20.0, -6.0});
  auto b = frame->ToLatLon({32.0, 6.0});
  if (!a.ok() || !b.ok()) return Status::InvalidArgument("demo geometry");
  std::ostringstream s;
  s << "# The MCM mission's scripted operator (fls.wire.CommandScript, text format); GO BACK\n"
    << "# to the first detection is fls-topside's --go-back-first-detection.\n"
    << "command { set_range { range_m: " << kMcmRangeM << " } }\n"
    << "command { request_detail { box { min_lat_deg: " << Fmt(a->lat_deg)
    << " min_lon_deg: " << Fmt(a->lon_deg) << " max_lat_deg: " << Fmt(b->lat_deg)
    << " max_lon_deg: " << Fmt(b->lon_deg) << " } cell_m: 0.2 quality: 90 } }\n";
  return s.str();
}

Result<std::string> DemoCommands(bool go_back) {
  // fls-subsea runs with its default mission origin.
  const config::SubseaConfig defaults;
  auto frame = geo::LocalFrame::Create({defaults.origin_lat_deg(), defaults.origin_lon_deg()});
  if (!frame.ok()) return frame.status();
  auto a = frame->ToLatLon({12.0, -6.0});
  auto b = frame->ToLatLon({22.0, 6.0});
  auto p = frame->ToLatLon({14.0, 4.0});
  if (!a.ok() || !b.ok() || !p.ok()) return Status::InvalidArgument("demo geometry");
  std::ostringstream s;
  s << "# The demo's scripted operator (fls.wire.CommandScript, text format).\n"
    << "command { set_range { range_m: 25 } }\n"
    << "command { set_tilt { tilt_deg: 12 } }\n"
    << "command { request_detail { box { min_lat_deg: " << Fmt(a->lat_deg)
    << " min_lon_deg: " << Fmt(a->lon_deg) << " max_lat_deg: " << Fmt(b->lat_deg)
    << " max_lon_deg: " << Fmt(b->lon_deg) << " } cell_m: 0.2 quality: 90 } }\n";
  // A cross of 15 m half-legs: longer than the ASV's turn radius, so it can be flown.
  if (go_back) {
    s << "command { go_back { lat_deg: " << Fmt(p->lat_deg) << " lon_deg: " << Fmt(p->lon_deg)
      << " radius_m: 15 } }\n";
  }
  return s.str();
}

// A daemon's statistics file; a missing one is the daemon's fault, and the error says so.
Result<nlohmann::json> ReadJson(const std::string& path) {
  auto json = ReadJsonFile(path);
  if (!json.ok() && json.status().code() == Status::Code::kNotFound) {
    return Status::NotFound(path + ": missing (the daemon did not write its statistics)");
  }
  return json;
}

}  // namespace

config::DemoConfig EffectiveConfig(const config::DemoConfig& in) {
  if (in.scenario() != "mcm") return in;
  config::DemoConfig c = in;
  c.set_scenario("lawnmower");
  if (!in.has_frames()) c.set_frames(kMcmFrames);
  if (!in.has_modem()) c.set_modem("clean-5400");
  if (!in.has_loss()) c.set_loss(0.05);
  if (!in.has_partial_every()) c.set_partial_every(kMcmPartialEvery);
  return c;
}

Status ValidateConfig(const config::DemoConfig& in) {
  const config::DemoConfig c = EffectiveConfig(in);
  if (c.out_dir().empty()) return Status::InvalidArgument("--out DIR is required");
  if (auto p = sim::ParsePattern(c.scenario()); !p.ok()) {
    return Status::InvalidArgument("--scenario: " + p.status().message() + " (or mcm)");
  }
  if (c.frames() < 1 || c.frames() > 1000000)
    return Status::InvalidArgument("frames must be 1..1000000");
  if (!(c.bitrate_bps() > 0)) return Status::InvalidArgument("bitrate_bps must be > 0");
  if (c.has_delay_ms() && !(c.delay_ms() >= 0))
    return Status::InvalidArgument("delay_ms must be >= 0");
  if (!(c.warp() > 0 && c.warp() <= 1000))
    return Status::InvalidArgument("warp must be in (0, 1000]");
  if (!(c.timeout_s() >= 0)) return Status::InvalidArgument("timeout_s must be >= 0");
  if (!c.modem().empty()) {
    if (auto m = link_sim::ModemPreset(c.modem()); !m.ok()) {
      return Status::InvalidArgument("--modem: " + m.status().message());
    }
  }
  if (!(c.loss() >= 0 && c.loss() < 1)) return Status::InvalidArgument("loss must be in [0, 1)");
  if (c.loss() > 0 && c.modem().empty())
    return Status::InvalidArgument("--loss needs --modem (the frame channel has no loss model)");
  return Status::Ok();
}

Result<MissionOutcome> RunMission(const config::DemoConfig& requested, const MissionHooks& hooks) {
  const auto wall_start = std::chrono::steady_clock::now();
  const bool mcm = requested.scenario() == "mcm";
  const config::DemoConfig c = EffectiveConfig(requested);
  const fs::path out = c.out_dir();
  const fs::path logs = out / "logs";
  if (Status s = EnsureDirectory(logs.string()); !s.ok()) return s;
  const std::string bin = BinDir(c);
  auto commands = mcm ? McmCommands() : DemoCommands(c.go_back());
  if (!commands.ok()) return commands.status();
  const std::string commands_path = (out / "commands.pb.txt").string();
  if (Status s = WriteFileAtomic(commands_path, commands.value()); !s.ok()) return s;

  // Mission time allowed: the pings, the data over the link at the configured rate (with loss,
  // each packet needs 1 / (1 - loss) tries and the ARQ waits out lost polls), margin.
  const double ping_rate_hz = 10.0;
  double bitrate_bps = c.bitrate_bps();
  if (!c.modem().empty()) bitrate_bps = link_sim::ModemPreset(c.modem())->bitrate_bps;
  const double delivered = (1.0 - c.loss()) * (1.0 - c.loss());
  const double timeout_s =
      c.timeout_s() > 0
          ? c.timeout_s()
          : c.frames() / ping_rate_hz * 2 + c.frames() * 20000.0 / bitrate_bps / delivered +
                (c.loss() > 0 ? 120 : 60) + (c.go_back() ? kGoBackAllowanceS : 0.0);
  const std::string warp = Fmt(c.warp());
  const std::string link_stats = (out / "logs" / "link_stats.json").string();
  const std::string topside_stats = (out / "logs" / "topside_stats.json").string();
  const std::string subsea_stats = (out / "logs" / "subsea_stats.json").string();
  for (const auto& f : {link_stats, topside_stats, subsea_stats}) fs::remove(f);
  // A new mission: the daemons' link state (queues, received ids) of an earlier run in this
  // directory must not replay into it.
  const fs::path topside_state = out / "state";
  const fs::path subsea_state = out / "subsea_state";
  for (const auto& d : {topside_state, subsea_state}) {
    std::error_code ec;
    fs::remove_all(d, ec);
    if (ec) return Status::IoError(d.string() + ": cannot remove: " + ec.message());
  }
  // A new key for each mission, private to this user: the counters of an earlier mission's
  // key are gone with its state, so its key must not be used again (docs/security.md).
  const fs::path key_file = out / "link.key";
  std::vector<std::string> key_args;
  {
    std::error_code ec;
    fs::remove(key_file, ec);
    if (ec) return Status::IoError(key_file.string() + ": cannot remove: " + ec.message());
  }
  if (!c.insecure_link()) {
    if (auto key = link::CreateKeyFile(key_file.string()); !key.ok()) return key.status();
    key_args = {"--key-file", key_file.string()};
  }

  std::vector<std::string> link_args = {
      "--subsea-port", "0",  "--topside-port", "0",       "--bitrate-bps", Fmt(c.bitrate_bps()),
      "--warp",        warp, "--stats-json",   link_stats};
  if (c.has_delay_ms()) link_args.insert(link_args.end(), {"--delay-ms", Fmt(c.delay_ms())});
  if (!c.modem().empty()) {
    link_args.insert(link_args.end(), {"--modem", c.modem(), "--seed", std::to_string(c.seed())});
    if (c.loss() > 0) link_args.insert(link_args.end(), {"--loss", Fmt(c.loss())});
  }
  auto link =
      ChildProcess::Start(bin + "/fls-link-sim", link_args, (logs / "fls-link-sim.out").string(),
                          (logs / "fls-link-sim.log").string());
  if (!link.ok()) return link.status();
  unsigned subsea_port = 0, topside_port = 0;
  if (Status s = ReadLinkSimPorts((logs / "fls-link-sim.out").string(), *link, &subsea_port,
                                  &topside_port);
      !s.ok()) {
    return s;
  }

  std::vector<std::string> topside_args = {"--link",
                                           "127.0.0.1:" + std::to_string(topside_port),
                                           "--out",
                                           out.string(),
                                           "--commands-file",
                                           commands_path,
                                           "--exit-when-complete",
                                           "--max-runtime-s",
                                           Fmt(timeout_s),
                                           "--warp",
                                           warp,
                                           "--stats-json",
                                           topside_stats,
                                           "--state-dir",
                                           topside_state.string()};
  topside_args.insert(topside_args.end(), key_args.begin(), key_args.end());
  if (mcm && c.go_back()) {
    topside_args.insert(topside_args.end(), {"--go-back-first-detection", Fmt(kMcmGoBackRadiusM)});
  }
  const bool serving = c.has_serve_port();
  if (serving) {
    topside_args.insert(topside_args.end(),
                        {"--serve", std::to_string(c.serve_port()), "--serve-after-complete"});
  }
  auto topside =
      ChildProcess::Start(bin + "/fls-topside", topside_args, (logs / "fls-topside.out").string(),
                          (logs / "fls-topside.log").string());
  if (!topside.ok()) return topside.status();
  if (serving) {
    auto url = ReadConsoleUrl((logs / "fls-topside.out").string(), *topside);
    if (!url.ok()) return url.status();
    if (hooks.on_console_url) hooks.on_console_url(*url);
  }
  // With a console, fls-topside stays up after the mission; its statistics file says when the
  // mission is complete.
  auto topside_says_complete = [&] {
    if (!serving) return false;
    const auto j = ReadJsonFile(topside_stats);  // Missing or half-written: not yet.
    return j.ok() && j->value("mission_complete", false);
  };
  std::vector<std::string> subsea_args = {
      "--link",         "127.0.0.1:" + std::to_string(subsea_port),
      "--frames",       std::to_string(c.frames()),
      "--seed",         std::to_string(c.seed()),
      "--scenario",     c.scenario(),
      "--cell-m",       Fmt(kDemoCellM),
      "--ping-rate-hz", Fmt(ping_rate_hz),
      "--warp",         warp,
      "--stats-json",   subsea_stats,
      "--truth-json",   (out / "truth.json").string(),
      "--state-dir",    subsea_state.string()};
  subsea_args.insert(subsea_args.end(), key_args.begin(), key_args.end());
  if (mcm) subsea_args.insert(subsea_args.end(), {"--target-kinds", kMcmTargetKinds});
  if (c.has_partial_every()) {
    subsea_args.insert(subsea_args.end(), {"--partial-every", std::to_string(c.partial_every())});
  }
  auto subsea =
      ChildProcess::Start(bin + "/fls-subsea", subsea_args, (logs / "fls-subsea.out").string(),
                          (logs / "fls-subsea.log").string());
  if (!subsea.ok()) return subsea.status();

  // The topside ends the mission: it exits once everything is in (or at its time limit).
  std::optional<int> topside_code;
  const auto wall_limit = milliseconds(static_cast<int64_t>(timeout_s / c.warp() * 1000) + 30000);
  const auto deadline = std::chrono::steady_clock::now() + wall_limit;
  std::string failure;
  while (!(topside_code = topside->Poll()) && !topside_says_complete()) {
    for (ChildProcess* p : {&link.value(), &subsea.value()}) {
      if (auto code = p->Poll()) {
        failure =
            p->name() + " exited early with " + std::to_string(*code) + "; see " + p->stderr_path();
      }
    }
    if (!failure.empty()) break;
    if (std::chrono::steady_clock::now() >= deadline) {
      failure =
          "fls-topside did not finish within the wall-clock limit; see " + topside->stderr_path();
      break;
    }
    std::this_thread::sleep_for(milliseconds(50));
  }
  const int subsea_code = subsea->Stop(milliseconds(5000));
  const int link_code = link->Stop(milliseconds(5000));
  const int topside_rc =
      topside_code.value_or(serving && failure.empty() ? 0 : topside->Stop(milliseconds(5000)));
  if (failure.empty() && topside_rc != 0) {
    failure =
        "fls-topside exited with " + std::to_string(topside_rc) + "; see " + topside->stderr_path();
  }
  if (failure.empty() && subsea_code != 0) {
    failure =
        "fls-subsea exited with " + std::to_string(subsea_code) + "; see " + subsea->stderr_path();
  }
  if (failure.empty() && link_code != 0) {
    failure =
        "fls-link-sim exited with " + std::to_string(link_code) + "; see " + link->stderr_path();
  }

  auto ls = ReadJson(link_stats);
  auto ts = ReadJson(topside_stats);
  auto ss = ReadJson(subsea_stats);
  for (const auto* r : {&ls, &ts, &ss}) {
    if (!r->ok())
      return Status::Unavailable((failure.empty() ? "" : failure + "; ") + r->status().message());
  }
  const nlohmann::json& L = ls.value();
  const nlohmann::json& T = ts.value();
  const nlohmann::json& S = ss.value();
  MissionOutcome outcome;
  nlohmann::json& r = outcome.report;
  r["frames_processed"] = S["frames_processed"];
  r["partial_mosaics_sent"] = S["partial_mosaics_sent"];
  r["partial_mosaics_received"] = T["partial_mosaics_received"];
  r["bytes_subsea_to_topside"] = L["subsea_to_topside"]["bytes_delivered"];
  r["bytes_topside_to_subsea"] = L["topside_to_subsea"]["bytes_delivered"];
  r["commands_sent"] = T["commands_sent"];
  r["commands_acked"] = T["commands_acked"];
  r["commands_rejected"] = T["commands_rejected"];
  r["commands_executed"] = T["commands_executed"];
  r["commands"] = T["commands"];
  r["mission_time_s"] = T["mission_time_s"];
  r["wall_s"] =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  r["warp"] = c.warp();
  r["frames_requested"] = c.frames();
  r["scenario"] = requested.scenario();
  r["modem"] = c.modem();
  r["loss"] = c.loss();
  r["link_sealed"] = !c.insecure_link();
  if (mcm) r["target_kinds"] = kMcmTargetKinds;
  r["link"] = L;
  // Each daemon's end of the reliable transport (LinkClientJson; docs/link.md).
  r["transport"] = {{"subsea", S.value("link", nlohmann::json::object())},
                    {"topside", T.value("link", nlohmann::json::object())}};
  r["global_mosaic"] = T.value("mosaic", nlohmann::json::object());
  // The ATR against the simulator's truth: a mine-like target is found when a detection in
  // detections.geojson (what the operator's GIS shows) lies within kFoundM of it (issue 7).
  constexpr double kFoundM = 1.5;
  bool go_back_executed = false;
  for (const auto& cmd : T.value("commands", nlohmann::json::array())) {
    if (cmd.value("kind", "") == "go_back" && cmd.value("state", "") == "executed") {
      go_back_executed = true;
    }
  }
  r["go_back_executed"] = go_back_executed;
  r["partial_summaries_sent"] = S.value("partial_summaries_sent", 0);
  r["partial_summaries_received"] = T.value("partial_summaries_received", 0);
  r["detections_topside"] = T.value("detections_topside", 0);
  if (auto truth = ReadJson((out / "truth.json").string());
      truth.ok() && truth->contains("targets")) {
    const nlohmann::json targets = (*truth)["targets"];
    auto geojson = ReadJson((out / "detections.geojson").string());
    if (!geojson.ok()) return geojson.status();
    auto frame = geo::LocalFrame::Create(
        {truth->at("origin").value("lat", 0.0), truth->at("origin").value("lon", 0.0)});
    if (!frame.ok()) return Status::Corruption("truth.json origin: " + frame.status().message());
    std::vector<Eigen::Vector2d> found_at;  // Each detection in the local frame.
    for (const auto& f : geojson->value("features", nlohmann::json::array())) {
      const auto& c = f["geometry"]["coordinates"];
      auto xy = frame->ToLocal({c[1].get<double>(), c[0].get<double>()});
      if (xy.ok()) found_at.push_back(*xy);
    }
    uint64_t found = 0;
    for (const auto& t : targets) {
      const Eigen::Vector2d at(t.value("x_m", 0.0), t.value("y_m", 0.0));
      for (const Eigen::Vector2d& d : found_at) {
        if ((d - at).norm() <= kFoundM) {
          ++found;
          break;
        }
      }
    }
    r["targets_total"] = targets.size();
    r["targets_found"] = found;
    r["target_found_radius_m"] = kFoundM;
  }
  if (Status s = WriteJsonFile((out / "report.json").string(), r); !s.ok()) return s;

  const uint64_t sent = S["partial_mosaics_sent"].get<uint64_t>();
  const uint64_t received = T["partial_mosaics_received"].get<uint64_t>();
  const uint64_t commands_sent = T["commands_sent"].get<uint64_t>();
  const uint64_t commands_acked = T["commands_acked"].get<uint64_t>();
  if (!failure.empty()) {
    outcome.why = failure;
  } else if (sent == 0 || received != sent) {
    outcome.why =
        std::to_string(received) + " of " + std::to_string(sent) + " partial mosaics received";
  } else if (commands_acked != commands_sent || commands_sent == 0) {
    outcome.why = std::to_string(commands_acked) + " of " + std::to_string(commands_sent) +
                  " commands acknowledged";
  } else if (!fs::exists(out / "global_mosaic.png")) {
    outcome.why = "no global_mosaic.png was written";
  }
  outcome.success = outcome.why.empty();
  if (serving && !topside_code) {
    if (hooks.on_mission_done) hooks.on_mission_done(outcome);
    topside->Stop(milliseconds(5000));
  }
  return outcome;
}

}  // namespace fls::demo
