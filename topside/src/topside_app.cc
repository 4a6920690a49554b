#include "fls/topside/topside_app.h"

#include <csignal>
#include <filesystem>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <optional>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/files.h"
#include "fls/common/link_client.h"
#include "fls/common/log.h"
#include "fls/topside/console.h"
#include "fls/topside/console_server.h"
#include "fls/topside/station.h"

namespace fls::topside {

namespace asio = boost::asio;

Status TopsideApp::Run() {
  if (Status s = EnsureDirectory(config_.out_dir()); !s.ok()) return s;
  auto created = Station::Create(config_);
  if (!created.ok()) return created.status();
  Station& station = *created.value();
  const std::string state_dir =
      config_.state_dir().empty() ? config_.out_dir() + "/state" : config_.state_dir();
  if (Status s = EnsureDirectory(state_dir); !s.ok()) return s;
  // The operator's console commands, then what was received before a restart: the global
  // mosaic, detections, track and the commands' answers come back.
  if (Status s = station.OpenCommandLog(state_dir + "/console.commands"); !s.ok()) return s;
  if (Status s = station.OpenLog(state_dir + "/received.frames"); !s.ok()) return s;

  auto link_options = LinkClient::FromConfig(config_.link(), state_dir, link::Role::kVessel);
  if (!link_options.ok()) return link_options.status();
  asio::io_context io;
  WarpedClock clock(config_.warp());
  LinkClient link(io, clock, std::move(link_options).value());
  Status result;
  bool stopping = false;
  double last_export_s = -1e9;
  auto export_now = [&] {
    if (Status s = station.Export(config_.out_dir()); !s.ok()) {
      spdlog::error("export: {}", s.message());
    }
    last_export_s = clock.Now().count();
  };
  asio::steady_timer tick_timer(io);
  asio::steady_timer push_timer(io);
  asio::signal_set signals(io, SIGINT, SIGTERM);

  // The operator console: state from the station and the link, tiles of the global mosaic, and
  // commands queued like the configured ones (sent on the next tick).
  std::optional<ConsoleServer> console;
  auto link_status = [&] {
    ConsoleLinkStatus l;
    l.connected = link.connected();
    l.bitrate_bps = link.modem_bitrate_bps();
    l.backlog_bytes = link.backlog_bytes();
    l.pending_messages = link.pending_messages();
    if (const link::Transport* t = link.transport(); t && t->sender()) {
      l.rtt_s = t->sender()->srtt_s();
    }
    return l;
  };
  if (config_.has_serve_port()) {
    console.emplace(io,
                    ConsoleServer::Handlers{
                        [&] {
                          return ConsoleState(station, MapFrameFor(station), link_status(),
                                              clock.Now().count());
                        },
                        [&](const nlohmann::json& request) -> Result<uint64_t> {
                          auto command = CommandFromConsole(request, MapFrameFor(station));
                          if (!command.ok()) return command.status();
                          auto id = station.AddCommand(std::move(command).value());
                          if (id.ok()) {
                            spdlog::info("console: command {} queued: {}", *id, request.dump());
                            Station::Outbox out;
                            station.Tick(clock.Now().count(), &out);
                            for (auto& bytes : out) {
                              if (Status s = link.Send(std::move(bytes)); !s.ok()) {
                                spdlog::error("link: a message was not queued: {}", s.message());
                              }
                            }
                          }
                          return id;
                        },
                        [&](TileKey key) {
                          std::vector<unsigned char> png;
                          cv::imencode(
                              ".png", RenderTile(station.mosaic(), MapFrameFor(station), key), png);
                          return png;
                        }});
    if (Status s =
            console->Listen(config_.serve_address(), static_cast<uint16_t>(config_.serve_port()));
        !s.ok()) {
      return s;
    }
    const std::string host =
        config_.serve_address() == "0.0.0.0" ? "127.0.0.1" : config_.serve_address();
    std::cout << "fls-topside: console_url=http://" << host << ":" << console->port() << "/"
              << std::endl;
    spdlog::info("operator console on http://{}:{}/", config_.serve_address(), console->port());
  }
  std::function<void()> push = [&] {
    push_timer.expires_after(
        std::chrono::milliseconds(static_cast<int64_t>(config_.console_push_interval_s() * 1000)));
    push_timer.async_wait([&](boost::system::error_code ec) {
      if (ec || !console) return;
      console->Broadcast();
      push();
    });
  };
  if (console) push();

  auto stop = [&](const std::string& why) {
    if (stopping) return;
    stopping = true;
    spdlog::info("stopping: {}", why);
    export_now();
    tick_timer.cancel();
    push_timer.cancel();
    signals.cancel();
    if (console) console->Stop();
    link.Stop();
    io.stop();
  };
  auto send_all = [&](Station::Outbox& out) {
    for (auto& bytes : out) {
      if (Status s = link.Send(std::move(bytes)); !s.ok()) {
        spdlog::error("link: a message was not queued: {}", s.message());
      }
    }
    out.clear();
  };
  bool announced_complete = false;
  auto check_complete = [&] {
    if (!config_.exit_when_complete() || !station.Complete()) return;
    if (console && config_.serve_after_complete()) {
      if (!announced_complete) {
        announced_complete = true;
        export_now();
        spdlog::info("mission complete; the console stays up until SIGINT or SIGTERM");
        if (!config_.stats_json().empty()) {
          nlohmann::json stats = station.StatsJson();
          stats["mission_time_s"] = clock.Now().count();
          stats["link"] = LinkClientJson(link);
          stats["mission_complete"] = true;
          if (Status s = WriteJsonFile(config_.stats_json(), stats); !s.ok()) {
            spdlog::error("{}", s.message());
          }
        }
      }
      return;
    }
    stop("mission complete");
  };
  link.ReportPosition(config_.vessel_x_m(), config_.vessel_y_m(), 0.0);
  Status started =
      link.Start({[&](std::vector<uint8_t> payload) {
                    Station::Outbox out;
                    const uint64_t before = station.counters().partial_mosaics_received;
                    station.HandleMessage(payload, clock.Now().count(), &out);
                    send_all(out);
                    if (station.counters().partial_mosaics_received != before &&
                        clock.Now().count() - last_export_s >= config_.export_interval_s()) {
                      export_now();
                    }
                    check_complete();
                  },
                  [](const std::string& what) { spdlog::warn("link: bad frame: {}", what); },
                  nullptr, [](const std::string& why) { spdlog::warn("link down: {}", why); }});
  if (!started.ok()) return started;

  auto make_stats = [&] {
    nlohmann::json stats = station.StatsJson();
    stats["mission_time_s"] = clock.Now().count();
    stats["link"] = LinkClientJson(link);
    stats["mission_complete"] = station.Complete();
    if (console) {
      const ConsoleServerStats& cs = console->stats();
      stats["console"] = {{"port", console->port()},
                          {"http_requests", cs.http_requests},
                          {"tiles_served", cs.tiles_served},
                          {"websocket_sessions", cs.websocket_sessions},
                          {"states_sent", cs.states_sent},
                          {"states_replaced", cs.states_replaced},
                          {"commands_accepted", cs.commands_accepted},
                          {"commands_refused", cs.commands_refused},
                          {"bad_requests", cs.bad_requests}};
    }
    return stats;
  };
  double last_stats_s = 0.0;
  std::function<void()> tick = [&] {
    tick_timer.expires_after(clock.ToWall(Seconds(1.0)));
    tick_timer.async_wait([&](boost::system::error_code ec) {
      if (ec) return;
      Station::Outbox out;
      station.Tick(clock.Now().count(), &out);
      send_all(out);
      check_complete();
      // A crash (kill -9) leaves the last of these: what a soak reads of a killed station.
      if (config_.stats_every_s() > 0 && !config_.stats_json().empty() &&
          clock.Now().count() - last_stats_s >= config_.stats_every_s()) {
        last_stats_s = clock.Now().count();
        if (Status s = WriteJsonFile(config_.stats_json(), make_stats()); !s.ok()) {
          spdlog::error("{}", s.message());
        }
      }
      if (!stopping && config_.max_runtime_s() > 0 &&
          clock.Now().count() >= config_.max_runtime_s()) {
        const auto& st = station.last_status();
        result = Status::Unavailable(
            "mission not complete after " + std::to_string(config_.max_runtime_s()) +
            " s: " + std::to_string(station.counters().partial_mosaics_received) + " of " +
            (st ? std::to_string(st->partial_mosaics_sent()) : std::string("?")) +
            " partial mosaics in, " +
            std::to_string(station.commands().commands().size() - station.commands().acked()) +
            " commands unanswered" + (st ? "" : ", vehicle never reported"));
        stop("max_runtime_s reached");
      }
      if (!stopping) tick();
    });
  };
  tick();
  signals.async_wait([&](boost::system::error_code ec, int signo) {
    if (!ec) stop("signal " + std::to_string(signo));
  });
  io.run();

  if (!config_.stats_json().empty()) {
    if (Status s = WriteJsonFile(config_.stats_json(), make_stats()); !s.ok() && result.ok()) {
      result = s;
    }
  }
  return result;
}

}  // namespace fls::topside
