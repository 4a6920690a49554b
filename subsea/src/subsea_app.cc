#include "fls/subsea/subsea_app.h"

#include <csignal>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/files.h"
#include "fls/common/link_client.h"
#include "fls/common/log.h"
#include "fls/subsea/vehicle.h"

namespace fls::subsea {

namespace asio = boost::asio;

Status SubseaApp::Run() {
  auto created = Vehicle::Create(config_);
  if (!created.ok()) return created.status();
  Vehicle& vehicle = *created.value();

  auto link_options =
      LinkClient::FromConfig(config_.link(), config_.state_dir(), link::Role::kVehicle);
  if (!link_options.ok()) return link_options.status();
  asio::io_context io;
  WarpedClock clock(config_.warp());
  LinkClient link(io, clock, std::move(link_options).value());
  uint64_t send_errors = 0;
  auto send = [&](std::vector<uint8_t> bytes) {
    if (Status s = link.Send(std::move(bytes)); !s.ok()) {
      ++send_errors;
      spdlog::error("link: a message was not queued: {}", s.message());
    }
  };
  auto send_all = [&](Vehicle::Outbox& out) {
    for (auto& bytes : out) send(std::move(bytes));
    out.clear();
  };
  auto send_status = [&] {
    const Eigen::Vector2d xy = vehicle.position();
    link.ReportPosition(xy.x(), xy.y(), 0.0);
    send(vehicle.MakeStatus(clock.Now().count(), link.backlog_bytes(),
                            static_cast<uint32_t>(link.pending_messages())));
  };
  if (config_.state_dir().empty()) {
    spdlog::info("link: no state_dir: the outgoing queue is in memory only (a restart loses it)");
  }
  Status started = link.Start(
      {[&](std::vector<uint8_t> payload) {
         Vehicle::Outbox out;
         vehicle.HandleMessage(payload, clock.Now().count(), &out);
         send_all(out);
       },
       [](const std::string& what) { spdlog::warn("link: bad frame: {}", what); },
       [&] { send_status(); }, [](const std::string& why) { spdlog::warn("link down: {}", why); }});
  if (!started.ok()) return started;

  // Pings on a fixed schedule in mission time: ping k at k / rate.
  asio::steady_timer ping_timer(io);
  uint64_t pings_scheduled = 0;
  std::function<void()> schedule_ping = [&] {
    const Seconds due(static_cast<double>(pings_scheduled) * vehicle.ping_interval_s());
    ping_timer.expires_after(clock.ToWall(due - clock.Now()));
    ping_timer.async_wait([&](boost::system::error_code ec) {
      if (ec) return;
      Vehicle::Outbox out;
      // The link budget models the acoustic link's queue; a longer queue in the client itself
      // (the link-sim not taking frames) replaces it.
      const double now_s = clock.Now().count();
      if (static_cast<double>(link.backlog_bytes()) > vehicle.link_backlog_bytes(now_s)) {
        vehicle.SetLinkBacklog(now_s, link.backlog_bytes());
      }
      const uint64_t partials_before = vehicle.counters().partial_mosaics_sent;
      const bool pinged = vehicle.Ping(clock.Now().count(), &out);
      send_all(out);
      if (vehicle.counters().partial_mosaics_sent != partials_before ||
          vehicle.mission_complete()) {
        send_status();
      }
      ++pings_scheduled;
      if (pinged && !vehicle.mission_complete()) schedule_ping();
    });
  };
  schedule_ping();

  asio::steady_timer status_timer(io);
  std::function<void()> schedule_status = [&] {
    status_timer.expires_after(clock.ToWall(Seconds(config_.status_interval_s())));
    status_timer.async_wait([&](boost::system::error_code ec) {
      if (ec) return;
      send_status();
      schedule_status();
    });
  };
  schedule_status();

  auto make_stats = [&] {
    const VehicleCounters& c = vehicle.counters();
    return nlohmann::json({{"vehicle_id", config_.vehicle_id()},
                           {"link", LinkClientJson(link)},
                           {"link_send_errors", send_errors},
                           {"frames_processed", c.frames_processed},
                           {"partial_mosaics_sent", c.partial_mosaics_sent},
                           {"partial_bytes_sent", c.partial_bytes_sent},
                           {"partials_adapted", c.partials_adapted},
                           {"partials_over_budget", c.partials_over_budget},
                           {"messages_sent", c.messages_sent},
                           {"commands_received", c.commands_received},
                           {"commands_duplicate", c.commands_duplicate},
                           {"commands_accepted", c.commands_accepted},
                           {"commands_rejected", c.commands_rejected},
                           {"commands_executed", c.commands_executed},
                           {"messages_bad", c.messages_bad},
                           {"messages_ignored", c.messages_ignored},
                           {"nav_repaired", c.nav_repaired},
                           {"partial_summaries_sent", c.partial_summaries_sent},
                           {"objects_detected", c.objects_detected},
                           {"detections_sent", c.detections_sent},
                           {"mission_complete", vehicle.mission_complete()},
                           {"mission_time_s", clock.Now().count()},
                           {"mosaic_cell_m", vehicle.mosaic().cell_m()}});
  };
  // With stats_every_s, --stats-json is also written as the mission goes, so a vehicle killed
  // with SIGKILL leaves figures behind.
  asio::steady_timer stats_timer(io);
  std::function<void()> schedule_stats = [&] {
    if (config_.stats_every_s() <= 0 || config_.stats_json().empty()) return;
    stats_timer.expires_after(clock.ToWall(Seconds(config_.stats_every_s())));
    stats_timer.async_wait([&](boost::system::error_code ec) {
      if (ec) return;
      if (Status s = WriteJsonFile(config_.stats_json(), make_stats()); !s.ok()) {
        spdlog::error("{}", s.message());
      }
      schedule_stats();
    });
  };
  schedule_stats();

  asio::signal_set signals(io, SIGINT, SIGTERM);
  signals.async_wait([&](boost::system::error_code ec, int signo) {
    if (ec) return;
    spdlog::info("signal {}: stopping after {} pings", signo, vehicle.counters().frames_processed);
    ping_timer.cancel();
    status_timer.cancel();
    stats_timer.cancel();
    link.Stop();
    io.stop();
  });
  io.run();

  if (!config_.truth_json().empty() && vehicle.simulator()) {
    if (Status s = WriteJsonFile(config_.truth_json(), vehicle.simulator()->TruthJson()); !s.ok()) {
      return s;
    }
  }
  if (config_.stats_json().empty()) return Status::Ok();
  return WriteJsonFile(config_.stats_json(), make_stats());
}

}  // namespace fls::subsea
