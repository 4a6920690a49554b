#include "fls/topside/topside_app.h"

#include <csignal>
#include <filesystem>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/files.h"
#include "fls/common/link_client.h"
#include "fls/common/log.h"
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
  // What was received before a restart: the global mosaic, detections and track come back.
  if (Status s = station.OpenLog(state_dir + "/received.frames"); !s.ok()) return s;

  asio::io_context io;
  WarpedClock clock(config_.warp());
  LinkClient link(io, clock, LinkClient::FromConfig(config_.link(), state_dir));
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
  asio::signal_set signals(io, SIGINT, SIGTERM);
  auto stop = [&](const std::string& why) {
    if (stopping) return;
    stopping = true;
    spdlog::info("stopping: {}", why);
    export_now();
    tick_timer.cancel();
    signals.cancel();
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
  auto check_complete = [&] {
    if (config_.exit_when_complete() && station.Complete()) stop("mission complete");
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

  std::function<void()> tick = [&] {
    tick_timer.expires_after(clock.ToWall(Seconds(1.0)));
    tick_timer.async_wait([&](boost::system::error_code ec) {
      if (ec) return;
      Station::Outbox out;
      station.Tick(clock.Now().count(), &out);
      send_all(out);
      check_complete();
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
    nlohmann::json stats = station.StatsJson();
    stats["mission_time_s"] = clock.Now().count();
    stats["link"] = LinkClientJson(link);
    if (Status s = WriteJsonFile(config_.stats_json(), stats); !s.ok() && result.ok()) result = s;
  }
  return result;
}

}  // namespace fls::topside
