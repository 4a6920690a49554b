// fls-bench soak (issue 8, item 3): one mission twice, without faults and through every fault
// at once, with real processes over loopback; then an audit of what each end's files say.
//
// How each figure is measured (nothing is taken from a process's word alone):
//   sent, delivered, lost, expired   every message either end queued, from its outgoing journal
//       (QueueJournal::Replay keeps each push and whether it was confirmed or expired), checked
//       against the far end's received-ids file (ReceivedIds::Check): delivered if the far end
//       took it; else expired if its TTL was reported passed; else pending_at_end if it is
//       still in the journal when the mission ends (a restart would send it: the vehicle's
//       last statuses); else lost (confirmed, yet never taken).
//   duplicates   partial mosaics the station applied twice (its partial_mosaics_duplicate, which
//       its restart's replay of the received log counts again) plus deliveries of one message
//       twice (impossible by the received ids, counted anyway as the received log's repeats).
//   forged_*, replayed_*   what fls-link-sim's attacker sent (its stats) against what the two
//       ends refused, summed over every process life (the daemons write --stats-json every few
//       seconds, so a SIGKILL leaves figures): accepted = sent - refused. And no forged command
//       id (0xF0 << 56 up) may appear in any vehicle log.
//   mosaic_identical   the faulted run's global_mosaic.png decoded and compared pixel by pixel
//       with the fault-free run's.
//   commands_executed_once   each command of the vessel's is answered executed, and each
//       vehicle log together accepts it exactly once.
#include <sys/stat.h>

#include <algorithm>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <chrono>
#include <cinttypes>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <regex>
#include <sstream>
#include <thread>

#include "fls/bench/suites.h"
#include "fls/common/files.h"
#include "fls/common/link/key_store.h"
#include "fls/common/link/priority_queue.h"
#include "fls/common/link/queue_journal.h"
#include "fls/demo/child_process.h"
#include "process_support.h"

namespace fls::bench {
namespace {

namespace fs = std::filesystem;
using demo::ChildProcess;
using std::chrono::milliseconds;
using SteadyClock = std::chrono::steady_clock;

constexpr uint64_t kForgedCommandIdBase = uint64_t{0xF0} << 56;  // fls-link-sim's attacker.
constexpr double kStatsEveryS = 5.0;                             // Mission time.

// POST a console command (JSON) to fls-topside's console, with its secret.
Status PostCommand(const demo::ConsoleAddress& console, const std::string& body) {
  const std::string& url = console.url;
  std::smatch m;
  if (!std::regex_search(url, m, std::regex("http://([^:/]+):([0-9]+)"))) {
    return Status::InvalidArgument("console url " + url);
  }
  try {
    boost::asio::io_context io;
    boost::asio::ip::tcp::resolver resolver(io);
    boost::asio::ip::tcp::socket socket(io);
    boost::asio::connect(socket, resolver.resolve(m[1].str(), m[2].str()));
    const std::string request =
        "POST /api/commands HTTP/1.1\r\nHost: " + m[1].str() + ":" + m[2].str() +
        "\r\nAuthorization: Bearer " + console.token +
        "\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) +
        "\r\nConnection: close\r\n\r\n" + body;
    boost::asio::write(socket, boost::asio::buffer(request));
    std::string response;
    boost::system::error_code ec;
    char buf[4096];
    for (;;) {
      const size_t n = socket.read_some(boost::asio::buffer(buf), ec);
      response.append(buf, n);
      if (ec) break;
    }
    if (response.rfind("HTTP/1.1 200", 0) != 0) {
      return Status::Unavailable("console refused " + body + ": " +
                                 response.substr(0, response.find("\r\n")));
    }
  } catch (const std::exception& e) {
    return Status::Unavailable(std::string("console: ") + e.what());
  }
  return Status::Ok();
}

struct Mission {
  bool faulted = false;
  std::string dir, out, subsea_state, key;
  std::vector<std::string> subsea_stats, topside_stats, subsea_logs;  // One per process life.
  std::string link_stats;
  size_t partials_pending_at_kill = 0;
  size_t messages_pending_at_kill = 0;
  double wall_s = 0;
};

std::string LinkConfig(const SoakOptions& o, bool faulted, const std::string& stats,
                       unsigned subsea_port, unsigned topside_port) {
  std::ostringstream c;
  c << "subsea_port: " << subsea_port << "\ntopside_port: " << topside_port
    << "\nmodem: \"clean-5400\"\nwarp: " << o.warp << "\nseed: " << o.seed << "\nstats_json: \""
    << stats << "\"\nlive_stats_interval_s: 0\n";
  if (!faulted) return c.str();
  // Bursts of 3 packets on average; p_good_to_bad sets the long-run loss.
  const double p_bg = 1.0 / 3.0;
  const double p_gb = o.burst_loss / (1.0 - o.burst_loss) * p_bg;
  c << "impairments {\n  gilbert_elliott { p_good_to_bad: " << p_gb << " p_bad_to_good: " << p_bg
    << " loss_good: 0 loss_bad: 1 }\n  outage { start_s: " << o.outage_start_s
    << " end_s: " << o.outage_start_s + o.outage_s << " }\n}\n"
    << "inject { forged: " << o.forged << " replayed: " << o.replayed
    << " start_s: 5 interval_s: 1 }\n";
  return c.str();
}

Result<Mission> RunMission(const SoakOptions& o, bool faulted, const std::string& dir) {
  Mission mission;
  mission.faulted = faulted;
  mission.dir = dir;
  mission.out = dir + "/out";
  mission.subsea_state = dir + "/subsea_state";
  mission.key = dir + "/link.key";
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir + "/logs", ec);
  if (ec) return Status::IoError(dir + ": " + ec.message());
  if (auto k = link::CreateKeyFile(mission.key); !k.ok()) return k.status();
  const std::string commands = dir + "/commands.pb.txt";
  // Commands that leave the imagery as it is (the sonar's own range and tilt, the vehicle's own
  // publishing), so that the mosaics of the two runs can be compared pixel for pixel.
  if (Status s = WriteFileAtomic(commands, std::string("command { set_range { range_m: 40 } }\n"
                                                       "command { set_tilt { tilt_deg: 10 } }\n"));
      !s.ok()) {
    return s;
  }
  mission.link_stats = dir + "/logs/link.json";
  const std::string logs = dir + "/logs/";
  // The daemons start first and reconnect until the link is there: the simulator takes seconds
  // to build its seabed, which at this warp would be minutes of the link's mission time. The
  // link's clock (and with it the outage and the attack) starts once the vehicle is ready.
  auto subsea_port = FreePort(), topside_port = FreePort();
  if (!subsea_port.ok()) return subsea_port.status();
  if (!topside_port.ok()) return topside_port.status();
  if (Status s = WriteFileAtomic(dir + "/link.pb.txt", LinkConfig(o, faulted, mission.link_stats,
                                                                  *subsea_port, *topside_port));
      !s.ok()) {
    return s;
  }
  const double mission_s = o.frames / o.ping_rate_hz;
  auto start_topside = [&]() -> Result<ChildProcess> {
    const std::string n = std::to_string(mission.topside_stats.size() + 1);
    mission.topside_stats.push_back(logs + "topside" + n + ".json");
    return ChildProcess::Start(
        o.bin_dir + "/fls-topside",
        {"--link", "127.0.0.1:" + std::to_string(*topside_port), "--out", mission.out,
         "--commands-file", commands, "--exit-when-complete", "--max-runtime-s",
         Fmt(mission_s * 20 + 3600), "--warp", Fmt(o.warp), "--stats-json",
         mission.topside_stats.back(), "--stats-every", Fmt(kStatsEveryS), "--key-file",
         mission.key, "--serve", "0"},
        logs + "topside" + n + ".out", logs + "topside" + n + ".log");
  };
  auto start_subsea = [&]() -> Result<ChildProcess> {
    const std::string n = std::to_string(mission.subsea_stats.size() + 1);
    mission.subsea_stats.push_back(logs + "subsea" + n + ".json");
    mission.subsea_logs.push_back(logs + "subsea" + n + ".log");
    return ChildProcess::Start(o.bin_dir + "/fls-subsea",
                               {"--link",           "127.0.0.1:" + std::to_string(*subsea_port),
                                "--frames",         std::to_string(o.frames),
                                "--seed",           std::to_string(o.seed),
                                "--scenario",       "transect",
                                "--cell-m",         Fmt(o.cell_m),
                                "--ping-rate-hz",   Fmt(o.ping_rate_hz),
                                "--partial-every",  std::to_string(o.partial_every),
                                "--send-threshold", "0",
                                "--warp",           Fmt(o.warp),
                                "--stats-json",     mission.subsea_stats.back(),
                                "--stats-every",    Fmt(kStatsEveryS),
                                "--state-dir",      mission.subsea_state,
                                "--key-file",       mission.key},
                               logs + "subsea" + n + ".out", mission.subsea_logs.back());
  };
  auto topside = start_topside();
  if (!topside.ok()) return topside.status();
  auto url = demo::ReadConsole(logs + "topside1.out", *topside);
  if (!url.ok()) return url.status();
  auto subsea = start_subsea();
  if (!subsea.ok()) return subsea.status();
  if (Status s = WaitForLine(mission.subsea_logs.back(), "link: authenticated", *subsea,
                             std::chrono::seconds(60));
      !s.ok()) {
    return s;
  }
  const auto t0 = SteadyClock::now();
  auto link = ChildProcess::Start(o.bin_dir + "/fls-link-sim", {"--config", dir + "/link.pb.txt"},
                                  logs + "link.out", logs + "link.log");
  if (!link.ok()) return link.status();
  auto link_now = [&] {
    return std::chrono::duration<double>(SteadyClock::now() - t0).count() * o.warp;
  };

  // The timeline, in the link's mission time. Both runs get the console's command; only the
  // faulted one is killed: fls-subsea once the outage is over and a partial mosaic is in
  // transfer (its journal holds one not yet confirmed), fls-topside a while after.
  const double outage_end = o.outage_start_s + o.outage_s;
  const double command_at = outage_end - 5.0;
  double killed_at = 0;
  bool commanded = false, killed = false, restarted = false, topside_restarted = false;
  const auto deadline =
      t0 + milliseconds(static_cast<int64_t>(1000 * (mission_s * 20 + 600) / o.warp));
  std::optional<int> code;
  std::string failure;
  auto pending_partials = [&](size_t* messages) {
    size_t partials = 0;
    auto replay = link::QueueJournal::Replay(mission.subsea_state + "/outgoing.journal");
    if (!replay.ok()) return partials;
    *messages = replay->pending.size();
    for (const auto& p : replay->pending) {
      if (p.message.message_class == link::MessageClass::kPartialMosaic) ++partials;
    }
    return partials;
  };
  while (SteadyClock::now() < deadline) {
    const double now = link_now();
    if (!commanded && now >= command_at) {
      commanded = true;
      if (Status s = PostCommand(*url, R"({"kind": "set_range", "range_m": 40})"); !s.ok()) {
        failure = s.message();
        break;
      }
    }
    if (faulted && !killed && now >= outage_end + 5.0) {
      size_t messages = 0;
      const size_t partials = pending_partials(&messages);
      if (partials > 0 || now >= outage_end + 120.0) {
        killed = true;
        killed_at = now;
        subsea->Signal(SIGKILL);
        (void)subsea->WaitFor(milliseconds(5000));
        // What the killed vehicle left queued, read again now that it cannot write.
        mission.partials_pending_at_kill = pending_partials(&mission.messages_pending_at_kill);
      }
    }
    if (faulted && killed && !restarted && now >= killed_at + o.subsea_down_s) {
      restarted = true;
      subsea = start_subsea();
      if (!subsea.ok()) return subsea.status();
    }
    if (faulted && restarted && !topside_restarted && now >= killed_at + o.topside_after_s) {
      topside_restarted = true;
      topside->Signal(SIGKILL);
      (void)topside->WaitFor(milliseconds(5000));
      topside = start_topside();
      if (!topside.ok()) return topside.status();
    }
    if ((code = topside->Poll())) break;
    for (ChildProcess* p : {&link.value(), &subsea.value()}) {
      if (p == &subsea.value() && killed && !restarted) continue;  // Down on purpose.
      if (auto c = p->Poll()) failure = p->name() + " exited early with " + std::to_string(*c);
    }
    if (!failure.empty()) break;
    std::this_thread::sleep_for(milliseconds(20));
  }
  subsea->Stop(milliseconds(5000));
  link->Stop(milliseconds(5000));
  if (!code) topside->Stop(milliseconds(5000));
  mission.wall_s = std::chrono::duration<double>(SteadyClock::now() - t0).count();
  if (!failure.empty()) return Status::Unavailable(failure + " (see " + logs + ")");
  if (!code) return Status::Unavailable("the mission did not complete in time (see " + logs + ")");
  if (*code != 0) {
    return Status::Unavailable("fls-topside exited with " + std::to_string(*code) + " (see " +
                               logs + ")");
  }
  return mission;
}

// A copy of a received-ids file, opened (Open may cut a torn tail, so never the original).
Result<std::unique_ptr<link::ReceivedIds>> OpenReceived(const std::string& path,
                                                        const std::string& scratch) {
  std::error_code ec;
  fs::copy_file(path, scratch, fs::copy_options::overwrite_existing, ec);
  if (ec) return Status::IoError(path + ": " + ec.message());
  return link::ReceivedIds::Open(scratch, {.window = 1 << 20, .journal = {}});
}

struct Audit {
  uint64_t sent = 0, delivered = 0, expired = 0, pending = 0, lost = 0;
  // sent, delivered, expired, pending, lost
  std::map<std::string, std::array<uint64_t, 5>> by_class;
};

Status AuditDirection(const std::string& journal, const std::string& received,
                      const std::string& scratch, Audit* a) {
  auto replay = link::QueueJournal::Replay(journal);
  if (!replay.ok()) return replay.status();
  auto ids = OpenReceived(received, scratch);
  if (!ids.ok()) return ids.status();
  for (const auto& [id, h] : replay->history) {
    auto& c = a->by_class[std::string(link::MessageClassName(h.message_class))];
    ++a->sent;
    ++c[0];
    if ((*ids)->Check(0, id) != link::ReceivedIds::Verdict::kNew) {
      ++a->delivered;
      ++c[1];
    } else if (h.expired) {
      ++a->expired;
      ++c[2];
    } else if (!h.done) {
      // Still in the journal when the mission ended (the vehicle's last statuses): a restart
      // would send it. Not lost, and not delivered either.
      ++a->pending;
      ++c[3];
    } else {
      ++a->lost;  // Confirmed to the sender, yet the far end never took it.
      ++c[4];
    }
  }
  return Status::Ok();
}

// "command ID accepted" lines in the vehicle's logs, per id.
std::map<uint64_t, int> AcceptedCommands(const std::vector<std::string>& logs,
                                         uint64_t* forged_seen) {
  std::map<uint64_t, int> out;
  const std::regex accepted("command ([0-9]+) accepted");
  const std::regex any("command ([0-9]+)");
  for (const std::string& path : logs) {
    std::istringstream in(ReadTextOrEmpty(path));
    std::string line;
    while (std::getline(in, line)) {
      std::smatch m;
      if (std::regex_search(line, m, any) && std::stoull(m[1].str()) >= kForgedCommandIdBase) {
        ++*forged_seen;
      }
      if (std::regex_search(line, m, accepted)) ++out[std::stoull(m[1].str())];
    }
  }
  return out;
}

Result<bool> MosaicsIdentical(const std::string& a, const std::string& b, uint64_t* differing) {
  const cv::Mat x = cv::imread(a, cv::IMREAD_UNCHANGED);
  const cv::Mat y = cv::imread(b, cv::IMREAD_UNCHANGED);
  if (x.empty()) return Status::NotFound(a + ": no mosaic");
  if (y.empty()) return Status::NotFound(b + ": no mosaic");
  if (x.size() != y.size() || x.type() != y.type()) {
    *differing = static_cast<uint64_t>(std::max(x.total(), y.total()));
    return false;
  }
  cv::Mat diff;
  cv::compare(x.reshape(1), y.reshape(1), diff, cv::CMP_NE);
  *differing = static_cast<uint64_t>(cv::countNonZero(diff));
  return *differing == 0;
}

}  // namespace

Result<nlohmann::json> RunSoakBench(const SoakOptions& o) {
  const bool temporary = o.work_dir.empty();
  const std::string work =
      temporary ? (fs::temp_directory_path() / ("fls-soak-" + std::to_string(::getpid()))).string()
                : o.work_dir;
  const auto t0 = SteadyClock::now();
  std::printf(
      "soak: %d pings at %.1f Hz, warp %.0f, clean-5400 sealed; faults: %.0f %% bursty "
      "loss, a %.0f s outage at %.0f s, SIGKILL of fls-subsea after it with a partial mosaic "
      "in transfer (back %.0f s later), of fls-topside %.0f s after that, %d forged and %d "
      "replayed packets\n",
      o.frames, o.ping_rate_hz, o.warp, 100 * o.burst_loss, o.outage_s, o.outage_start_s,
      o.subsea_down_s, o.topside_after_s, o.forged, o.replayed);
  // The two missions run side by side: they share nothing but the machine.
  Result<Mission> reference = Status::Unavailable("not run");
  std::thread fault_free([&] { reference = RunMission(o, false, work + "/reference"); });
  auto faulted = RunMission(o, true, work + "/faulted");
  fault_free.join();
  if (!reference.ok()) return reference.status();
  if (!faulted.ok()) return faulted.status();
  const Mission& f = *faulted;

  // Messages, both ways.
  Audit audit;
  if (Status s = AuditDirection(f.subsea_state + "/outgoing.journal", f.out + "/state/received.ids",
                                work + "/up.ids", &audit);
      !s.ok()) {
    return s;
  }
  if (Status s = AuditDirection(f.out + "/state/outgoing.journal", f.subsea_state + "/received.ids",
                                work + "/down.ids", &audit);
      !s.ok()) {
    return s;
  }

  // The attack.
  const nlohmann::json link_stats = ReadJsonOrEmpty(f.link_stats);
  const uint64_t forged_sent = Num(link_stats, {"inject", "forged_sent"});
  const uint64_t replayed_sent = Num(link_stats, {"inject", "replayed_sent"});
  uint64_t refused_forged = 0, refused_replayed = 0, refused_other = 0;
  for (const auto& path : f.subsea_stats) {
    const nlohmann::json j = ReadJsonOrEmpty(path);
    refused_forged += Num(j, {"link", "security", "refused_plain"}) +
                      Num(j, {"link", "security", "refused_forged"});
    refused_replayed += Num(j, {"link", "security", "refused_replayed"});
    refused_other += Num(j, {"link", "security", "refused_malformed"});
  }
  for (const auto& path : f.topside_stats) {
    const nlohmann::json j = ReadJsonOrEmpty(path);
    refused_replayed += Num(j, {"link", "security", "refused_replayed"});
    refused_other += Num(j, {"link", "security", "refused_forged"}) +
                     Num(j, {"link", "security", "refused_plain"}) +
                     Num(j, {"link", "security", "refused_malformed"});
  }
  uint64_t forged_in_logs = 0;
  const std::map<uint64_t, int> accepted = AcceptedCommands(f.subsea_logs, &forged_in_logs);
  const uint64_t forged_accepted =
      forged_in_logs + (forged_sent > refused_forged ? forged_sent - refused_forged : 0);
  const uint64_t replayed_accepted =
      replayed_sent > refused_replayed ? replayed_sent - refused_replayed : 0;

  // The station, after its restart.
  const nlohmann::json t_final = ReadJsonOrEmpty(f.topside_stats.back());
  const nlohmann::json t_ref = ReadJsonOrEmpty(reference->topside_stats.back());
  const uint64_t duplicates = Num(t_final, {"partial_mosaics_duplicate"});
  bool executed_once = t_final.contains("commands") && t_final["commands"].is_array() &&
                       !t_final["commands"].empty();
  nlohmann::json commands = nlohmann::json::array();
  if (executed_once) {
    for (const auto& c : t_final["commands"]) {
      const uint64_t id = c.value("id", uint64_t{0});
      const int times = accepted.count(id) ? accepted.at(id) : 0;
      const std::string state = c.value("state", std::string());
      executed_once = executed_once && times == 1 && state == "executed";
      commands.push_back({{"id", id}, {"state", state}, {"accepted_by_vehicle", times}});
    }
  }
  uint64_t differing = 0;
  auto identical = MosaicsIdentical(reference->out + "/global_mosaic.png",
                                    f.out + "/global_mosaic.png", &differing);
  if (!identical.ok()) return identical.status();

  nlohmann::json by_class = nlohmann::json::object();
  for (const auto& [name, c] : audit.by_class) {
    by_class[name] = {{"sent", c[0]},
                      {"delivered", c[1]},
                      {"expired", c[2]},
                      {"pending_at_end", c[3]},
                      {"lost", c[4]}};
  }
  const double wall_s = std::chrono::duration<double>(SteadyClock::now() - t0).count();
  nlohmann::json out = {
      {"sent", audit.sent},
      {"delivered", audit.delivered},
      {"lost", audit.lost},
      {"duplicates", duplicates},
      {"expired", audit.expired},
      {"pending_at_end", audit.pending},
      {"forged_tried", forged_sent},
      {"forged_accepted", forged_accepted},
      {"replayed_tried", replayed_sent},
      {"replayed_accepted", replayed_accepted},
      {"subsea_restarts", f.subsea_stats.size() - 1},
      {"topside_restarts", f.topside_stats.size() - 1},
      {"mosaic_identical", *identical},
      {"commands_executed_once", executed_once},
      {"by_class", by_class},
      {"mosaic_pixels_differing", differing},
      {"partial_mosaics_received", Num(t_final, {"partial_mosaics_received"})},
      {"partial_mosaics_received_reference", Num(t_ref, {"partial_mosaics_received"})},
      {"partials_pending_at_subsea_kill", f.partials_pending_at_kill},
      {"messages_pending_at_subsea_kill", f.messages_pending_at_kill},
      {"refused",
       {{"forged_or_plain_at_vehicle", refused_forged},
        {"replayed", refused_replayed},
        {"other", refused_other}}},
      {"forged_ids_in_vehicle_logs", forged_in_logs},
      {"commands", commands},
      {"reference_wall_s", reference->wall_s},
      {"faulted_wall_s", f.wall_s},
      {"wall_s", wall_s},
      {"work_dir", temporary ? "" : work}};
  std::printf("  sent %" PRIu64 ", delivered %" PRIu64 ", expired %" PRIu64
              ", pending at the end %" PRIu64 ", lost %" PRIu64 ", duplicates %" PRIu64 "\n",
              audit.sent, audit.delivered, audit.expired, audit.pending, audit.lost, duplicates);
  std::printf("  forged %" PRIu64 " tried, %" PRIu64 " accepted; replayed %" PRIu64
              " tried, %" PRIu64 " accepted\n",
              forged_sent, forged_accepted, replayed_sent, replayed_accepted);
  std::printf(
      "  restarts: fls-subsea %zu (with %zu partial mosaics in transfer), fls-topside "
      "%zu\n",
      f.subsea_stats.size() - 1, f.partials_pending_at_kill, f.topside_stats.size() - 1);
  std::printf("  mosaic identical to the fault-free run: %s (%" PRIu64
              " values differ); commands executed once: %s\n",
              *identical ? "yes" : "NO", differing, executed_once ? "yes" : "NO");
  std::printf("  wall: %.1f s (fault-free %.1f s, faulted %.1f s)\n", wall_s, reference->wall_s,
              f.wall_s);
  if (temporary) {
    std::error_code ec;
    fs::remove_all(work, ec);
  }
  return out;
}

}  // namespace fls::bench
