#include "fls/link_sim/link_sim_app.h"

#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <functional>
#include <iostream>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/files.h"
#include "fls/common/log.h"
#include "fls/link_sim/relay.h"

namespace fls::link_sim {

std::string LiveStatsLine(const nlohmann::json& stats) {
  const double t = stats.value("mission_time_s", 0.0);
  auto direction = [&](const char* key, const char* name) {
    const nlohmann::json& d = stats.at(key);
    char buf[200];
    const double kb = static_cast<double>(d.value("bytes_delivered", uint64_t{0})) / 1000.0;
    double on_air = t > 0 ? d.value("busy_s", 0.0) / t : 0.0;
    std::string tail;
    if (d.contains("medium")) {
      const nlohmann::json& m = d["medium"];
      on_air = m.value("utilisation", 0.0);
      char more[96];
      std::snprintf(more, sizeof(more), ", lost %llu pkts, p95 %.1f s",
                    static_cast<unsigned long long>(m.value("packets_lost", uint64_t{0}) +
                                                    m.value("packets_lost_outage", uint64_t{0})),
                    m.value("latency_p95_s", 0.0));
      tail = more;
    }
    std::snprintf(buf, sizeof(buf), "%s %llu frames %.1f kB, on air %.0f %%, dropped %llu%s", name,
                  static_cast<unsigned long long>(d.value("frames_delivered", uint64_t{0})), kb,
                  100.0 * on_air,
                  static_cast<unsigned long long>(d.value("frames_dropped", uint64_t{0})),
                  tail.c_str());
    return std::string(buf);
  };
  char head[48];
  std::snprintf(head, sizeof(head), "t %.1f s | ", t);
  return head + direction("subsea_to_topside", "up:") + " | " +
         direction("topside_to_subsea", "down:");
}

Status LinkSimApp::Run() {
  boost::asio::io_context io;
  WarpedClock clock(config_.warp());
  Relay relay(io, clock, config_);
  if (Status s = relay.Start(); !s.ok()) return s;
  std::cout << "fls-link-sim: listening subsea_port=" << relay.subsea_port()
            << " topside_port=" << relay.topside_port() << std::endl;
  if (config_.modem().empty()) {
    spdlog::info("channel: {} bps each way, one-way delay {:.3f} s, warp {}", config_.bitrate_bps(),
                 OneWayDelay(config_).count(), config_.warp());
  } else {
    const nlohmann::json m = relay.StatsJson()["modem"];
    spdlog::info("modem {}: {} bps, {} B packets, {}, {} m, seed {}, warp {}", config_.modem(),
                 relay.StatsJson()["bitrate_bps"].get<double>(), m["packet_bytes"].get<size_t>(),
                 m["full_duplex"].get<bool>() ? "full duplex" : "half duplex",
                 m["distance_m"].get<double>(), config_.seed(), config_.warp());
  }

  // Live statistics on a terminal.
  const double every_s = config_.live_stats_interval_s();
  const bool tty = ::isatty(STDERR_FILENO) == 1;
  const bool live = every_s > 0 && (tty || config_.live_stats_lines());
  boost::asio::steady_timer live_timer(io);
  std::function<void()> schedule_live = [&] {
    live_timer.expires_after(std::chrono::milliseconds(static_cast<int64_t>(every_s * 1000)));
    live_timer.async_wait([&](boost::system::error_code ec) {
      if (ec) return;
      const std::string line = LiveStatsLine(relay.StatsJson());
      if (config_.live_stats_lines() || !tty) {
        std::cerr << line << "\n";
      } else {
        std::cerr << "\r\x1b[K" << line << std::flush;
      }
      schedule_live();
    });
  };
  if (live) schedule_live();

  boost::asio::signal_set signals(io, SIGINT, SIGTERM);
  signals.async_wait([&](boost::system::error_code ec, int signo) {
    if (ec) return;
    spdlog::info("signal {}: stopping", signo);
    relay.Stop();
    live_timer.cancel();
    if (live && tty && !config_.live_stats_lines()) std::cerr << "\n";
    io.stop();
  });
  io.run();

  const nlohmann::json stats = relay.StatsJson();
  spdlog::info("subsea->topside {} frames {} bytes, topside->subsea {} frames {} bytes",
               stats["subsea_to_topside"]["frames_delivered"].get<uint64_t>(),
               stats["subsea_to_topside"]["bytes_delivered"].get<uint64_t>(),
               stats["topside_to_subsea"]["frames_delivered"].get<uint64_t>(),
               stats["topside_to_subsea"]["bytes_delivered"].get<uint64_t>());
  if (!config_.stats_json().empty()) return WriteJsonFile(config_.stats_json(), stats);
  return Status::Ok();
}

}  // namespace fls::link_sim
