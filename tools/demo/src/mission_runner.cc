#include "fls/demo/mission_runner.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>
#include <regex>
#include <sstream>
#include <thread>
#include <vector>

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
  if (c.vehicles() < 1 || c.vehicles() > kMaxDemoVehicles) {
    return Status::InvalidArgument("vehicles must be 1.." + std::to_string(kMaxDemoVehicles));
  }
  if (c.loss() > 0 && c.modem().empty())
    return Status::InvalidArgument("--loss needs --modem (the frame channel has no loss model)");
  return Status::Ok();
}

namespace {

// One vehicle of the mission: its own fls-link-sim (its acoustic channel), fls-subsea, key,
// state, logs and outputs. A mission of one vehicle keeps the files where they always were
// (OUT/, OUT/logs/, OUT/link.key); a fleet puts each vehicle's in OUT/NAME/, OUT/logs/NAME/
// and OUT/keys/NAME.key.
struct VehicleRun {
  std::string name;  // "" when the mission has one vehicle.
  fs::path out, logs, subsea_state, key_file;
  std::string link_stats, subsea_stats;
  std::optional<ChildProcess> link, subsea;
  unsigned subsea_port = 0, topside_port = 0;

  // `what`, prefixed with the vehicle's name in a fleet.
  std::string Named(const std::string& what) const {
    return name.empty() || what.empty() ? what : name + ": " + what;
  }
};

std::vector<VehicleRun> PlanFleet(const config::DemoConfig& c, const fs::path& out) {
  std::vector<VehicleRun> fleet(c.vehicles());
  for (uint32_t i = 0; i < c.vehicles(); ++i) {
    VehicleRun& v = fleet[i];
    if (c.vehicles() > 1) v.name = "auv-" + std::to_string(i + 1);
    v.out = v.name.empty() ? out : out / v.name;
    v.logs = v.name.empty() ? out / "logs" : out / "logs" / v.name;
    v.subsea_state = v.name.empty() ? out / "subsea_state" : out / "subsea_state" / v.name;
    v.key_file = v.name.empty() ? out / "link.key" : out / "keys" / (v.name + ".key");
    v.link_stats = (v.logs / "link_stats.json").string();
    v.subsea_stats = (v.logs / "subsea_stats.json").string();
  }
  return fleet;
}

// A new mission in `out`: what an earlier one wrote there goes first, fls-demo's own names
// only. Its link state (queues, received ids) and keys must not replay into the new one, and
// a new key for each mission, private to this user: the counters of an earlier mission's key
// are gone with its state, so its key must not be used again (docs/security.md). Its outputs
// must not stand beside the new ones (a fleet after one vehicle, or the other way round, would
// leave the other layout's files).
Status RemoveEarlierMission(const fs::path& out) {
  std::vector<fs::path> earlier = {
      "state",      "subsea_state",       "keys",          "link.key",       "logs", "report.json",
      "truth.json", "detections.geojson", "track.geojson", "commands.pb.txt"};
  for (const char* ext : {".png", ".pgw", ".tif", ".kml"}) {
    earlier.push_back(std::string("global_mosaic") + ext);
  }
  for (uint32_t i = 1; i <= kMaxDemoVehicles; ++i) earlier.push_back("auv-" + std::to_string(i));
  for (const fs::path& name : earlier) {
    std::error_code ec;
    fs::remove_all(out / name, ec);
    if (ec) return Status::IoError((out / name).string() + ": cannot remove: " + ec.message());
  }
  return Status::Ok();
}

// The counts a fleet's report adds up over its vehicles (each vehicle's own are under
// vehicles.NAME).
constexpr const char* kSummedKeys[] = {"frames_processed",
                                       "partial_mosaics_sent",
                                       "partial_mosaics_received",
                                       "bytes_subsea_to_topside",
                                       "bytes_topside_to_subsea",
                                       "commands_sent",
                                       "commands_acked",
                                       "commands_rejected",
                                       "commands_executed",
                                       "partial_summaries_sent",
                                       "partial_summaries_received",
                                       "detections_topside",
                                       "targets_total",
                                       "targets_found"};

// A mine-like target is found when a detection in detections.geojson (what the operator's GIS
// shows) lies within this distance of it (issue 7).
constexpr double kFoundM = 1.5;

// One vehicle's figures from its link's (L), its station's (T) and its own (S) statistics, and
// its ATR against the simulator's truth in `dir`.
Result<nlohmann::json> VehicleReport(const nlohmann::json& L, const nlohmann::json& T,
                                     const nlohmann::json& S, const fs::path& dir) {
  nlohmann::json r;
  r["frames_processed"] = S.value("frames_processed", uint64_t{0});
  r["partial_mosaics_sent"] = S.value("partial_mosaics_sent", uint64_t{0});
  r["partial_mosaics_received"] = T.value("partial_mosaics_received", uint64_t{0});
  const nlohmann::json none = nlohmann::json::object();
  r["bytes_subsea_to_topside"] =
      L.value("subsea_to_topside", none).value("bytes_delivered", uint64_t{0});
  r["bytes_topside_to_subsea"] =
      L.value("topside_to_subsea", none).value("bytes_delivered", uint64_t{0});
  r["commands_sent"] = T.value("commands_sent", uint64_t{0});
  r["commands_acked"] = T.value("commands_acked", uint64_t{0});
  r["commands_rejected"] = T.value("commands_rejected", uint64_t{0});
  r["commands_executed"] = T.value("commands_executed", uint64_t{0});
  r["commands"] = T.value("commands", nlohmann::json::array());
  r["mission_time_s"] = T.value("mission_time_s", 0.0);
  r["link"] = L;
  // Each daemon's end of the reliable transport (LinkClientJson; docs/link.md).
  r["transport"] = {{"subsea", S.value("link", nlohmann::json::object())},
                    {"topside", T.value("link", nlohmann::json::object())}};
  r["global_mosaic"] = T.value("mosaic", nlohmann::json::object());
  bool go_back_executed = false;
  for (const auto& cmd : r["commands"]) {
    if (cmd.value("kind", "") == "go_back" && cmd.value("state", "") == "executed") {
      go_back_executed = true;
    }
  }
  r["go_back_executed"] = go_back_executed;
  r["partial_summaries_sent"] = S.value("partial_summaries_sent", uint64_t{0});
  r["partial_summaries_received"] = T.value("partial_summaries_received", uint64_t{0});
  r["detections_topside"] = T.value("detections_topside", uint64_t{0});
  if (auto truth = ReadJson((dir / "truth.json").string());
      truth.ok() && truth->contains("targets")) {
    const nlohmann::json targets = (*truth)["targets"];
    auto geojson = ReadJson((dir / "detections.geojson").string());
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
  return r;
}

// What a vehicle's mission lacks ("" when nothing): a partial mosaic sent but not received, a
// command not acknowledged, no global mosaic in `dir`.
std::string Shortfall(const nlohmann::json& r, const fs::path& dir) {
  const uint64_t sent = r["partial_mosaics_sent"].get<uint64_t>();
  const uint64_t received = r["partial_mosaics_received"].get<uint64_t>();
  const uint64_t commands_sent = r["commands_sent"].get<uint64_t>();
  const uint64_t commands_acked = r["commands_acked"].get<uint64_t>();
  if (sent == 0 || received != sent) {
    return std::to_string(received) + " of " + std::to_string(sent) + " partial mosaics received";
  }
  if (commands_acked != commands_sent || commands_sent == 0) {
    return std::to_string(commands_acked) + " of " + std::to_string(commands_sent) +
           " commands acknowledged";
  }
  if (!fs::exists(dir / "global_mosaic.png")) return "no global_mosaic.png was written";
  return "";
}

}  // namespace

Result<MissionOutcome> RunMission(const config::DemoConfig& requested, const MissionHooks& hooks) {
  const auto wall_start = std::chrono::steady_clock::now();
  const bool mcm = requested.scenario() == "mcm";
  const config::DemoConfig c = EffectiveConfig(requested);
  const fs::path out = c.out_dir();
  const fs::path logs = out / "logs";
  if (Status s = RemoveEarlierMission(out); !s.ok()) return s;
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
  const std::string topside_stats = (out / "logs" / "topside_stats.json").string();
  const fs::path topside_state = out / "state";
  std::vector<VehicleRun> fleet = PlanFleet(c, out);
  for (VehicleRun& v : fleet) {
    for (const fs::path& d : {v.out, v.logs}) {
      if (Status s = EnsureDirectory(d.string()); !s.ok()) return s;
    }
    if (!c.insecure_link()) {
      if (Status s = EnsureDirectory(v.key_file.parent_path().string()); !s.ok()) return s;
      if (auto key = link::CreateKeyFile(v.key_file.string()); !key.ok()) return key.status();
    }
  }

  // One fls-link-sim per vehicle: each its own acoustic channel.
  for (size_t i = 0; i < fleet.size(); ++i) {
    VehicleRun& v = fleet[i];
    std::vector<std::string> link_args = {
        "--subsea-port", "0",  "--topside-port", "0",         "--bitrate-bps", Fmt(c.bitrate_bps()),
        "--warp",        warp, "--stats-json",   v.link_stats};
    if (c.has_delay_ms()) link_args.insert(link_args.end(), {"--delay-ms", Fmt(c.delay_ms())});
    if (!c.modem().empty()) {
      link_args.insert(link_args.end(),
                       {"--modem", c.modem(), "--seed", std::to_string(c.seed() + i)});
      if (c.loss() > 0) link_args.insert(link_args.end(), {"--loss", Fmt(c.loss())});
    }
    auto link = ChildProcess::Start(bin + "/fls-link-sim", link_args,
                                    (v.logs / "fls-link-sim.out").string(),
                                    (v.logs / "fls-link-sim.log").string());
    if (!link.ok()) return link.status();
    v.link.emplace(std::move(link).value());
    if (Status s = ReadLinkSimPorts((v.logs / "fls-link-sim.out").string(), *v.link, &v.subsea_port,
                                    &v.topside_port);
        !s.ok()) {
      return s;
    }
  }

  std::vector<std::string> topside_args = {"--out",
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
  if (fleet.size() == 1) {
    topside_args.insert(topside_args.end(),
                        {"--link", "127.0.0.1:" + std::to_string(fleet[0].topside_port)});
    if (!c.insecure_link()) {
      topside_args.insert(topside_args.end(), {"--key-file", fleet[0].key_file.string()});
    }
  } else {
    for (const VehicleRun& v : fleet) {
      topside_args.insert(
          topside_args.end(),
          {"--vehicle", v.name + "=127.0.0.1:" + std::to_string(v.topside_port) +
                            (c.insecure_link() ? "" : ",key=" + v.key_file.string())});
    }
  }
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
    auto console = ReadConsole((logs / "fls-topside.out").string(), *topside);
    if (!console.ok()) return console.status();
    if (hooks.on_console) hooks.on_console(*console);
  }
  // With a console, fls-topside stays up after the mission; its statistics file says when the
  // mission is complete.
  auto topside_says_complete = [&] {
    if (!serving) return false;
    const auto j = ReadJsonFile(topside_stats);  // Missing or half-written: not yet.
    return j.ok() && j->value("mission_complete", false);
  };
  for (size_t i = 0; i < fleet.size(); ++i) {
    VehicleRun& v = fleet[i];
    std::vector<std::string> subsea_args = {
        "--link",         "127.0.0.1:" + std::to_string(v.subsea_port),
        "--vehicle-id",   std::to_string(i + 1),
        "--frames",       std::to_string(c.frames()),
        "--seed",         std::to_string(c.seed() + i),
        "--scenario",     c.scenario(),
        "--cell-m",       Fmt(kDemoCellM),
        "--ping-rate-hz", Fmt(ping_rate_hz),
        "--warp",         warp,
        "--stats-json",   v.subsea_stats,
        "--truth-json",   (v.out / "truth.json").string(),
        "--state-dir",    v.subsea_state.string()};
    if (!c.insecure_link())
      subsea_args.insert(subsea_args.end(), {"--key-file", v.key_file.string()});
    if (mcm) subsea_args.insert(subsea_args.end(), {"--target-kinds", kMcmTargetKinds});
    if (c.has_partial_every()) {
      subsea_args.insert(subsea_args.end(), {"--partial-every", std::to_string(c.partial_every())});
    }
    if (c.has_send_threshold()) {
      subsea_args.insert(subsea_args.end(),
                         {"--send-threshold", std::to_string(c.send_threshold())});
    }
    auto subsea =
        ChildProcess::Start(bin + "/fls-subsea", subsea_args, (v.logs / "fls-subsea.out").string(),
                            (v.logs / "fls-subsea.log").string());
    if (!subsea.ok()) return subsea.status();
    v.subsea.emplace(std::move(subsea).value());
  }

  // The topside ends the mission: it exits once everything is in (or at its time limit).
  std::optional<int> topside_code;
  const auto wall_limit = milliseconds(static_cast<int64_t>(timeout_s / c.warp() * 1000) + 30000);
  const auto deadline = std::chrono::steady_clock::now() + wall_limit;
  std::string failure;
  while (!(topside_code = topside->Poll()) && !topside_says_complete()) {
    for (VehicleRun& v : fleet) {
      for (ChildProcess* p : {&*v.link, &*v.subsea}) {
        if (auto code = p->Poll(); code && failure.empty()) {
          failure = v.Named(p->name() + " exited early with " + std::to_string(*code) + "; see " +
                            p->stderr_path());
        }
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
  std::string vehicle_failure;
  for (VehicleRun& v : fleet) {
    const int subsea_code = v.subsea->Stop(milliseconds(5000));
    const int link_code = v.link->Stop(milliseconds(5000));
    if (vehicle_failure.empty() && subsea_code != 0) {
      vehicle_failure = v.Named("fls-subsea exited with " + std::to_string(subsea_code) + "; see " +
                                v.subsea->stderr_path());
    }
    if (vehicle_failure.empty() && link_code != 0) {
      vehicle_failure = v.Named("fls-link-sim exited with " + std::to_string(link_code) + "; see " +
                                v.link->stderr_path());
    }
  }
  const int topside_rc =
      topside_code.value_or(serving && failure.empty() ? 0 : topside->Stop(milliseconds(5000)));
  if (failure.empty() && topside_rc != 0) {
    failure =
        "fls-topside exited with " + std::to_string(topside_rc) + "; see " + topside->stderr_path();
  }
  if (failure.empty()) failure = vehicle_failure;

  auto ts = ReadJson(topside_stats);
  if (!ts.ok()) {
    return Status::Unavailable((failure.empty() ? "" : failure + "; ") + ts.status().message());
  }
  const nlohmann::json& T = ts.value();
  MissionOutcome outcome;
  nlohmann::json& r = outcome.report;
  r = nlohmann::json::object();
  std::string why;  // The first vehicle's shortfall.
  for (const VehicleRun& v : fleet) {
    auto ls = ReadJson(v.link_stats);
    auto ss = ReadJson(v.subsea_stats);
    for (const auto* j : {&ls, &ss}) {
      if (!j->ok()) {
        return Status::Unavailable((failure.empty() ? "" : failure + "; ") + j->status().message());
      }
    }
    const nlohmann::json& Tv =
        v.name.empty()
            ? T
            : T.value("vehicles", nlohmann::json::object()).value(v.name, nlohmann::json::object());
    auto vr = VehicleReport(*ls, Tv, *ss, v.out);
    if (!vr.ok()) return vr.status();
    if (why.empty()) why = v.Named(Shortfall(*vr, v.out));
    if (fleet.size() == 1) {
      r = std::move(vr).value();
    } else {
      for (const char* key : kSummedKeys) {
        if (vr->contains(key)) r[key] = r.value(key, uint64_t{0}) + (*vr)[key].get<uint64_t>();
      }
      r["go_back_executed"] =
          r.value("go_back_executed", true) && vr->value("go_back_executed", false);
      r["vehicles"][v.name] = std::move(vr).value();
    }
  }
  r["mission_time_s"] = T["mission_time_s"];
  r["wall_s"] =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  r["warp"] = c.warp();
  r["frames_requested"] = c.frames();
  r["scenario"] = requested.scenario();
  r["modem"] = c.modem();
  r["loss"] = c.loss();
  r["link_sealed"] = !c.insecure_link();
  r["vehicle_count"] = fleet.size();
  if (mcm) r["target_kinds"] = kMcmTargetKinds;
  if (Status s = WriteJsonFile((out / "report.json").string(), r); !s.ok()) return s;

  outcome.why = failure.empty() ? why : failure;
  outcome.success = outcome.why.empty();
  if (serving && !topside_code) {
    if (hooks.on_mission_done) hooks.on_mission_done(outcome);
    topside->Stop(milliseconds(5000));
  }
  return outcome;
}

}  // namespace fls::demo
