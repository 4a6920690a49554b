#include "fls/topside/station.h"

#include <arpa/inet.h>
#include <google/protobuf/text_format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "fls/common/append_log.h"
#include "fls/common/config_util.h"
#include "fls/common/envelope.h"
#include "fls/common/files.h"
#include "fls/common/geo.h"
#include "fls/common/gis_export.h"
#include "fls/common/limits.h"
#include "fls/common/log.h"
#include "fls/common/mosaic_export.h"

namespace fls::topside {

namespace {

Blend BlendOf(const std::string& name) {
  Blend b = Blend::kMean;
  ParseBlend(name, &b);  // Checked by ValidateConfig.
  return b;
}

}  // namespace

Status ValidateConfig(const config::TopsideConfig& c) {
  auto bad = [](const std::string& m) { return Status::InvalidArgument(m); };
  if (c.out_dir().empty()) return bad("out_dir is required (--out DIR)");
  if (c.link().port() < 1 || c.link().port() > 65535) return bad("link.port must be 1..65535");
  if (!(c.link().reconnect_interval_s() > 0)) return bad("link.reconnect_interval_s must be > 0");
  if (c.link().fec_group() > 64) return bad("link.fec_group must be 0..64");
  if (!(c.cell_m() >= 0 && c.cell_m() < 100)) return bad("cell_m must be in [0, 100)");
  if (!(c.command_retry_s() > 0)) return bad("command_retry_s must be > 0");
  if (!(c.max_runtime_s() >= 0)) return bad("max_runtime_s must be >= 0");
  if (!(c.warp() > 0)) return bad("warp must be > 0");
  if (!(c.export_interval_s() > 0)) return bad("export_interval_s must be > 0");
  if (c.has_serve_port() && c.serve_port() > 65535) return bad("serve_port must be 0..65535");
  if (in6_addr a6; inet_pton(AF_INET, c.serve_address().c_str(), &a6) != 1 &&
                   inet_pton(AF_INET6, c.serve_address().c_str(), &a6) != 1) {
    return bad("serve_address '" + c.serve_address() + "' is not an IPv4 or IPv6 address");
  }
  if (!(c.go_back_first_detection_radius_m() >= 0 && c.go_back_first_detection_radius_m() <= 500)) {
    return bad("go_back_first_detection_radius_m must be in [0, 500]");
  }
  if (!(c.memory_budget_mb() >= 0 && c.memory_budget_mb() <= 1e6)) {
    return bad("memory_budget_mb must be in [0, 1e6]");
  }
  if (!(c.console_push_interval_s() >= 0.05 && c.console_push_interval_s() <= 60)) {
    return bad("console_push_interval_s must be in [0.05, 60]");
  }
  if (c.console_max_http_connections() < 4 || c.console_max_http_connections() > 100000) {
    return bad("console_max_http_connections must be in [4, 100000]");
  }
  if (c.console_max_websockets() < 1 || c.console_max_websockets() > 10000) {
    return bad("console_max_websockets must be in [1, 10000]");
  }
  if (Blend b; !ParseBlend(c.blend(), &b)) {
    return bad("blend '" + c.blend() + "' is not mean, average or new_only");
  }
  if (!(c.operating_area_radius_m() >= 1 &&
        c.operating_area_radius_m() <= limits::kMaxOperatingRadiusM)) {
    return bad("operating_area_radius_m must be in [1, " +
               limits::Num(limits::kMaxOperatingRadiusM) + "]");
  }
  if (c.has_operating_area_lat_deg() != c.has_operating_area_lon_deg()) {
    return bad("operating_area_lat_deg and operating_area_lon_deg go together");
  }
  if (c.has_operating_area_lat_deg() && !(std::abs(c.operating_area_lat_deg()) <= 84.0 &&
                                          std::abs(c.operating_area_lon_deg()) <= 180.0)) {
    return bad(
        "operating_area_lat_deg/lon_deg: latitude must be within +-84 deg and longitude +-180 deg");
  }
  return Status::Ok();
}

Result<std::vector<wire::Command>> LoadCommands(const config::TopsideConfig& config) {
  std::vector<wire::Command> out;
  for (int i = 0; i < config.command_size(); ++i) {
    wire::Command c;
    if (Status s = ParseTextConfig(
            config.command(i), "command " + std::to_string(i + 1) + " '" + config.command(i) + "'",
            &c);
        !s.ok()) {
      return s;
    }
    out.push_back(std::move(c));
  }
  if (!config.commands_file().empty()) {
    wire::CommandScript script;
    if (Status s = LoadTextConfig(config.commands_file(), &script); !s.ok()) return s;
    for (const auto& c : script.command()) out.push_back(c);
  }
  return out;
}

Result<std::unique_ptr<Station>> Station::Create(const config::TopsideConfig& config) {
  auto commands = LoadCommands(config);
  if (!commands.ok()) return commands.status();
  std::unique_ptr<Station> station(new Station(config));
  if (config.memory_budget_mb() > 0) {
    if (config.state_dir().empty()) {
      return Status::InvalidArgument("memory_budget_mb needs a state_dir for the tiles it spills");
    }
    // Scratch: what a killed station left there is of no use (the log rebuilds the mosaic).
    const std::string spill = config.state_dir() + "/spill";
    std::error_code ec;
    std::filesystem::remove_all(spill, ec);
    if (Status s = station->mosaic_.EnableSpill(
            spill, static_cast<size_t>(config.memory_budget_mb() * 1024 * 1024));
        !s.ok()) {
      return s;
    }
  }
  for (auto& c : commands.value()) {
    if (auto id = station->commands_.Add(std::move(c)); !id.ok()) return id.status();
  }
  return station;
}

Station::Station(const config::TopsideConfig& config)
    : config_(config),
      mosaic_(config.cell_m(), 256, BlendOf(config.blend())),
      commands_(config.command_retry_s()) {}

Status Station::HandleMessage(std::span<const uint8_t> bytes, double now_s, Outbox* out) {
  counters_.bytes_received += bytes.size();
  auto env = ParseEnvelope(bytes);
  if (!env.ok()) {
    ++counters_.messages_bad;
    spdlog::warn("dropped a message from the link: {}", env.status().message());
    return Status::Ok();
  }
  if (env->destination_id() != kVesselId) {
    ++counters_.messages_bad;
    spdlog::warn("dropped {} addressed to {}, not the vessel", KindName(env->kind()),
                 env->destination_id());
    return Status::Ok();
  }
  if (log_ && !replaying_) {
    if (Status s = log_->Append(bytes); !s.ok()) {
      // Not used either: what a restart would not have is not acted on nor acknowledged, and
      // the vehicle sends it again (over a modem) until there is room.
      ++counters_.log_errors;
      if (uint64_t held = 0; log_error_log_.Allow(now_s, &held)) {
        spdlog::error(
            "received-messages log: {}: the {} is not kept, so not used nor acknowledged ({} "
            "so far){}",
            s.message(), KindName(env->kind()), counters_.log_errors, SuppressedNote(held));
      }
      return s;
    }
  }
  if (!replaying_) {
    last_heard_s_ = now_s;
    last_message_age_s_ = std::max(0.0, now_s - env->timestamp_s());
  }
  if (!vehicle_id_) {
    vehicle_id_ = env->source_id();
    spdlog::info("vehicle {} heard", *vehicle_id_);
  }
  switch (env->kind()) {
    case wire::KIND_PARTIAL_MOSAIC: {
      wire::PartialMosaic pm;
      if (Status s = ParsePayload(*env, &pm); !s.ok()) {
        ++counters_.partial_mosaics_bad;
        spdlog::warn("{}", s.message());
        break;
      }
      auto place = CheckPartialPlace(pm);
      if (!place.ok()) {
        if (refused_partials_.insert({pm.vehicle_id(), pm.id()}).second) {
          ++counters_.partial_mosaics_refused;
        }
        if (uint64_t held = 0; refused_log_.Allow(now_s, &held)) {
          spdlog::warn("refused: {} ({} refused so far){}", place.status().message(),
                       counters_.partial_mosaics_refused, SuppressedNote(held));
        }
        break;
      }
      auto added = mosaic_.Add(pm);
      if (added.ok() && !area_centre_) area_centre_ = *place;
      if (!added.ok()) {
        ++counters_.partial_mosaics_bad;
        spdlog::warn("refused: {}", added.status().message());
      } else if (added.value() == GlobalMosaic::AddResult::kDuplicate) {
        ++counters_.partial_mosaics_duplicate;
      } else {
        ++counters_.partial_mosaics_received;
        partials_in_.insert(pm.id());
        partials_lost_.erase(pm.id());  // Given up by the vehicle after it had arrived.
        if (pm.detail()) ++counters_.detail_mosaics_received;
        for (const wire::Detection& d : pm.detections()) {
          detections_.emplace(d.id(), d);
          MaybeGoBackToFirstDetection(d);
        }
        NoteTrack(pm.vehicle_pose());
        spdlog::info("{} mosaic {} from vehicle {}: frames {}..{}, {}x{} cells, {} bytes",
                     pm.detail() ? "detail" : "partial", pm.id(), pm.vehicle_id(), pm.first_frame(),
                     pm.last_frame(), pm.width_cells(), pm.height_cells(), bytes.size());
      }
      break;
    }
    case wire::KIND_PARTIAL_SUMMARY: {
      wire::PartialSummary ps;
      if (Status s = ParsePayload(*env, &ps); !s.ok()) {
        ++counters_.messages_bad;
        spdlog::warn("{}", s.message());
        break;
      }
      ++counters_.partial_summaries_received;
      spdlog::info("partial {} from vehicle {} summarised: frames {}..{}, {:.0f} m2, {} object(s)",
                   ps.id(), ps.vehicle_id(), ps.first_frame(), ps.last_frame(), ps.covered_m2(),
                   ps.object_count());
      summaries_.push_back(std::move(ps));
      if (summaries_.size() > 1000) summaries_.pop_front();
      break;
    }
    case wire::KIND_VEHICLE_STATUS: {
      wire::VehicleStatus st;
      if (Status s = ParsePayload(*env, &st); !s.ok()) {
        ++counters_.messages_bad;
        spdlog::warn("{}", s.message());
        break;
      }
      ++counters_.statuses_received;
      if (st.mission_state() == wire::MISSION_COMPLETE &&
          (!last_status_ || last_status_->mission_state() != wire::MISSION_COMPLETE)) {
        spdlog::info("vehicle {}: mission complete, {} frames, {} partial mosaics sent",
                     env->source_id(), st.frames_processed(), st.partial_mosaics_sent());
      }
      NoteTrack(st.pose());
      NoteGivenUp(st);
      last_status_ = st;
      break;
    }
    case wire::KIND_COMMAND_ACK: {
      wire::CommandAck ack;
      if (Status s = ParsePayload(*env, &ack); !s.ok()) {
        ++counters_.messages_bad;
        spdlog::warn("{}", s.message());
        break;
      }
      ++counters_.acks_received;
      if (!commands_.OnAck(ack, now_s)) {
        spdlog::warn("ack for unknown command {}", ack.command_id());
        break;
      }
      const TrackedCommand& c = commands_.commands().at(ack.command_id());
      spdlog::info("command {} {}{}", ack.command_id(), CommandStateName(c.state),
                   ack.reason().empty() ? "" : ": " + ack.reason());
      break;
    }
    default:
      ++counters_.messages_bad;
      spdlog::warn("dropped {} from vehicle {}: not for the vessel", KindName(env->kind()),
                   env->source_id());
  }
  Tick(now_s, out);
  return Status::Ok();
}

void Station::Tick(double now_s, Outbox* out) {
  if (!vehicle_id_) return;
  for (const wire::Command& c : commands_.DueAt(now_s)) {
    out->push_back(
        MakeEnvelope(kVesselId, *vehicle_id_, next_message_id_++, wire::KIND_COMMAND, now_s, c));
    spdlog::info("command {} sent to vehicle {}", c.id(), *vehicle_id_);
  }
}

bool Station::Complete() const {
  // A partial refused (outside the operating area, too large) is accounted for like a lost
  // one: it will not be any more in later.
  return last_status_ && last_status_->mission_state() == wire::MISSION_COMPLETE &&
         counters_.partial_mosaics_received + counters_.partial_mosaics_refused +
                 partials_lost_.size() >=
             last_status_->partial_mosaics_sent() &&
         commands_.AllAnswered();
}

Result<Eigen::Vector2d> Station::CheckPartialPlace(const wire::PartialMosaic& pm) const {
  const auto& g = pm.georef();
  const std::string what =
      std::string(pm.detail() ? "detail" : "partial") + " mosaic " + std::to_string(pm.id());
  auto bad = [&](const std::string& m) { return Status::InvalidArgument(what + ": " + m); };
  if (!(g.cell_m() > 0 && std::isfinite(g.cell_m()) && std::isfinite(g.top_left_easting_m()) &&
        std::isfinite(g.top_left_northing_m()))) {
    return bad("its georeference is not finite (cell_m " + limits::Num(g.cell_m()) + ")");
  }
  const double width_m = pm.width_cells() * g.cell_m();
  const double height_m = pm.height_cells() * g.cell_m();
  if (!(width_m <= limits::kMaxPartialSideM && height_m <= limits::kMaxPartialSideM)) {
    return bad("spans " + limits::Num(width_m) + " x " + limits::Num(height_m) +
               " m, more than the bound of " + limits::Num(limits::kMaxPartialSideM) + " m a side");
  }
  double grid_cell_m = config_.cell_m();
  if (!(grid_cell_m > 0)) grid_cell_m = mosaic_.mosaic() ? mosaic_.mosaic()->cell_m() : g.cell_m();
  const double resampled = (width_m / grid_cell_m) * (height_m / grid_cell_m);
  if (!(resampled <= static_cast<double>(limits::kMaxResampledCells))) {
    return bad("its " + limits::Num(g.cell_m()) + " m cells onto the station's " +
               limits::Num(grid_cell_m) + " m grid would cover " + limits::Num(resampled) +
               " cells, more than the bound " +
               limits::Num(static_cast<double>(limits::kMaxResampledCells)));
  }
  const Eigen::Vector2d centre(g.top_left_easting_m() + 0.5 * width_m,
                               g.top_left_northing_m() - 0.5 * height_m);
  Eigen::Vector2d area = centre;
  std::string area_name = "the first partial's centre";
  if (area_centre_) {
    area = *area_centre_;
    area_name = "the operating area's centre";
  } else if (config_.has_operating_area_lat_deg()) {
    auto utm =
        geo::LatLonToUtmInZone({config_.operating_area_lat_deg(), config_.operating_area_lon_deg()},
                               g.utm_zone(), g.utm_north());
    if (!utm.ok()) return bad("the operating area's centre: " + utm.status().message());
    area = {utm->easting_m, utm->northing_m};
    area_name = "the operating area's centre";
  }
  const double distance_m = (centre - area).norm();
  const double radius_m = config_.operating_area_radius_m();
  if (!(distance_m <= radius_m)) {
    return bad("its centre (E" + limits::Num(centre.x()) + " N" + limits::Num(centre.y()) +
               ") is " + limits::Num(distance_m) + " m from " + area_name + " (E" +
               limits::Num(area.x()) + " N" + limits::Num(area.y()) +
               "), outside the operating area's radius of " + limits::Num(radius_m) +
               " m (operating_area_radius_m)");
  }
  return area;
}

void Station::NoteGivenUp(const wire::VehicleStatus& status) {
  for (uint64_t id : status.partials_given_up()) {
    if (partials_in_.count(id) > 0 || !partials_lost_.insert(id).second) continue;
    spdlog::warn("partial mosaic {} lost: the vehicle's link gave it up", id);
  }
  if (!status.link_problem().empty() &&
      (!last_status_ || last_status_->link_problem() != status.link_problem())) {
    spdlog::warn("vehicle link: {} ({} message(s) held)", status.link_problem(),
                 status.messages_undeliverable());
  }
}

Status Station::OpenLog(const std::string& path) {
  Outbox ignored;
  replaying_ = true;
  auto log = AppendLog::Open(path, [&](std::span<const uint8_t> record) {
    (void)HandleMessage(record, 0.0, &ignored);  // Replaying: nothing is appended.
    ++counters_.messages_restored;
  });
  replaying_ = false;
  if (!log.ok()) return log.status();
  log_ = std::move(log).value();
  if (!log_->replay_note().empty()) spdlog::warn("{}", log_->replay_note());
  if (counters_.messages_restored > 0) {
    spdlog::info("restored {} messages ({} partial mosaics) from {}", counters_.messages_restored,
                 counters_.partial_mosaics_received, path);
  }
  return Status::Ok();
}

Status Station::OpenCommandLog(const std::string& path) {
  Status bad;
  auto log = AppendLog::Open(path, [&](std::span<const uint8_t> record) {
    wire::Command c;
    if (!c.ParseFromArray(record.data(), static_cast<int>(record.size()))) {
      if (bad.ok()) bad = Status::Corruption(path + ": a command record does not parse");
      return;
    }
    if (c.has_go_back()) first_detection_go_back_done_ = true;  // Handled before the restart.
    if (auto id = commands_.Add(c); !id.ok() && bad.ok()) {
      bad = Status::Corruption(path + ": command " + std::to_string(c.id()) + ": " +
                               id.status().message());
    }
  });
  if (!log.ok()) return log.status();
  // A record that does not parse is reported, and the rest kept: nothing the operator sent
  // is dropped for one bad record.
  if (!bad.ok()) spdlog::error("{}", bad.message());
  command_log_ = std::move(log).value();
  if (!command_log_->replay_note().empty()) spdlog::warn("{}", command_log_->replay_note());
  return Status::Ok();
}

void Station::MaybeGoBackToFirstDetection(const wire::Detection& d) {
  const double radius = config_.go_back_first_detection_radius_m();
  if (!(radius > 0) || first_detection_go_back_done_ || replaying_) return;
  if (d.score() < config_.go_back_first_detection_min_score()) return;
  if (d.lat_deg() == 0.0 && d.lon_deg() == 0.0) return;
  wire::Command c;
  c.mutable_go_back()->set_lat_deg(d.lat_deg());
  c.mutable_go_back()->set_lon_deg(d.lon_deg());
  c.mutable_go_back()->set_radius_m(radius);
  auto id = AddCommand(c);
  if (!id.ok()) {
    spdlog::error("GO BACK to the first detection not queued: {}", id.status().message());
    return;
  }
  first_detection_go_back_done_ = true;
  spdlog::info("first detection {} (score {:.2f}) at {:.6f}, {:.6f}: GO BACK queued as command {}",
               d.id(), d.score(), d.lat_deg(), d.lon_deg(), *id);
}

Result<uint64_t> Station::AddCommand(wire::Command command) {
  if (command.action_case() == wire::Command::ACTION_NOT_SET) {
    return Status::InvalidArgument("the command has no action");
  }
  if (command.id() == 0) {
    uint64_t next = 1;
    if (!commands_.commands().empty()) next = commands_.commands().rbegin()->first + 1;
    command.set_id(next);
  }
  if (commands_.commands().count(command.id())) {
    return Status::InvalidArgument("command id " + std::to_string(command.id()) + " is taken");
  }
  if (command_log_) {
    const std::string bytes = command.SerializeAsString();
    if (Status s =
            command_log_->Append({reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()});
        !s.ok()) {
      return s;
    }
  }
  return commands_.Add(std::move(command));
}

void Station::NoteTrack(const wire::Pose& pose) {
  if (pose.lat_deg() == 0.0 && pose.lon_deg() == 0.0) return;  // No fix in it.
  if (!first_pose_) first_pose_ = pose;
  const auto later = [](const wire::Pose& a, double t) { return a.timestamp_s() < t; };
  auto at = std::lower_bound(track_.begin(), track_.end(), pose.timestamp_s(), later);
  if (at != track_.end() && at->timestamp_s() == pose.timestamp_s()) return;  // Seen.
  track_.insert(at, pose);
  if (track_.size() > kMaxTrackPoints) {
    // Keep every other point of the older half: the shape stays, memory is bounded.
    std::vector<wire::Pose> kept;
    kept.reserve(track_.size());
    const size_t half = track_.size() / 2;
    for (size_t i = 0; i < track_.size(); ++i) {
      if (i >= half || i % 2 == 0) kept.push_back(track_[i]);
    }
    track_ = std::move(kept);
  }
}

Status Station::Export(const std::string& dir) const {
  const std::filesystem::path d(dir);
  std::vector<wire::Detection> detections;
  for (const auto& [id, det] : detections_) detections.push_back(det);
  if (Status s = WriteFileAtomic((d / "detections.geojson").string(),
                                 DetectionsGeoJson(detections).dump(1));
      !s.ok()) {
    return s;
  }
  if (Status s = WriteFileAtomic((d / "track.geojson").string(),
                                 TrackGeoJson(vehicle_id_.value_or(0), track_).dump(1));
      !s.ok()) {
    return s;
  }
  if (mosaic_.empty()) return Status::Ok();
  const TileMosaic& m = *mosaic_.mosaic();
  const CellBox box = mosaic_.Bounds();
  // Within the operating area the box is bounded, but not always small enough for one raster:
  // a larger one is exported at a whole multiple of the grid's cell.
  const int factor = ExportFactor(box, limits::kMaxExportCells);
  cv::Mat values, alpha;
  RenderDecimated(  // Detail mosaics over the coarse cells they cover.
      box, factor, [&](const CellBox& b, cv::Mat* v, cv::Mat* a) { mosaic_.Render(b, v, a); },
      &values, &alpha);
  const RasterGeoref georef{.top_left_easting_m = m.EastingOf(box.col0),
                            .top_left_northing_m = m.NorthingOf(box.row0),
                            .cell_m = m.cell_m() * factor,
                            .utm_zone = mosaic_.zone()->utm_zone,
                            .utm_north = mosaic_.zone()->utm_north};
  if (Status s =
          WriteRasterPng(values, alpha, georef.top_left_easting_m, georef.top_left_northing_m,
                         georef.cell_m, (d / "global_mosaic.png").string());
      !s.ok()) {
    return s;
  }
  if (Status s = WriteGeoTiff(values, alpha, georef, (d / "global_mosaic.tif").string()); !s.ok()) {
    return s;
  }
  auto corners = RasterCorners(georef, values.cols, values.rows);
  if (!corners.ok()) return corners.status();
  return WriteFileAtomic((d / "global_mosaic.kml").string(),
                         KmlGroundOverlay("fls global mosaic", "global_mosaic.png", *corners));
}

nlohmann::json Station::StatsJson() const {
  nlohmann::json commands = nlohmann::json::array();
  for (const auto& [id, c] : commands_.commands()) {
    const auto* field = c.command.GetDescriptor()->FindFieldByNumber(c.command.action_case());
    const std::string kind = field ? field->name() : "none";
    commands.push_back({{"id", id},
                        {"kind", kind},
                        {"state", CommandStateName(c.state)},
                        {"reason", c.reason},
                        {"sends", c.sends},
                        {"first_sent_s", c.first_sent_s},
                        {"acked_s", c.acked_s}});
  }
  nlohmann::json j = {
      {"partial_mosaics_received", counters_.partial_mosaics_received},
      {"partial_mosaics_duplicate", counters_.partial_mosaics_duplicate},
      {"partial_mosaics_bad", counters_.partial_mosaics_bad},
      {"partial_mosaics_refused", counters_.partial_mosaics_refused},
      {"partial_mosaics_lost", partials_lost_.size()},
      {"partials_lost", partials_lost_},
      {"detail_mosaics_received", counters_.detail_mosaics_received},
      {"partial_summaries_received", counters_.partial_summaries_received},
      {"detections_topside", detections_.size()},
      {"statuses_received", counters_.statuses_received},
      {"acks_received", counters_.acks_received},
      {"messages_bad", counters_.messages_bad},
      {"bytes_received", counters_.bytes_received},
      {"messages_restored", counters_.messages_restored},
      {"log_errors", counters_.log_errors},
      {"commands_sent", commands_.sent()},
      {"commands_acked", commands_.acked()},
      {"commands_rejected", commands_.rejected()},
      {"commands_executed", commands_.executed()},
      {"commands", commands},
      {"complete", Complete()},
  };
  nlohmann::json detections = nlohmann::json::array();
  for (const auto& [id, d] : detections_) detections.push_back(DetectionJson(d));
  j["detections"] = std::move(detections);
  if (last_status_) {
    j["vehicle"] = {{"mission_complete", last_status_->mission_state() == wire::MISSION_COMPLETE},
                    {"frames_processed", last_status_->frames_processed()},
                    {"partial_mosaics_sent", last_status_->partial_mosaics_sent()},
                    {"partial_mosaics_given_up", last_status_->partial_mosaics_given_up()},
                    {"link_problem", last_status_->link_problem()},
                    {"link_hellos_refused", last_status_->link_hellos_refused()},
                    {"messages_undeliverable", last_status_->messages_undeliverable()},
                    {"lat_deg", last_status_->pose().lat_deg()},
                    {"lon_deg", last_status_->pose().lon_deg()}};
  }
  if (const TileMosaic* m = mosaic_.mosaic()) {
    j["mosaic"] = {{"cell_m", m->cell_m()},
                   {"width_cells", mosaic_.Bounds().width()},
                   {"height_cells", mosaic_.Bounds().height()},
                   {"utm_zone", mosaic_.zone()->utm_zone},
                   {"utm_north", mosaic_.zone()->utm_north},
                   {"memory_bytes", mosaic_.memory_bytes()},
                   {"spilled_tiles", mosaic_.spilled_tiles()}};
  }
  return j;
}

}  // namespace fls::topside
