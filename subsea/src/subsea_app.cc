#include "fls/subsea/subsea_app.h"

#include <csignal>
#include <deque>
#include <span>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/files.h"
#include "fls/common/link_client.h"
#include "fls/common/log.h"
#include "fls/subsea/resumable_vehicle.h"
#include "fls/subsea/vehicle.h"

namespace fls::subsea {

namespace asio = boost::asio;

namespace {

// The mosaic's memory budget at work (tile_mosaic.h): writes_paused says a full disk (or a file
// size limit) keeps tiles in memory beyond the budget.
nlohmann::json SpillJson(const TileMosaic& m) {
  const TileMosaic::SpillStats s = m.spill_stats();
  return {{"enabled", m.spill_enabled()},    {"memory_bytes", m.memory_bytes()},
          {"tiles", m.tile_count()},         {"spilled_tiles", s.spilled_tiles},
          {"lost_tiles", s.lost_tiles},      {"tile_writes", s.tile_writes},
          {"tile_reloads", s.tile_reloads},  {"write_failures", s.write_failures},
          {"writes_paused", s.writes_paused}};
}

// What the vehicle's link could not deliver, told to the station in every status so that it
// does not wait for it (wire.VehicleStatus).
struct GivenUp {
  static constexpr size_t kMaxIds = 256;  // The latest ids; older ones were told many times.
  std::deque<uint64_t> partial_ids;
  uint64_t partials = 0;

  // A partial mosaic's envelope the link gave up (or never took): its id is told.
  void Note(std::span<const uint8_t> envelope, const std::string& why) {
    wire::Envelope e;
    wire::PartialMosaic p;
    if (!e.ParseFromArray(envelope.data(), static_cast<int>(envelope.size())) ||
        e.kind() != wire::KIND_PARTIAL_MOSAIC || !p.ParseFromString(e.payload())) {
      return;
    }
    ++partials;
    partial_ids.push_back(p.id());
    if (partial_ids.size() > kMaxIds) partial_ids.pop_front();
    spdlog::warn("partial mosaic {} given up ({}): the station is told it is lost", p.id(), why);
  }
};

// Adds what the link could not deliver to a VehicleStatus envelope made by the vehicle. It is
// added here, after the mission log recorded the status, because a restart's replay could not
// make it again (statuses are never sent again from the log, so the digests do not matter).
void AddLinkReport(const GivenUp& given_up, const LinkClient& link, std::vector<uint8_t>* bytes) {
  wire::Envelope e;
  wire::VehicleStatus st;
  if (!e.ParseFromArray(bytes->data(), static_cast<int>(bytes->size())) ||
      e.kind() != wire::KIND_VEHICLE_STATUS || !st.ParseFromString(e.payload())) {
    return;
  }
  for (uint64_t id : given_up.partial_ids) st.add_partials_given_up(id);
  st.set_partial_mosaics_given_up(given_up.partials);
  st.set_link_problem(link.link_problem());
  st.set_link_hellos_refused(link.hellos_refused());
  st.set_messages_undeliverable(link.messages_undeliverable());
  e.set_payload(st.SerializeAsString());
  const std::string out = e.SerializeAsString();
  bytes->assign(out.begin(), out.end());
}

}  // namespace

Status SubseaApp::Run() {
  // What the link's journal holds, read before the link opens it: a resumed mission does not
  // send again what is in it (resumable_vehicle.h).
  std::vector<std::vector<uint8_t>> link_pending;
  if (!config_.state_dir().empty()) {
    auto pending = LinkJournalPending(config_.state_dir());
    if (!pending.ok()) return pending.status();
    link_pending = std::move(pending).value();
  }
  auto opened = ResumableVehicle::Open(config_, link_pending);
  if (!opened.ok()) return opened.status();
  ResumableVehicle& resumable = *opened.value();
  const Vehicle& vehicle = resumable.vehicle();
  const ResumeReport& resumed = resumable.resume_report();
  if (!resumed.note.empty()) spdlog::warn("{}", resumed.note);
  if (!resumed.snapshot_note.empty()) spdlog::warn("{}", resumed.snapshot_note);
  if (resumed.from_snapshot) {
    spdlog::info("mission restored from {}/mission.snapshot in {:.2f} s: {} pings, the first {} "
                 "steps of the mission log",
                 config_.state_dir(), resumed.snapshot_wall_s, resumable.pings() - resumed.pings,
                 resumed.snapshot_steps);
  }
  if (resumed.steps > 0 || resumed.from_snapshot) {
    spdlog::info(
        "mission resumed from {}/mission.log: {} steps and {} pings replayed in {:.1f} s; "
        "mission time {:.1f} s, next ping {}; {} message(s) of the last step to send, {} held "
        "back",
        config_.state_dir(), resumed.steps, resumed.pings, resumed.wall_s, resumed.mission_time_s,
        resumable.pings(), resumed.unsent, resumed.held_back);
  }

  auto link_options =
      LinkClient::FromConfig(config_.link(), config_.state_dir(), link::Role::kVehicle);
  if (!link_options.ok()) return link_options.status();
  asio::io_context io;
  WarpedClock clock(config_.warp());
  LinkClient link(io, clock, std::move(link_options).value());
  uint64_t send_errors = 0;
  GivenUp given_up;
  // Mission time continues across a restart from where the mission log ended; the process's
  // clock (the link's) starts at 0.
  const double resumed_at_s = resumable.mission_time_s();
  auto mission_now = [&] { return Seconds(resumed_at_s) + clock.Now(); };
  auto send = [&](std::vector<uint8_t> bytes) {
    const std::vector<uint8_t> copy = bytes;
    if (Status s = link.Send(std::move(bytes)); !s.ok()) {
      ++send_errors;
      spdlog::error("link: a message was not queued: {}", s.message());
      given_up.Note(copy, "the link did not take it: " + s.message());
    }
  };
  auto send_all = [&](Vehicle::Outbox& out) {
    for (auto& bytes : out) send(std::move(bytes));
    out.clear();
  };
  // The mission log could not record a step: stop, since a restart could not tell what was sent.
  Status failed;
  auto fail = [&](const Status& s) {
    if (failed.ok()) spdlog::error("{}: stopping", s.message());
    if (failed.ok()) failed = s;
    io.stop();
  };
  // A step's messages to the link, then the log says they are there.
  auto hand = [&](Vehicle::Outbox& out) {
    send_all(out);
    if (Status s = resumable.Handed(); !s.ok()) fail(s);
  };
  auto send_status = [&] {
    const Eigen::Vector2d xy = vehicle.position();
    link.ReportPosition(xy.x(), xy.y(), 0.0);
    Vehicle::Outbox out;
    if (Status s = resumable.MakeStatus(mission_now().count(), link.backlog_bytes(),
                                        static_cast<uint32_t>(link.pending_messages()), &out);
        !s.ok()) {
      return fail(s);
    }
    for (auto& bytes : out) AddLinkReport(given_up, link, &bytes);
    send_all(out);
  };
  if (config_.state_dir().empty()) {
    spdlog::info(
        "no state_dir: the link's outgoing queue is in memory only and a restart begins the "
        "mission again");
  }
  Status started = link.Start(
      {[&](std::vector<uint8_t> payload) {
         Vehicle::Outbox out;
         if (Status s = resumable.HandleMessage(payload, mission_now().count(), &out); !s.ok()) {
           return fail(s);
         }
         hand(out);
       },
       [](const std::string& what) { spdlog::warn("link: bad frame: {}", what); },
       [&] { send_status(); }, [](const std::string& why) { spdlog::warn("link down: {}", why); },
       [&](const link::TransportEvent& e) {
         if (e.kind != link::TransportEvent::Kind::kExpired) return;
         const uint64_t before = given_up.partials;
         given_up.Note(e.message, "unconfirmed after " + std::to_string(e.age_s) + " s");
         // Told at once, not at the next periodic status.
         if (given_up.partials != before) send_status();
       }});
  if (!started.ok()) return started;
  // A restart after the last step was recorded and before all of it was with the link.
  Vehicle::Outbox unsent = resumable.TakeUnsent();
  hand(unsent);

  // Pings on a fixed schedule in mission time: ping k at k / rate, and stamped so.
  asio::steady_timer ping_timer(io);
  std::function<void()> schedule_ping = [&] {
    const Seconds due(resumable.next_ping_s());
    ping_timer.expires_after(clock.ToWall(due - mission_now()));
    ping_timer.async_wait([&](boost::system::error_code ec) {
      if (ec) return;
      Vehicle::Outbox out;
      const uint64_t partials_before = vehicle.counters().partial_mosaics_sent;
      // The link budget models the acoustic link's queue; a longer queue in the client itself
      // (the link-sim not taking frames) replaces it.
      auto pinged = resumable.Ping(link.backlog_bytes(), &out);
      if (!pinged.ok()) return fail(pinged.status());
      hand(out);
      if (vehicle.counters().partial_mosaics_sent != partials_before ||
          vehicle.mission_complete()) {
        send_status();
      }
      if (*pinged && !vehicle.mission_complete()) schedule_ping();
    });
  };
  if (!vehicle.mission_complete()) schedule_ping();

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
                           {"partial_mosaics_given_up", given_up.partials},
                           {"frames_processed", c.frames_processed},
                           {"frames_refused", c.frames_refused},
                           {"frames_clipped", c.frames_clipped},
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
                           {"mission_time_s", mission_now().count()},
                           {"resumed",
                            {{"steps", resumed.steps},
                             {"pings", resumed.pings},
                             {"wall_s", resumed.wall_s},
                             {"mission_time_s", resumed.mission_time_s},
                             {"unsent", resumed.unsent},
                             {"held_back", resumed.held_back},
                             {"from_snapshot", resumed.from_snapshot},
                             {"snapshot_steps", resumed.snapshot_steps},
                             {"snapshot_wall_s", resumed.snapshot_wall_s},
                             {"snapshot_note", resumed.snapshot_note}}},
                           {"snapshots",
                            {{"written", resumable.snapshot_stats().written},
                             {"failed", resumable.snapshot_stats().failed},
                             {"last_bytes", resumable.snapshot_stats().last_bytes},
                             {"last_wall_s", resumable.snapshot_stats().last_wall_s},
                             {"max_wall_s", resumable.snapshot_stats().max_wall_s},
                             {"total_wall_s", resumable.snapshot_stats().total_wall_s},
                             {"last_error", resumable.snapshot_stats().last_error}}},
                           {"mission_log_durable", resumable.durable()},
                           {"mission_log_cut", resumed.log_cut},
                           {"mosaic_cell_m", vehicle.mosaic().cell_m()},
                           {"mosaic_spill", SpillJson(vehicle.mosaic())}});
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
  if (!failed.ok()) return failed;

  if (!config_.truth_json().empty() && vehicle.simulator()) {
    if (Status s = WriteJsonFile(config_.truth_json(), vehicle.simulator()->TruthJson()); !s.ok()) {
      return s;
    }
  }
  if (config_.stats_json().empty()) return Status::Ok();
  return WriteJsonFile(config_.stats_json(), make_stats());
}

}  // namespace fls::subsea
