#include "fls/topside/topside_app.h"

#include <csignal>
#include <filesystem>
#include <iostream>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <optional>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/files.h"
#include "fls/common/link_client.h"
#include "fls/common/log.h"
#include "fls/topside/console.h"
#include "fls/topside/console_access.h"
#include "fls/topside/console_server.h"
#include "fls/topside/fleet.h"
#include "fls/topside/station.h"

namespace fls::topside {

namespace asio = boost::asio;

namespace {

// One vehicle of the station: its Station, its link and its files. A station without a fleet
// has one, named "", whose files are directly in out_dir and state_dir.
struct Channel {
  std::string name;
  config::TopsideConfig config;
  std::unique_ptr<Station> station;
  std::unique_ptr<LinkClient> link;
  double last_export_s = -1e9;
  // The last export's outcome: a failed one (a full disk) is tried again every
  // export_interval_s, and one still failed at the end makes the station's exit non-zero.
  Status export_status;

  // "vehicle 'a': " in front of a fleet's log lines and errors; nothing for a lone vehicle.
  std::string Prefix() const { return name.empty() ? "" : "vehicle '" + name + "': "; }
  // `s` with the same prefix (a lone vehicle's as it is).
  Status Named(const Status& s) const {
    return name.empty() ? s : s.WithContext("vehicle '" + name + "'");
  }
};

// Opens a channel's files and link (not started): the state directory, the console's command
// log, then what was received before a restart (the global mosaic, detections, track and the
// commands' answers come back), then the link with its key.
Result<std::unique_ptr<Channel>> OpenChannel(VehicleSetup setup, asio::io_context& io,
                                             const Clock& clock) {
  auto channel = std::make_unique<Channel>();
  channel->name = std::move(setup.name);
  channel->config = std::move(setup.config);
  const config::TopsideConfig& c = channel->config;
  if (Status s = EnsureDirectory(c.out_dir()); !s.ok()) return channel->Named(s);
  auto created = Station::Create(c);
  if (!created.ok()) return channel->Named(created.status());
  channel->station = std::move(created).value();
  if (Status s = EnsureDirectory(c.state_dir()); !s.ok()) return channel->Named(s);
  if (Status s = channel->station->OpenCommandLog(c.state_dir() + "/console.commands"); !s.ok()) {
    return channel->Named(s);
  }
  if (Status s = channel->station->OpenLog(c.state_dir() + "/received.frames"); !s.ok()) {
    return channel->Named(s);
  }
  auto link_options = LinkClient::FromConfig(c.link(), c.state_dir(), link::Role::kVessel);
  if (!link_options.ok()) return channel->Named(link_options.status());
  channel->link = std::make_unique<LinkClient>(io, clock, std::move(link_options).value());
  return channel;
}

ConsoleLinkStatus LinkStatus(const LinkClient& link) {
  ConsoleLinkStatus l;
  l.connected = link.connected();
  l.bitrate_bps = link.modem_bitrate_bps();
  l.backlog_bytes = link.backlog_bytes();
  l.pending_messages = link.pending_messages();
  if (const link::Transport* t = link.transport(); t && t->sender()) {
    l.rtt_s = t->sender()->srtt_s();
  }
  return l;
}

nlohmann::json ChannelStats(const Channel& c, double now_s) {
  nlohmann::json stats = c.station->StatsJson();
  stats["mission_time_s"] = now_s;
  stats["link"] = LinkClientJson(*c.link);
  stats["mission_complete"] = c.station->Complete();
  return stats;
}

}  // namespace

Status TopsideApp::Run() {
  if (Status s = EnsureDirectory(config_.out_dir()); !s.ok()) return s;
  auto fleet = FleetFromConfig(config_);
  if (!fleet.ok()) return fleet.status();
  asio::io_context io;
  WarpedClock clock(config_.warp());
  std::vector<std::unique_ptr<Channel>> channels;
  for (VehicleSetup& setup : fleet.value()) {
    auto channel = OpenChannel(std::move(setup), io, clock);
    if (!channel.ok()) return channel.status();
    channels.push_back(std::move(channel).value());
  }
  const bool is_fleet = config_.vehicle_size() > 0;
  if (is_fleet) {
    spdlog::info("a station for {} vehicles", channels.size());
  }
  auto find = [&](const std::string& name) -> Channel& {
    for (auto& c : channels) {
      if (c->name == name) return *c;
    }
    return *channels.front();  // The console names only vehicles it was given.
  };

  Status result;
  bool stopping = false;
  auto export_now = [&](Channel& c) {
    Status s = c.station->Export(c.config.out_dir());
    if (!s.ok()) {
      spdlog::error("{}export: {} (tried again in {} s)", c.Prefix(), s.message(),
                    config_.export_interval_s());
    } else if (!c.export_status.ok()) {
      spdlog::info("{}export: written again after a failure", c.Prefix());
    }
    c.export_status = s;
    c.last_export_s = clock.Now().count();
  };
  auto send_all = [&](Channel& c, Station::Outbox& out) {
    for (auto& bytes : out) {
      if (Status s = c.link->Send(std::move(bytes)); !s.ok()) {
        spdlog::error("{}link: a message was not queued: {}", c.Prefix(), s.message());
      }
    }
    out.clear();
  };
  auto all_complete = [&] {
    for (const auto& c : channels) {
      if (!c->station->Complete()) return false;
    }
    return true;
  };
  asio::steady_timer tick_timer(io);
  asio::steady_timer push_timer(io);
  asio::signal_set signals(io, SIGINT, SIGTERM);

  // The operator console: each vehicle's state, tiles of its global mosaic, and commands
  // queued like the configured ones (sent at once).
  std::optional<ConsoleServer> console;
  uint16_t console_port = 0;  // Kept: the statistics at exit name it after the console closed.
  auto fleet_summary = [&] {
    nlohmann::json vehicles = nlohmann::json::array();
    const double now = clock.Now().count();
    for (const auto& c : channels) {
      const Station& st = *c->station;
      const auto heard = st.last_heard_s();
      vehicles.push_back({{"name", c->name},
                          {"connected", c->link->connected()},
                          {"heard_ago_s", heard ? nlohmann::json(now - *heard) : nlohmann::json()},
                          {"detection_count", st.detections().size()},
                          {"partials", st.counters().partial_mosaics_received},
                          {"mission_complete", st.Complete()}});
    }
    return vehicles;
  };
  if (config_.has_serve_port()) {
    ConsoleServer::Handlers handlers{
        [&](const std::string& name) {
          Channel& c = find(name);
          nlohmann::json state = ConsoleState(*c.station, MapFrameFor(*c.station),
                                              LinkStatus(*c.link), clock.Now().count());
          if (is_fleet) {
            state["vehicle_name"] = c.name;
            state["vehicles"] = fleet_summary();
          }
          return state;
        },
        [&](const std::string& name, const nlohmann::json& request) -> Result<uint64_t> {
          Channel& c = find(name);
          auto command = CommandFromConsole(request, MapFrameFor(*c.station));
          if (!command.ok()) return command.status();
          auto id = c.station->AddCommand(std::move(command).value());
          if (id.ok()) {
            spdlog::info("{}console: command {} queued: {}", c.Prefix(), *id, request.dump());
            Station::Outbox out;
            c.station->Tick(clock.Now().count(), &out);
            send_all(c, out);
          }
          return id;
        },
        [&](const std::string& name, TileKey key) {
          Channel& c = find(name);
          std::vector<unsigned char> png;
          cv::imencode(".png", RenderTile(c.station->mosaic(), MapFrameFor(*c.station), key), png);
          return png;
        },
        {}};
    if (is_fleet) {
      for (const auto& c : channels) handlers.vehicles.push_back(c->name);
    }
    // The console's secret lives with the station's state (a fleet's: the station's own
    // folder, not a vehicle's), so that a restart keeps the operator's login.
    const std::string state_dir =
        config_.state_dir().empty() ? config_.out_dir() + "/state" : config_.state_dir();
    if (Status s = EnsureDirectory(state_dir); !s.ok()) return s;
    auto secret = LoadOrCreateConsoleSecret(state_dir + "/console.secret");
    if (!secret.ok()) return secret.status();
    ConsoleServerOptions options;
    options.secret = *secret;
    options.max_http_connections = config_.console_max_http_connections();
    options.max_websockets = config_.console_max_websockets();
    console.emplace(io, std::move(handlers), std::move(options));
    if (Status s =
            console->Listen(config_.serve_address(), static_cast<uint16_t>(config_.serve_port()));
        !s.ok()) {
      return s;
    }
    console_port = console->port();
    // A wildcard address is reached on loopback from this machine.
    const std::string& bound = config_.serve_address();
    const std::string host = bound == "0.0.0.0"                     ? "127.0.0.1"
                             : bound == "::"                        ? "[::1]"
                             : bound.find(':') != std::string::npos ? "[" + bound + "]"
                                                                    : bound;
    const std::string base = "http://" + host + ":" + std::to_string(console->port());
    // The login line first: who waits for console_url= finds both.
    std::cout << "fls-topside: console_login_url=" << base << "/login?token=" << *secret << "\n"
              << "fls-topside: console_url=" << base << "/" << std::endl;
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

  // A lone vehicle's figures at the top level (as before fleets); a fleet's under "vehicles".
  auto make_stats = [&] {
    const double now = clock.Now().count();
    nlohmann::json stats;
    if (is_fleet) {
      stats["mission_time_s"] = now;
      stats["vehicles"] = nlohmann::json::object();
      for (const auto& c : channels) stats["vehicles"][c->name] = ChannelStats(*c, now);
      stats["mission_complete"] = all_complete();
    } else {
      stats = ChannelStats(*channels.front(), now);
    }
    if (console) {
      const ConsoleServerStats& cs = console->stats();
      stats["console"] = {{"port", console_port},
                          {"http_requests", cs.http_requests},
                          {"tiles_served", cs.tiles_served},
                          {"websocket_sessions", cs.websocket_sessions},
                          {"websocket_clients", console->websocket_clients()},
                          {"states_sent", cs.states_sent},
                          {"states_replaced", cs.states_replaced},
                          {"commands_accepted", cs.commands_accepted},
                          {"commands_refused", cs.commands_refused},
                          {"bad_requests", cs.bad_requests},
                          {"refused_unauthenticated", cs.refused_unauthenticated},
                          {"refused_foreign", cs.refused_foreign},
                          {"http_connections", console->http_connections()},
                          {"http_closed_idle", cs.http_closed_idle},
                          {"websockets_closed_idle", cs.websockets_closed_idle},
                          {"accept_errors", cs.accept_errors}};
    }
    return stats;
  };
  auto write_stats = [&] {
    if (config_.stats_json().empty()) return Status::Ok();
    Status s = WriteJsonFile(config_.stats_json(), make_stats());
    if (!s.ok()) spdlog::error("{}", s.message());
    return s;
  };

  auto stop = [&](const std::string& why) {
    if (stopping) return;
    stopping = true;
    spdlog::info("stopping: {}", why);
    for (auto& c : channels) export_now(*c);
    tick_timer.cancel();
    push_timer.cancel();
    signals.cancel();
    if (console) console->Stop();
    for (auto& c : channels) c->link->Stop();
    io.stop();
  };
  bool announced_complete = false;
  auto check_complete = [&] {
    if (!config_.exit_when_complete() || !all_complete()) return;
    if (console && config_.serve_after_complete()) {
      if (!announced_complete) {
        announced_complete = true;
        for (auto& c : channels) export_now(*c);
        spdlog::info("mission complete; the console stays up until SIGINT or SIGTERM");
        write_stats();
      }
      return;
    }
    stop("mission complete");
  };
  for (auto& channel : channels) {
    Channel& c = *channel;
    c.link->ReportPosition(config_.vessel_x_m(), config_.vessel_y_m(), 0.0);
    const std::string prefix = c.Prefix();
    Status started = c.link->Start(
        {[&](std::vector<uint8_t> payload) {
           Station::Outbox out;
           const uint64_t before = c.station->counters().partial_mosaics_received;
           if (!c.station->HandleMessage(payload, clock.Now().count(), &out).ok()) {
             c.link->RefuseDelivery();  // Not stored: the vehicle sends it again.
           }
           send_all(c, out);
           if (c.station->counters().partial_mosaics_received != before &&
               clock.Now().count() - c.last_export_s >= config_.export_interval_s()) {
             export_now(c);
           }
           check_complete();
         },
         [prefix](const std::string& what) { spdlog::warn("{}link: bad frame: {}", prefix, what); },
         nullptr,
         [prefix](const std::string& why) { spdlog::warn("{}link down: {}", prefix, why); }});
    if (!started.ok()) {
      return c.Named(started);
    }
  }

  // What is missing when max_runtime_s runs out, per vehicle.
  auto missing = [&](const Channel& c) {
    const Station& station = *c.station;
    const auto& st = station.last_status();
    return c.Prefix() + std::to_string(station.counters().partial_mosaics_received) + " of " +
           (st ? std::to_string(st->partial_mosaics_sent()) : std::string("?")) +
           " partial mosaics in, " +
           std::to_string(station.commands().commands().size() - station.commands().acked()) +
           " commands unanswered" + (st ? "" : ", vehicle never reported");
  };
  double last_stats_s = 0.0;
  std::function<void()> tick = [&] {
    tick_timer.expires_after(clock.ToWall(Seconds(1.0)));
    tick_timer.async_wait([&](boost::system::error_code ec) {
      if (ec) return;
      for (auto& c : channels) {
        Station::Outbox out;
        c->station->Tick(clock.Now().count(), &out);
        send_all(*c, out);
        if (!c->export_status.ok() &&
            clock.Now().count() - c->last_export_s >= config_.export_interval_s()) {
          export_now(*c);
        }
      }
      check_complete();
      // A crash (kill -9) leaves the last of these: what a soak reads of a killed station.
      if (config_.stats_every_s() > 0 &&
          clock.Now().count() - last_stats_s >= config_.stats_every_s()) {
        last_stats_s = clock.Now().count();
        write_stats();
      }
      if (!stopping && config_.max_runtime_s() > 0 &&
          clock.Now().count() >= config_.max_runtime_s()) {
        std::string what;
        for (const auto& c : channels) {
          if (c->station->Complete()) continue;
          what += (what.empty() ? "" : "; ") + missing(*c);
        }
        result = Status::Unavailable("mission not complete after " +
                                     std::to_string(config_.max_runtime_s()) + " s: " + what);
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

  for (const auto& c : channels) {
    if (!c->export_status.ok() && result.ok()) {
      result = c->Named(c->export_status.WithContext("the last export failed"));
    }
  }
  if (Status s = write_stats(); !s.ok() && result.ok()) result = s;
  return result;
}

}  // namespace fls::topside
