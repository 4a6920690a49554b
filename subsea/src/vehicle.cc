#include "fls/subsea/vehicle.h"

#include <cmath>
#include <filesystem>
#include <string>

#include "fls/common/envelope.h"
#include "fls/common/limits.h"
#include "fls/common/log.h"

namespace fls::subsea {
namespace {

// Detail mosaics: cells sent, the coarsest cell (in mosaic cells) and the mosaic cells rendered
// to make one (the box grown to whole detail cells, averaged down after), each bounded before
// anything is allocated.
constexpr uint64_t kMaxDetailCells = 4'000'000;
constexpr double kMaxDetailScale = 256;
constexpr uint64_t kMaxDetailRenderedCells = 16'000'000;

using limits::Num;

Blend BlendOf(const config::SubseaConfig& c) {
  Blend b = Blend::kMean;
  ParseBlend(c.mosaic().blend(), &b);  // Checked by ValidateConfig.
  return b;
}

wire::CommandAck Ack(uint64_t id, bool accepted, std::string reason, bool executed = false) {
  wire::CommandAck ack;
  ack.set_command_id(id);
  ack.set_result(accepted ? wire::CommandAck::ACCEPTED : wire::CommandAck::REJECTED);
  ack.set_reason(std::move(reason));
  ack.set_executed(executed);
  return ack;
}

// The partial policy with its gates in the local frame (ValidateConfig checked them).
PartialPolicyConfig PolicyOf(const config::PartialConfig& p, const geo::LocalFrame& frame) {
  PartialPolicyConfig c;
  c.every_frames = p.every_frames();
  c.max_heading_span_deg = p.max_heading_span_deg();
  for (const auto& g : p.gates()) {
    PartialGateLocal l;
    const auto a = frame.ToLocal({g.start_lat_deg(), g.start_lon_deg()});
    const auto b = frame.ToLocal({g.stop_lat_deg(), g.stop_lon_deg()});
    if (!a.ok() || !b.ok()) continue;
    l.start_x_m = a->x();
    l.start_y_m = a->y();
    l.stop_x_m = b->x();
    l.stop_y_m = b->y();
    l.radius_m = g.radius_m();
    c.gates.push_back(l);
  }
  return c;
}

// The simulator steers; any other source replays a track it cannot change.
std::unique_ptr<Helm> MakeHelm(sim::Simulator* sim, const FrameSource& source) {
  if (sim) return std::make_unique<SimulatorHelm>(sim);
  return std::make_unique<UnsteerableHelm>(source.Describe() + " cannot be steered");
}

// A detector score (contrast: echo / background, > 1) as the wire's confidence in 0..1.
double Confidence(double contrast) { return contrast > 1.0 ? 1.0 - 1.0 / contrast : 0.0; }

}  // namespace

DetectorOptions DetectorOptionsFrom(const config::DetectorConfig& c) {
  DetectorOptions o;
  o.echo_window_m = c.echo_window_m();
  o.background_window_m = c.background_window_m();
  o.echo_factor = c.echo_factor();
  o.min_coverage = c.min_coverage();
  o.bridge_gap_m = c.bridge_gap_m();
  o.min_area_m2 = c.min_area_m2();
  o.max_area_m2 = c.max_area_m2();
  o.min_length_m = c.min_length_m();
  o.max_length_m = c.max_length_m();
  o.min_width_m = c.min_width_m();
  o.max_width_m = c.max_width_m();
  o.min_aspect = c.min_aspect();
  o.max_aspect = c.max_aspect();
  o.min_echo = c.min_echo();
  o.shadow_check = c.shadow_check();
  o.shadow_length_m = c.shadow_length_m();
  o.max_shadow_ratio = c.max_shadow_ratio();
  o.max_detections = static_cast<int>(std::min<uint32_t>(c.max_detections(), 1u << 20));
  return o;
}

nlohmann::json RegistrationRecordJson(const RegistrationRecord& r) {
  return {{"ping_id", r.ping_id},
          {"method", r.method},
          {"mode", r.mode},
          {"attempted", r.attempted},
          {"shift_east_m", r.shift_east_m},
          {"shift_north_m", r.shift_north_m},
          {"peak", r.peak},
          {"distinctness", r.distinctness},
          {"texture", r.texture},
          {"offset_east_m", r.offset_east_m},
          {"offset_north_m", r.offset_north_m},
          {"why", r.why}};
}

Status ValidateConfig(const config::SubseaConfig& c) {
  auto bad = [](const std::string& m) { return Status::InvalidArgument(m); };
  if (c.vehicle_id() < 1 || c.vehicle_id() > 65535) return bad("vehicle_id must be 1..65535");
  if (!(c.snapshot_interval_s() >= 0 && c.snapshot_interval_s() <= 86400)) {
    return bad("snapshot_interval_s must be 0..86400 s (0: no snapshots), not " +
               limits::Num(c.snapshot_interval_s()));
  }
  if (c.link().port() < 1 || c.link().port() > 65535) return bad("link.port must be 1..65535");
  if (!(c.link().reconnect_interval_s() > 0)) return bad("link.reconnect_interval_s must be > 0");
  if (c.link().fec_group() > 64) return bad("link.fec_group must be 0..64");
  if (auto o = geo::LocalFrame::Create({c.origin_lat_deg(), c.origin_lon_deg()}); !o.ok()) {
    return bad("origin_lat_deg/origin_lon_deg: " + o.status().message());
  }
  if (c.input().empty()) {
    if (Status s = sim::ValidateSimulatorConfig(c.sim()); !s.ok()) return bad("sim." + s.message());
  }
  const auto& l = c.limits();
  if (!(l.min_range_m() > 0 && l.min_range_m() < l.max_range_m())) {
    return bad("limits: need 0 < min_range_m < max_range_m");
  }
  if (!(l.min_tilt_deg() <= l.max_tilt_deg()))
    return bad("limits: need min_tilt_deg <= max_tilt_deg");
  if (!(c.mosaic().cell_m() >= 0 && c.mosaic().cell_m() < 100))
    return bad("mosaic.cell_m must be in [0, 100)");
  if (c.mosaic().tile_cells() < 16 || c.mosaic().tile_cells() > 4096)
    return bad("mosaic.tile_cells must be 16..4096");
  if (const std::string& r = c.mosaic().registration();
      r != "nav_only" && r != "ncc" && r != "phase" && r != "auto") {
    return bad("mosaic.registration '" + r + "' is not nav_only, ncc, phase or auto");
  }
  if (c.mosaic().search_radius_cells() < 1 || c.mosaic().search_radius_cells() > 200) {
    return bad("mosaic.search_radius_cells must be 1..200");
  }
  if (const std::string& p = c.mosaic().projection(); p != "ground_range" && p != "orthographic") {
    return bad("mosaic.projection '" + p + "' is not ground_range or orthographic");
  }
  const auto& m = c.mosaic();
  if (!(m.auto_agree_cells() > 0)) return bad("mosaic.auto_agree_cells must be > 0");
  if (!(m.auto_max_correction_sigmas() >= 0))
    return bad("mosaic.auto_max_correction_sigmas must be >= 0");
  if (!(m.max_shift_residual_cells() >= 0 && m.max_shift_residual_cells() <= 0.5))
    return bad("mosaic.max_shift_residual_cells must be in [0, 0.5]");
  if (!(m.auto_ridge_curvature_ratio() >= 0 && m.auto_ridge_curvature_ratio() <= 1))
    return bad("mosaic.auto_ridge_curvature_ratio must be in [0, 1]");
  if (!(m.ncc_clip_sigmas() >= 0)) return bad("mosaic.ncc_clip_sigmas must be >= 0");
  if (!(m.auto_agree_fraction() >= 0)) return bad("mosaic.auto_agree_fraction must be >= 0");
  if (!(m.auto_track_cells() >= 0)) return bad("mosaic.auto_track_cells must be >= 0");
  if (!(m.auto_jump_m() >= 0)) return bad("mosaic.auto_jump_m must be >= 0");
  const auto& lb = c.link_budget();
  if (!(lb.bitrate_bps() >= 0)) return bad("link_budget.bitrate_bps must be >= 0 (0: off)");
  if (!(lb.efficiency() > 0 && lb.efficiency() <= 1))
    return bad("link_budget.efficiency must be in (0, 1]");
  if (!(lb.deadline_s() > 0)) return bad("link_budget.deadline_s must be > 0");
  if (lb.min_quality() < 1) return bad("link_budget.min_quality must be >= 1");
  if (lb.max_scale() < 1 || lb.max_scale() > 8) return bad("link_budget.max_scale must be 1..8");
  if (!(lb.crop_margin_m() >= 0)) return bad("link_budget.crop_margin_m must be >= 0");
  if (m.registration_decimation() < 1 || m.registration_decimation() > 8)
    return bad("mosaic.registration_decimation must be 1..8");
  if (Blend b; !ParseBlend(c.mosaic().blend(), &b)) {
    return bad("mosaic.blend '" + c.mosaic().blend() + "' is not mean, average or new_only");
  }
  const auto& pc = c.partials();
  if (pc.every_frames() == 0 && !(pc.max_heading_span_deg() > 0) && pc.gates_size() == 0) {
    return bad(
        "partials: every_frames 0 needs max_heading_span_deg or gates (else no partial "
        "would ever be published)");
  }
  if (!(pc.max_heading_span_deg() >= 0)) return bad("partials.max_heading_span_deg must be >= 0");
  for (int i = 0; i < pc.gates_size(); ++i) {
    const auto& g = pc.gates(i);
    const std::string at = "partials.gates[" + std::to_string(i) + "]";
    if (!g.has_start_lat_deg() || !g.has_start_lon_deg() || !g.has_stop_lat_deg() ||
        !g.has_stop_lon_deg()) {
      return bad(at + " needs start_lat_deg, start_lon_deg, stop_lat_deg and stop_lon_deg");
    }
    if (!(g.radius_m() > 0)) return bad(at + ".radius_m must be > 0");
    for (auto [lat, lon] : {std::pair{g.start_lat_deg(), g.start_lon_deg()},
                            std::pair{g.stop_lat_deg(), g.stop_lon_deg()}}) {
      if (!(std::abs(lat) <= 84.0 && std::abs(lon) <= 180.0))
        return bad(at + ": latitude must be within +-84 deg and longitude +-180 deg");
    }
  }
  if (c.partials().jpeg_quality() < 1 || c.partials().jpeg_quality() > 100) {
    return bad("partials.jpeg_quality must be 1..100");
  }
  if (GreyCodec codec; !ParseGreyCodec(pc.codec(), &codec)) {
    return bad("partials.codec '" + pc.codec() + "' is not jpeg, webp, jpeg2000 or png");
  }
  if (pc.webp_quality() < 1 || pc.webp_quality() > 100)
    return bad("partials.webp_quality must be 1..100");
  if (pc.jpeg2000_quality() < 1 || pc.jpeg2000_quality() > 1000)
    return bad("partials.jpeg2000_quality must be 1..1000");
  if (pc.scale() < 1 || pc.scale() > 16) return bad("partials.scale must be 1..16");
  if (!(pc.crop_margin_m() >= 0)) return bad("partials.crop_margin_m must be >= 0");
  if (pc.mask_zstd_level() < 1 || pc.mask_zstd_level() > 19)
    return bad("partials.mask_zstd_level must be 1..19");
  if (const auto& a = c.atr(); a.enabled()) {
    if (Status s = ValidateDetectorOptions(DetectorOptionsFrom(a.detector())); !s.ok()) {
      return bad("atr.detector: " + s.message());
    }
    if (!(a.expected_target_radius_m() > 0)) return bad("atr.expected_target_radius_m must be > 0");
    if (!(a.max_broadside_deviation_deg() >= 0 && a.max_broadside_deviation_deg() <= 90))
      return bad("atr.max_broadside_deviation_deg must be in [0, 90]");
    for (int i = 0; i < a.expected_targets_size(); ++i) {
      const auto& t = a.expected_targets(i);
      const std::string at = "atr.expected_targets[" + std::to_string(i) + "]";
      if (!t.has_lat_deg() || !t.has_lon_deg()) return bad(at + " needs lat_deg and lon_deg");
      if (!(std::abs(t.lat_deg()) <= 84.0 && std::abs(t.lon_deg()) <= 180.0))
        return bad(at + ": latitude must be within +-84 deg and longitude +-180 deg");
      if (!(t.length_m() > 0 && t.width_m() > 0))
        return bad(at + ": length_m and width_m must be > 0");
    }
  }
  if (Status s = ValidateSecondLookConfig(c.second_look()); !s.ok()) return s;
  if (!(c.status_interval_s() > 0)) return bad("status_interval_s must be > 0");
  if (!(c.warp() > 0)) return bad("warp must be > 0");
  return Status::Ok();
}

Result<std::unique_ptr<Vehicle>> Vehicle::Create(const config::SubseaConfig& config) {
  auto frame = geo::LocalFrame::Create({config.origin_lat_deg(), config.origin_lon_deg()});
  if (!frame.ok()) return frame.status();
  std::unique_ptr<FrameSource> source;
  sim::Simulator* simulator = nullptr;
  if (config.input().empty()) {
    auto created = sim::Simulator::Create(config.sim(), frame->origin());
    if (!created.ok()) return created.status();
    simulator = created.value().get();
    source = std::move(created.value());
  } else {
    auto opened = OpenRecordedSource(config.input());
    if (!opened.ok()) return opened.status();
    source = std::move(opened.value());
  }
  // The first frame sizes the mosaic's default cell: twice the raw range resolution.
  std::optional<SonarFrame> first = source->Next();
  if (!first) {
    return source->status().ok() ? Status::Corruption(source->Describe() + " has no frames")
                                 : source->status();
  }
  if (Status s = limits::CheckFrame(*first); !s.ok()) {
    return Status::Corruption(source->Describe() + ": " + s.message());
  }
  double cell_m = config.mosaic().cell_m();
  const bool default_cell = cell_m <= 0;
  if (default_cell) cell_m = 2.0 * first->range_resolution_m;
  if (Status s = limits::CheckCellForFrame(
          cell_m, *first, config.mosaic().near_cut_m(),
          default_cell ? "the default cell (twice the first ping's range resolution)"
                       : "mosaic.cell_m (--cell-m)");
      !s.ok()) {
    return s;
  }
  return std::unique_ptr<Vehicle>(new Vehicle(config, std::move(frame.value()), std::move(source),
                                              simulator, std::move(first), cell_m));
}

Vehicle::Vehicle(const config::SubseaConfig& config, geo::LocalFrame frame,
                 std::unique_ptr<FrameSource> source, sim::Simulator* sim,
                 std::optional<SonarFrame> first, double cell_m)
    : config_(config),
      frame_(std::move(frame)),
      zone_{frame_.origin_utm().zone, frame_.origin_utm().north},
      source_(std::move(source)),
      sim_(sim),
      executor_(MakeHelm(sim, *source_), frame_, SecondLookOptionsFrom(config.second_look())),
      pending_(std::move(first)),
      source_frames_read_(1),
      cut_{config.mosaic().near_cut_m(), config.mosaic().edge_cut_deg()},
      projector_(cell_m, cut_),
      mosaic_(cell_m, static_cast<int>(config.mosaic().tile_cells()), BlendOf(config)),
      partial_(cell_m, static_cast<int>(config.mosaic().tile_cells()), BlendOf(config)),
      partial_policy_(PolicyOf(config.partials(), frame_)) {
  range_m_ = pending_->settings.range_m > 0 ? pending_->settings.range_m : pending_->range_max_m();
  tilt_deg_ = pending_->settings.tilt_deg;
  has_nav_ = pending_->nav.has_value();
  const std::string& r = config.mosaic().registration();
  ground_range_ = config.mosaic().projection() == "ground_range";
  method_ = r == "ncc"     ? Method::kNcc
            : r == "phase" ? Method::kPhase
            : r == "auto"  ? Method::kAuto
                           : Method::kNavOnly;
  if (const auto& nf = config.nav_filter(); nf.enabled()) {
    nav_filter_.emplace(NavFilterConfig{nf.max_speed_mps(), nf.max_accel_mps2(), nf.tolerance_m(),
                                        nf.reacquire_s(), nf.heading_time_constant_s()});
  }
  if (const uint32_t mb = config.mosaic().max_mosaic_mb(); mb > 0) {
    mosaic_.set_max_tiles(
        std::max<size_t>(1, (static_cast<size_t>(mb) << 20) / mosaic_.tile_bytes()));
  }
  // A partial holds what the station takes whole: four times its cell bound, in tiles.
  const uint64_t tile_cells = config.mosaic().tile_cells();
  partial_.set_max_tiles(
      std::max<uint64_t>(4, 4 * limits::kMaxPartialCells / (tile_cells * tile_cells)));
  if (const uint32_t mb = config.mosaic().memory_budget_mb(); mb > 0) {
    std::string dir = config.mosaic().spill_dir();
    std::error_code ec;
    if (dir.empty()) dir = std::filesystem::temp_directory_path(ec).string();
    if (Status s = mosaic_.EnableSpill(dir, static_cast<size_t>(mb) << 20); !s.ok()) {
      spdlog::warn("mosaic memory budget off: {}", s.message());
    }
  }
  ParseGreyCodec(config.partials().codec(), &codec_);  // Checked by ValidateConfig.
  quality_ = codec_ == GreyCodec::kWebp       ? config.partials().webp_quality()
             : codec_ == GreyCodec::kJpeg2000 ? config.partials().jpeg2000_quality()
                                              : config.partials().jpeg_quality();
  if (const auto& a = config.atr(); a.enabled()) {
    detector_ = std::make_unique<Detector>(DetectorOptionsFrom(a.detector()));
    send_threshold_ = a.send_threshold();
    for (const auto& t : a.expected_targets()) {
      const auto xy = frame_.ToLocal({t.lat_deg(), t.lon_deg()});
      if (!xy.ok()) continue;  // ValidateConfig checked the range; a zone edge is logged.
      const geo::UtmCoord u = frame_.LocalToUtm(*xy);
      expected_.push_back({t.id(), u.easting_m, u.northing_m, t.orientation_deg(), t.cylinder(),
                           t.length_m(), t.width_m()});
    }
  }
  spdlog::info("source: {}", source_->Describe());
}

void Vehicle::RebuildPolicy(std::optional<uint32_t> every_frames) {
  config::PartialConfig p = config_.partials();
  if (every_frames) p.set_every_frames(*every_frames);
  partial_policy_ = PartialPolicy(PolicyOf(p, frame_));
}

double Vehicle::ping_interval_s() const {
  // Recordings replay at 10 Hz: their timestamps are not always trustworthy (Oculus V1).
  return sim_ ? sim_->ping_interval_s() : 0.1;
}

Eigen::Vector2d Vehicle::position() const { return last_pose_.head<2>(); }

Eigen::Vector3d Vehicle::LocalPose(const SonarFrame& f) {
  if (!f.nav) return {0, 0, 0};  // A static sonar at the origin, heading north.
  NavSample n = *f.nav;
  if (n.lat_deg != 0.0 || n.lon_deg != 0.0) {
    if (auto xy = frame_.ToLocal({n.lat_deg, n.lon_deg}); xy.ok()) {
      n.x_m = xy->x();
      n.y_m = xy->y();
    }
  }
  if (nav_filter_) {
    n = nav_filter_->Filter(n, f.timestamp_s);
    if (nav_filter_->last_repaired()) ++counters_.nav_repaired;
  }
  return {n.x_m, n.y_m, n.heading_deg};
}

Status Vehicle::CheckPing(const SonarFrame& frame) const {
  if (Status s = limits::CheckFrame(frame); !s.ok()) return s;
  if (const auto& n = frame.nav; n && (n->lat_deg != 0.0 || n->lon_deg != 0.0)) {
    // A fix the mission's grid cannot hold would put the ping at the origin.
    if (auto xy = frame_.ToLocal({n->lat_deg, n->lon_deg}); !xy.ok()) {
      return Status::InvalidArgument("ping " + std::to_string(frame.ping_id) + ": its fix " +
                                     limits::Num(n->lat_deg) + ", " + limits::Num(n->lon_deg) +
                                     " is off the mission's UTM grid: " + xy.status().message());
    }
  }
  return limits::CheckCellForFrame(mosaic_.cell_m(), frame, cut_.near_m,
                                   "ping " + std::to_string(frame.ping_id) + ": the mosaic's cell");
}

bool Vehicle::Ping(double now_s, Outbox* out) {
  if (source_done_) return false;
  // Everything this ping hands to the link counts in the link budget's backlog.
  struct Account {
    Vehicle* v;
    double now_s;
    Outbox* out;
    size_t first;
    ~Account() { v->NoteSent(now_s, *out, first); }
  } account{this, now_s, out, out->size()};
  std::optional<SonarFrame> frame = std::exchange(pending_, std::nullopt);
  // The read-ahead first frame was made before any command; later ones after them.
  const bool fresh = !frame.has_value();
  if (!frame) {
    frame = source_->Next();
    if (frame) ++source_frames_read_;
  }
  if (!frame) {
    if (!source_->status().ok()) spdlog::error("source: {}", source_->status().message());
    FinishMission(now_s, out);
    return false;
  }
  // Settings changed before this ping are now in effect.
  for (uint64_t id : fresh ? std::exchange(awaiting_next_ping_, {}) : std::vector<uint64_t>{}) {
    SendExecuted(id, now_s, out);
  }
  if (Status s = CheckPing(*frame); !s.ok()) {
    ++counters_.frames_refused;
    if (uint64_t held = 0; refused_log_.Allow(now_s, &held)) {
      spdlog::warn("{}: refused ({} frames refused so far){}", s.message(),
                   counters_.frames_refused, SuppressedNote(held));
    }
    if (sim_ && sim_->done()) FinishMission(now_s, out);
    return true;
  }
  last_pose_ = LocalPose(*frame);
  frame_time_s_ = frame->timestamp_s;
  NoteNavigationStep(last_pose_.head<2>());
  range_m_ = frame->settings.range_m > 0 ? frame->settings.range_m : frame->range_max_m();
  tilt_deg_ = frame->settings.tilt_deg;
  const geo::UtmCoord utm = frame_.LocalToUtm(last_pose_.head<2>());
  SonarPose2d pose =
      SonarPoseFromVehicle(utm.easting_m, utm.northing_m, last_pose_.z(), frame->mount);
  if (ground_range_ && frame->nav && frame->nav->altitude_m > 0) {
    pose.height_m = std::max(0.0, frame->nav->altitude_m - frame->mount.lever_z_m);
  }
  last_record_ = RegistrationRecord{};
  last_record_.ping_id = frame->ping_id;
  last_record_.method = config_.mosaic().registration();
  last_record_.mode = "navigation";
  const GridRaster raster = Place(*frame, pose);
  last_record_.offset_east_m = offset_m_.x();
  last_record_.offset_north_m = offset_m_.y();
  const PartialPolicy::Action act =
      partial_policy_.OnFrame(last_pose_.x(), last_pose_.y(), last_pose_.z());
  if (act.publish_before && partial_frames_ > 0) PublishPartial(now_s, out);
  const uint64_t refused_before = mosaic_.tiles_refused() + partial_.tiles_refused();
  mosaic_.AddRaster(raster.col0, raster.row0, raster.values, raster.mask);
  if (act.add) {
    partial_.AddRaster(raster.col0, raster.row0, raster.values, raster.mask);
    partial_sonar_en_.push_back({pose.easting_m + offset_m_.x(), pose.northing_m + offset_m_.y()});
    if (partial_frames_ == 0) {
      partial_first_frame_ = frame->ping_id;
      partial_start_s_ = now_s;
    }
    ++partial_frames_;
    partial_last_frame_ = frame->ping_id;
    partial_end_s_ = now_s;
  }
  if (mosaic_.tiles_refused() + partial_.tiles_refused() > refused_before) {
    ++counters_.frames_clipped;
    if (uint64_t held = 0; clipped_log_.Allow(now_s, &held)) {
      spdlog::error(
          "ping {}: the mosaic is full ({} tiles, mosaic.max_mosaic_mb {}; a partial at most {} "
          "tiles): its cells beyond are dropped ({} pings clipped so far){}",
          frame->ping_id, mosaic_.tile_count(), config_.mosaic().max_mosaic_mb(),
          partial_.max_tiles(), counters_.frames_clipped, SuppressedNote(held));
    }
  }
  last_frame_ = frame->ping_id;
  last_frame_s_ = now_s;
  ++counters_.frames_processed;

  // Second looks this ping finished.
  for (uint64_t id : executor_.Poll()) SendExecuted(id, now_s, out);
  if (sim_ && sim_->done()) {
    // The simulator knows its last ping: finish now rather than on the next tick.
    FinishMission(now_s, out);
  } else if (act.publish_after) {
    PublishPartial(now_s, out);
  }
  return true;
}

void Vehicle::UpdateCorrection(const std::optional<NavSample>& nav,
                               const Eigen::Vector2d* shift_m) {
  const bool dgps = nav && nav->source == NavSource::kDgps;
  const double nav_sigma_m = nav ? nav->position_stddev_m : 0.0;
  if (shift_m) {
    // auto on an absolute fix (DGPS, white errors) weighs the correlation against it by their
    // variances. Dead reckoning's error persists from ping to ping, and the mosaic the
    // correlation matches is anchored where the first pings were: it takes it in full.
    double gain = 1.0;
    const double sigma_reg = config_.mosaic().auto_registration_sigma_m();
    // A jump of the fix, or a correction to one held, is no white noise: taken in full.
    if (method_ == Method::kAuto && sigma_reg > 0 && dgps && nav_sigma_m > 0 && !jump_shift_ &&
        !holding_jump_) {
      const double var_nav = nav_sigma_m * nav_sigma_m;
      gain = var_nav / (var_nav + sigma_reg * sigma_reg);
    }
    offset_m_ += gain * *shift_m;
    if (jump_shift_) {
      holding_jump_ = true;
      jump_seen_s_ = frame_time_s_;
    }
  } else if (method_ == Method::kAuto && dgps) {
    // An absolute fix each ping: a correction made on earlier pings says nothing of this
    // one's error (dead reckoning, whose error persists, keeps it). A jump of the fix that
    // correlation caught lasts until the fix moves again.
    if (!holding_jump_ || nav_stepped_ ||
        frame_time_s_ - jump_seen_s_ >= config_.nav_filter().reacquire_s()) {
      offset_m_.setZero();
      holding_jump_ = false;
    }
  }
  const double sigmas = config_.mosaic().auto_max_correction_sigmas();
  if (method_ == Method::kAuto && sigmas > 0 && nav && !dgps && nav_sigma_m > 0) {
    // Dead reckoning's truth lies within a few of its sigmas: so does the correction. (A DGPS
    // fix's sigma says nothing of its jumps, which correlation is there to catch.)
    const double bound = sigmas * nav_sigma_m;
    if (offset_m_.norm() > bound) {
      offset_m_ *= bound / offset_m_.norm();
      if (last_record_.why.empty()) last_record_.why = "correction bounded by navigation";
    }
  }
}

void Vehicle::NoteNavigationStep(const Eigen::Vector2d& position) {
  // A step: this ping's motion differs from the vehicle's smooth motion (an average of the
  // motions that were no steps) by a jump's size: the fix jumped, or came back.
  const double jump_m = config_.mosaic().auto_jump_m() > 0 ? config_.mosaic().auto_jump_m()
                                                           : config_.nav_filter().tolerance_m();
  const Eigen::Vector2d motion = position - last_nav_;
  nav_stepped_ = nav_pings_ >= 2 && (motion - smooth_motion_).norm() >= jump_m;
  if (nav_stepped_) {
    nav_step_m_ = motion - smooth_motion_;
    nav_step_s_ = frame_time_s_;
  } else if (nav_pings_ == 1) {
    smooth_motion_ = motion;
  } else if (nav_pings_ >= 2) {
    smooth_motion_ += 0.3 * (motion - smooth_motion_);
  }
  last_nav_ = position;
  ++nav_pings_;
}

GridRaster Vehicle::Place(const SonarFrame& frame, const SonarPose2d& pose) {
  auto corrected = [&] {
    SonarPose2d p = pose;
    p.easting_m += offset_m_.x();
    p.northing_m += offset_m_.y();
    return p;
  };
  if (method_ == Method::kNavOnly) {
    last_record_.why = "nav_only";
    return projector_.Project(frame, corrected());
  }
  if (mosaic_.Bounds().empty()) {
    GridRaster raster = projector_.Project(frame, corrected());
    last_record_.why =
        raster.values.empty() ? "nothing projected" : "first ping: no mosaic to match";
    return raster;
  }
  const SonarPose2d guess = corrected();
  std::optional<CellBox> clip;
  if (const auto footprint = projector_.FootprintOf(frame, guess)) {
    clip = RegistrationClip(*footprint, MakeRegistrationOptions());
  }
  GridRaster probe =
      clip ? projector_.Project(frame, guess, *clip) : projector_.Project(frame, guess);
  if (probe.values.empty()) {
    last_record_.why = "nothing projected";
    return clip ? projector_.Project(frame, guess) : probe;
  }
  const Eigen::Vector2d used = offset_m_;
  Eigen::Vector2d shift_m;
  dead_reckoning_ = frame.nav && frame.nav->source != NavSource::kDgps;
  const bool registered = Register(probe, &shift_m);
  UpdateCorrection(frame.nav, registered ? &shift_m : nullptr);
  if (!clip) {
    // The whole frame was projected to register: keep it when it stays, or moves by whole cells.
    const Eigen::Vector2d change_cells = (offset_m_ - used) / mosaic_.cell_m();
    if (offset_m_ == used ||
        ShiftRasterByWholeCells(change_cells.x(), -change_cells.y(),
                                config_.mosaic().max_shift_residual_cells(), &probe)) {
      return probe;
    }
  }
  return projector_.Project(frame, corrected());
}

RegistrationOptions Vehicle::MakeRegistrationOptions() const {
  const auto& mc = config_.mosaic();
  RegistrationOptions options;
  options.search_radius_cells = static_cast<int>(mc.search_radius_cells());
  options.patch_cells = static_cast<int>(mc.patch_cells());
  options.clip_sigmas = mc.ncc_clip_sigmas();
  options.decimation = static_cast<int>(mc.registration_decimation());
  return options;
}

bool Vehicle::Register(const GridRaster& raster, Eigen::Vector2d* shift_m) {
  const auto& mc = config_.mosaic();
  int r = static_cast<int>(mc.search_radius_cells());
  RegistrationOptions options = MakeRegistrationOptions();
  auto correlate = [&](int radius) {
    options.search_radius_cells = radius;
    return RegisterOnMosaic(mosaic_, raster,
                            method_ == Method::kPhase ? Matcher::kPhase : Matcher::kNcc, options);
  };
  RegistrationResult rr = correlate(r);
  if (method_ == Method::kAuto && rr.on_border) {
    // The navigation may have jumped further than the window: look three times as far once.
    r *= 3;
    rr = correlate(r);
  }
  bool use = rr.ok;
  jump_shift_ = false;
  const double shift_cells = std::hypot(rr.dx_cells, rr.dy_cells);
  // Dead reckoning's error grows by far less than a cell per ping: a peak next to its guess is
  // the right one, whatever the surface holds further away.
  const bool tracking = method_ == Method::kAuto && dead_reckoning_ && rr.ok &&
                        mc.auto_track_cells() > 0 && shift_cells <= mc.auto_track_cells() &&
                        rr.peak >= options.min_ncc_peak && rr.texture >= options.min_texture;
  if (tracking) {
    rr.reliable = true;
    auto_correlating_ = true;
    auto_streak_ = 0;
  } else if (method_ == Method::kAuto) {
    const bool ncc_reliable = rr.ok && rr.reliable;
    // A second opinion from the other matcher; the NCC's shift is kept when both agree.
    if (rr.ok && rr.reliable) {
      const RegistrationResult pr = RegisterOnMosaic(mosaic_, raster, Matcher::kPhase, options);
      const double gap = std::hypot(pr.dx_cells - rr.dx_cells, pr.dy_cells - rr.dy_cells);
      const double agree = std::max(mc.auto_agree_cells(), mc.auto_agree_fraction() * shift_cells);
      if (!pr.ok || !pr.reliable) {
        rr.reliable = false;
        rr.why = "phase correlation disagrees: " + pr.why;
      } else if (gap > agree) {
        rr.reliable = false;
        rr.why =
            "NCC and phase correlation disagree by " + Num(std::round(gap * 10) / 10) + " cells";
      } else {
        const double ratio = mc.auto_ridge_curvature_ratio();
        if (ratio > 0 && rr.strong_curvature > 0 &&
            rr.weak_curvature < ratio * rr.strong_curvature) {
          // A ridge: only the shift across it is known; along it, keep navigation.
          const double along = rr.dx_cells * rr.strong_axis_x + rr.dy_cells * rr.strong_axis_y;
          rr.dx_cells = along * rr.strong_axis_x;
          rr.dy_cells = along * rr.strong_axis_y;
        }
      }
    }
    // Switch mode only after `hysteresis` pings that all say the other mode is right.
    const bool says_correlate = rr.ok && rr.reliable;
    auto_streak_ = says_correlate != auto_correlating_ ? auto_streak_ + 1 : 0;
    if (auto_streak_ >= static_cast<int>(mc.auto_hysteresis_frames())) {
      auto_correlating_ = says_correlate;
      auto_streak_ = 0;
    }
    use = auto_correlating_ && rr.ok && rr.reliable;
    if (!dead_reckoning_ && mc.auto_jump_m() > 0 && ncc_reliable) {
      // A DGPS jump, taken now: both matchers see the fix displaced by metres, or the NCC
      // undoes a step the fix itself just made.
      const double cell = mosaic_.cell_m();
      const Eigen::Vector2d shift(rr.dx_cells * cell, -rr.dy_cells * cell);
      const bool both = rr.reliable && shift.norm() >= mc.auto_jump_m();
      const double tolerance =
          std::max(mc.auto_agree_cells() * cell, mc.auto_agree_fraction() * nav_step_m_.norm());
      const bool undoes_step = nav_step_s_ >= 0 && nav_step_m_.norm() >= mc.auto_jump_m() &&
                               frame_time_s_ - nav_step_s_ < config_.nav_filter().reacquire_s() &&
                               (offset_m_ + shift + nav_step_m_).norm() <= tolerance;
      if (both || undoes_step) {
        use = true;
        jump_shift_ = true;
        rr.reliable = true;
      }
    }
  }
  RegistrationRecord& rec = last_record_;
  rec.attempted = true;
  rec.shift_east_m = rr.dx_cells * mosaic_.cell_m();
  rec.shift_north_m = -rr.dy_cells * mosaic_.cell_m();
  rec.peak = rr.peak;
  rec.distinctness = rr.distinctness;
  rec.texture = rr.texture;
  rec.mode = use ? "correlation" : "navigation";
  if (use) {
    rec.why = jump_shift_ ? "a jump of the fix, taken at once" : "";
  } else if (!rr.ok) {
    rec.why = rr.why;
  } else if (!rr.reliable) {
    rec.why = rr.why + (auto_correlating_ ? "" : " (auto: on navigation)");
  } else {
    rec.why = "auto: on navigation until " + std::to_string(mc.auto_hysteresis_frames()) +
              " reliable pings in a row";
  }
  if (!use) {
    ++counters_.registration_skipped;
    return false;
  }
  ++counters_.registered;
  // The result is in cells, x east and y south.
  *shift_m = {rr.dx_cells * mosaic_.cell_m(), -rr.dy_cells * mosaic_.cell_m()};
  return true;
}

std::vector<wire::Detection> Vehicle::DetectOn(const AtrImage& image,
                                               std::span<const Eigen::Vector2d> sonar_en,
                                               bool* near_expected) {
  *near_expected = false;
  std::vector<wire::Detection> out;
  if (!detector_ || image.values.empty()) return out;
  std::vector<Detection> found = detector_->Detect(image, sonar_en);
  if (!expected_.empty()) {
    const auto& a = config_.atr();
    const TargetSearchOptions search{a.expected_target_radius_m(), a.max_broadside_deviation_deg()};
    for (const TargetDetection& near :
         DetectNearTargets(*detector_, image, expected_, sonar_en, search)) {
      *near_expected = true;
      // One the whole-image cut left out still goes with the partial.
      const bool listed = std::any_of(found.begin(), found.end(), [&](const Detection& d) {
        return std::hypot(d.easting_m - near.detection.easting_m,
                          d.northing_m - near.detection.northing_m) < 1e-6;
      });
      if (!listed) found.push_back(near.detection);
    }
  }
  for (const Detection& d : found) {
    wire::Detection w;
    w.set_id(next_detection_id_++);
    const Eigen::Vector2d xy = frame_.UtmToLocal(d.easting_m, d.northing_m);
    w.set_x_m(xy.x());
    w.set_y_m(xy.y());
    if (auto ll = frame_.ToLatLon(xy); ll.ok()) {
      w.set_lat_deg(ll->lat_deg);
      w.set_lon_deg(ll->lon_deg);
    }
    w.set_length_m(d.length_m);
    w.set_width_m(d.width_m);
    w.set_orientation_deg(d.orientation_deg);
    w.set_mean_echo(d.mean_echo);
    w.set_score(Confidence(d.score));
    out.push_back(std::move(w));
  }
  return out;
}

PartialEncodeOptions Vehicle::EncodeOptions(int quality, int scale) const {
  const auto& pc = config_.partials();
  PartialEncodeOptions o;
  o.codec = codec_;
  o.quality = quality;
  o.scale = std::max(1, scale);
  o.fill_uncovered = pc.fill_uncovered();
  o.mask_zstd_level = static_cast<int>(pc.mask_zstd_level());
  return o;
}

void Vehicle::NoteSent(double now_s, const Outbox& out, size_t first) {
  double added = 0;
  for (size_t i = first; i < out.size(); ++i) added += static_cast<double>(out[i].size());
  backlog_bytes_ = link_backlog_bytes(now_s) + added;
  backlog_at_s_ = now_s;
}

void Vehicle::SetLinkBacklog(double now_s, uint64_t bytes) {
  backlog_bytes_ = static_cast<double>(bytes);
  backlog_at_s_ = now_s;
}

double Vehicle::link_backlog_bytes(double now_s) const {
  const auto& lb = config_.link_budget();
  const double drained =
      lb.bitrate_bps() * lb.efficiency() / 8.0 * std::max(0.0, now_s - backlog_at_s_);
  return lb.bitrate_bps() > 0 ? std::max(0.0, backlog_bytes_ - drained) : backlog_bytes_;
}

Status Vehicle::EncodeWithinBudget(const cv::Mat& values, const cv::Mat& alpha, const CellBox& box,
                                   const std::vector<wire::Detection>& detections, double now_s,
                                   wire::PartialMosaic* pm, std::string* note) {
  const auto& pc = config_.partials();
  const auto& lb = config_.link_budget();
  // Only the detections' surroundings: the rest stays in the summary's count.
  auto crop_around = [&](double margin) {
    std::vector<GridPoint> points;
    for (const wire::Detection& d : detections) {
      const geo::UtmCoord u = frame_.LocalToUtm({d.x_m(), d.y_m()});
      points.push_back({u.easting_m, u.northing_m});
    }
    return BoxAround(partial_, points, margin).Intersect(box);
  };
  const int base_scale = static_cast<int>(std::max<uint32_t>(1, pc.scale()));
  PartialEncodeOptions options = EncodeOptions(static_cast<int>(quality_), base_scale);
  if (pc.crop_margin_m() > 0 && !detections.empty()) options.crop = crop_around(pc.crop_margin_m());
  if (Status s = EncodePartialImage(values, alpha, box, partial_.cell_m(), zone_, options, pm);
      !s.ok() || lb.bitrate_bps() <= 0) {
    return s;
  }
  // The envelope around the image: its header, the partial's fields and the detections.
  double extra = 96;
  for (const wire::Detection& d : detections) extra += static_cast<double>(d.ByteSizeLong()) + 3;
  const double rate = lb.bitrate_bps() * lb.efficiency() / 8.0;  // Application bytes a second.
  const double budget = rate * lb.deadline_s() - link_backlog_bytes(now_s);
  auto size_of = [&](const wire::PartialMosaic& m) {
    return static_cast<double>(m.ByteSizeLong()) + extra;
  };
  auto arrival_s = [&](const wire::PartialMosaic& m) {
    return (link_backlog_bytes(now_s) + size_of(m)) / rate;
  };
  if (size_of(*pm) <= budget) return Status::Ok();
  // Coarser quality first, then coarser cells, then the crop: the smallest candidate that fits,
  // or the smallest of all.
  wire::PartialMosaic best = *pm;
  std::string best_note;
  auto consider = [&](const PartialEncodeOptions& o, const std::string& what) -> bool {
    wire::PartialMosaic candidate;
    if (!EncodePartialImage(values, alpha, box, partial_.cell_m(), zone_, o, &candidate).ok()) {
      return false;
    }
    if (size_of(candidate) < size_of(best)) {
      best = std::move(candidate);
      best_note = what;
    }
    return size_of(best) <= budget;
  };
  const int min_quality = static_cast<int>(std::min<uint32_t>(lb.min_quality(), quality_));
  bool fits = false;
  // Half the quality at most before coarser cells; min_quality only at the coarsest.
  const int max_scale = static_cast<int>(lb.max_scale());
  for (int scale = base_scale; !fits && scale <= max_scale; scale *= 2) {
    const int floor_quality =
        scale * 2 > max_scale
            ? min_quality
            : std::max(min_quality, static_cast<int>(std::lround(0.5 * quality_)));
    for (double q = static_cast<double>(quality_); !fits; q *= 0.8) {
      const int quality = std::max(floor_quality, static_cast<int>(std::lround(q)));
      if (scale == base_scale && quality == static_cast<int>(quality_)) {
        if (quality <= floor_quality) break;
        continue;
      }
      PartialEncodeOptions o = options;
      o.quality = quality;
      o.scale = scale;
      fits = consider(o, "quality " + std::to_string(quality) + ", scale " + std::to_string(scale));
      if (quality <= floor_quality) break;
    }
  }
  if (!fits && lb.crop_margin_m() > 0 && !detections.empty()) {
    PartialEncodeOptions o = options;
    o.quality = min_quality;
    o.scale = static_cast<int>(std::max<uint32_t>(lb.max_scale(), 1));
    o.crop = crop_around(lb.crop_margin_m());
    fits = consider(o, "quality " + std::to_string(o.quality) + ", scale " +
                           std::to_string(o.scale) + ", cropped to the detections");
  }
  *pm = std::move(best);
  if (!best_note.empty()) ++counters_.partials_adapted;
  if (!fits) ++counters_.partials_over_budget;
  char eta[64];
  std::snprintf(eta, sizeof(eta), "%.0f s", arrival_s(*pm));
  *note = best_note.empty() ? std::string(", over the link budget") : ", link budget: " + best_note;
  *note +=
      fits ? std::string(", due in ") + eta
           : std::string(", still late: due in ") + eta + " against " + Num(lb.deadline_s()) + " s";
  return Status::Ok();
}

void Vehicle::PublishPartial(double now_s, Outbox* out) {
  const CellBox box = partial_.Bounds();
  if (!box.empty()) {
    cv::Mat values, alpha;
    partial_.Render(box, &values, &alpha);
    bool near_expected = false;
    std::vector<wire::Detection> detections = DetectOn(
        {values, alpha, box.col0, box.row0, partial_.cell_m()}, partial_sonar_en_, &near_expected);
    counters_.objects_detected += detections.size();
    const bool send =
        !detector_ || send_threshold_ == 0 || near_expected || detections.size() >= send_threshold_;
    if (!send) {
      wire::PartialSummary ps;
      ps.set_id(next_partial_id_++);
      ps.set_vehicle_id(config_.vehicle_id());
      ps.set_first_frame(partial_first_frame_);
      ps.set_last_frame(partial_last_frame_);
      ps.set_start_time_s(partial_start_s_);
      ps.set_end_time_s(partial_end_s_);
      ps.set_frame_count(partial_frames_);
      ps.set_object_count(static_cast<uint32_t>(detections.size()));
      ps.set_covered_m2(static_cast<double>(cv::countNonZero(alpha)) * partial_.cell_m() *
                        partial_.cell_m());
      wire::GeoBox* gb = ps.mutable_box();
      bool first = true;
      for (int64_t col : {box.col0, box.col1}) {
        for (int64_t row : {box.row0, box.row1}) {
          const Eigen::Vector2d xy =
              frame_.UtmToLocal(static_cast<double>(col) * partial_.cell_m(),
                                -static_cast<double>(row) * partial_.cell_m());
          const auto ll = frame_.ToLatLon(xy);
          if (!ll.ok()) continue;
          if (first || ll->lat_deg < gb->min_lat_deg()) gb->set_min_lat_deg(ll->lat_deg);
          if (first || ll->lat_deg > gb->max_lat_deg()) gb->set_max_lat_deg(ll->lat_deg);
          if (first || ll->lon_deg < gb->min_lon_deg()) gb->set_min_lon_deg(ll->lon_deg);
          if (first || ll->lon_deg > gb->max_lon_deg()) gb->set_max_lon_deg(ll->lon_deg);
          first = false;
        }
      }
      *ps.mutable_vehicle_pose() = CurrentPose(now_s);
      out->push_back(Envelope(wire::KIND_PARTIAL_SUMMARY, now_s, ps));
      ++counters_.partial_summaries_sent;
      spdlog::info(
          "partial {}: frames {}..{}, {} object(s) below the send threshold {}: summary, {} bytes",
          ps.id(), ps.first_frame(), ps.last_frame(), ps.object_count(), send_threshold_,
          out->back().size());
    } else {
      wire::PartialMosaic pm;
      std::string budget_note;
      if (Status s = EncodeWithinBudget(values, alpha, box, detections, now_s, &pm, &budget_note);
          !s.ok()) {
        spdlog::error("partial mosaic {} not published: {}", next_partial_id_, s.message());
      } else {
        pm.set_id(next_partial_id_++);
        pm.set_vehicle_id(config_.vehicle_id());
        pm.set_first_frame(partial_first_frame_);
        pm.set_last_frame(partial_last_frame_);
        pm.set_start_time_s(partial_start_s_);
        pm.set_end_time_s(partial_end_s_);
        pm.set_frame_count(partial_frames_);
        *pm.mutable_vehicle_pose() = CurrentPose(now_s);
        for (wire::Detection& d : detections) {
          executor_.NoteReportedTarget(d.id(), {d.x_m(), d.y_m()});
          *pm.add_detections() = std::move(d);
        }
        out->push_back(Envelope(wire::KIND_PARTIAL_MOSAIC, now_s, pm));
        ++counters_.partial_mosaics_sent;
        counters_.detections_sent += pm.detections_size();
        counters_.partial_bytes_sent += out->back().size();
        spdlog::info("partial mosaic {}: frames {}..{}, {}x{} cells, {} detection(s){}, {} bytes{}",
                     pm.id(), pm.first_frame(), pm.last_frame(), pm.width_cells(),
                     pm.height_cells(), pm.detections_size(),
                     near_expected ? " (near an expected target)" : "", out->back().size(),
                     budget_note);
      }
    }
  }
  partial_.Clear();
  partial_frames_ = 0;
  partial_sonar_en_.clear();
  if (policy_changed_) {
    RebuildPolicy();
    policy_changed_ = false;
  } else {
    partial_policy_.Reset();
  }
}

void Vehicle::HandleMessage(std::span<const uint8_t> bytes, double now_s, Outbox* out) {
  const size_t first = out->size();
  HandleEnvelope(bytes, now_s, out);
  NoteSent(now_s, *out, first);
}

void Vehicle::HandleEnvelope(std::span<const uint8_t> bytes, double now_s, Outbox* out) {
  auto env = ParseEnvelope(bytes);
  if (!env.ok()) {
    ++counters_.messages_bad;
    spdlog::warn("dropped a message from the link: {}", env.status().message());
    return;
  }
  if (env->destination_id() != config_.vehicle_id() || env->kind() != wire::KIND_COMMAND) {
    ++counters_.messages_ignored;
    spdlog::debug("ignored {} for vehicle {}", KindName(env->kind()), env->destination_id());
    return;
  }
  wire::Command command;
  if (Status s = ParsePayload(*env, &command); !s.ok()) {
    ++counters_.messages_bad;
    spdlog::warn("dropped a message from the link: {}", s.message());
    return;
  }
  HandleCommand(command, now_s, out);
}

void Vehicle::HandleCommand(const wire::Command& command, double now_s, Outbox* out) {
  if (const auto it = acks_.find(command.id()); it != acks_.end()) {
    // Executed once; a repeat (the vessel retried) gets the latest answer again.
    ++counters_.commands_duplicate;
    SendAck(it->second, now_s, out);
    return;
  }
  ++counters_.commands_received;
  wire::CommandAck ack = Decide(command, now_s, out);
  if (ack.result() == wire::CommandAck::ACCEPTED) {
    ++counters_.commands_accepted;
    if (ack.executed()) ++counters_.commands_executed;
    spdlog::info("command {} accepted{}", command.id(),
                 ack.reason().empty() ? "" : ": " + ack.reason());
  } else {
    ++counters_.commands_rejected;
    spdlog::warn("command {} rejected: {}", command.id(), ack.reason());
  }
  if (command.id() != 0) acks_[command.id()] = ack;
  SendAck(ack, now_s, out);
}

wire::CommandAck Vehicle::Decide(const wire::Command& c, double now_s, Outbox* out) {
  const auto& limits = config_.limits();
  if (c.id() == 0) return Ack(0, false, "command id 0 is reserved; number commands from 1");
  switch (c.action_case()) {
    case wire::Command::kSetRange: {
      const double r = c.set_range().range_m();
      if (!(r >= limits.min_range_m() && r <= limits.max_range_m())) {
        return Ack(c.id(), false,
                   "range_m " + Num(r) + " is outside the sonar's " + Num(limits.min_range_m()) +
                       ".." + Num(limits.max_range_m()) + " m");
      }
      if (Status st = source_->SetRange(r); !st.ok()) return Ack(c.id(), false, st.message());
      if (source_done_) return Ack(c.id(), true, "mission complete: set for later pings", true);
      awaiting_next_ping_.push_back(c.id());
      return Ack(c.id(), true, "from the next ping");
    }
    case wire::Command::kSetTilt: {
      const double t = c.set_tilt().tilt_deg();
      if (!(t >= limits.min_tilt_deg() && t <= limits.max_tilt_deg())) {
        return Ack(c.id(), false,
                   "tilt_deg " + Num(t) + " is outside the sonar's " + Num(limits.min_tilt_deg()) +
                       ".." + Num(limits.max_tilt_deg()) + " deg");
      }
      if (Status st = source_->SetTilt(t); !st.ok()) return Ack(c.id(), false, st.message());
      if (source_done_) return Ack(c.id(), true, "mission complete: set for later pings", true);
      awaiting_next_ping_.push_back(c.id());
      return Ack(c.id(), true, "from the next ping");
    }
    case wire::Command::kSetPublishing: {
      const auto& p = c.set_publishing();
      if (const auto [q_min, q_max] = QualityRange(codec_);
          p.has_quality() && q_max > 0 &&
          (p.quality() < static_cast<uint32_t>(q_min) ||
           p.quality() > static_cast<uint32_t>(q_max))) {
        return Ack(c.id(), false,
                   "quality " + std::to_string(p.quality()) + " is outside " +
                       GreyCodecName(codec_) + "'s " + std::to_string(q_min) + ".." +
                       std::to_string(q_max));
      }
      const auto& pc = config_.partials();
      if (p.has_every_frames() && p.every_frames() == 0 && !(pc.max_heading_span_deg() > 0) &&
          pc.gates_size() == 0) {
        return Ack(c.id(), false,
                   "every_frames 0 with no heading span or gate would never publish a partial");
      }
      if (p.has_every_frames() && p.every_frames() > 100000) {
        return Ack(c.id(), false,
                   "every_frames " + std::to_string(p.every_frames()) + " is more than 100000");
      }
      if (p.has_send_threshold() && !detector_) {
        return Ack(c.id(), false, "the ATR is off (atr.enabled false): every partial is sent");
      }
      std::string note;
      if (p.has_send_threshold()) {
        send_threshold_ = p.send_threshold();
        note += " send_threshold " + std::to_string(send_threshold_);
      }
      if (p.has_quality()) {
        quality_ = p.quality();
        note += " quality " + std::to_string(quality_);
      }
      if (p.has_every_frames()) {
        config_.mutable_partials()->set_every_frames(p.every_frames());
        policy_changed_ = true;
        note += " every_frames " + std::to_string(p.every_frames());
      }
      if (note.empty()) return Ack(c.id(), false, "set_publishing sets nothing");
      // Threshold and quality apply to the partial being gathered; the frame count from the next.
      return Ack(c.id(), true, "from the next partial:" + note, true);
    }
    case wire::Command::kGoBack: {
      Result<std::string> note = executor_.GoBack(c.id(), c.go_back());
      if (!note.ok()) return Ack(c.id(), false, note.status().message());
      return Ack(c.id(), true, *note);
    }
    case wire::Command::kRequestDetail: {
      const auto& d = c.request_detail();
      const auto& b = d.box();
      if (!(b.min_lat_deg() < b.max_lat_deg() && b.min_lon_deg() < b.max_lon_deg())) {
        return Ack(c.id(), false,
                   "box needs min_lat_deg < max_lat_deg and min_lon_deg < max_lon_deg");
      }
      CellBox want;
      for (double lat : {b.min_lat_deg(), b.max_lat_deg()}) {
        for (double lon : {b.min_lon_deg(), b.max_lon_deg()}) {
          auto xy = frame_.ToLocal({lat, lon});
          if (!xy.ok()) return Ack(c.id(), false, "box corner: " + xy.status().message());
          const geo::UtmCoord u = frame_.LocalToUtm(xy.value());
          const int64_t col = mosaic_.ColOf(u.easting_m), row = mosaic_.RowOf(u.northing_m);
          want = want.Union({col, row, col + 1, row + 1});
        }
      }
      const CellBox box = want.Intersect(mosaic_.Bounds());
      if (box.empty()) return Ack(c.id(), false, "box is outside the mosaic");
      const double cell = d.cell_m() > 0 ? d.cell_m() : mosaic_.cell_m();
      if (!(cell <= kMaxDetailScale * mosaic_.cell_m())) {  // Also refuses an infinite cell.
        return Ack(c.id(), false,
                   "cell_m " + Num(cell) + " is more than " + Num(kMaxDetailScale) +
                       " times the mosaic's " + Num(mosaic_.cell_m()) + " m cell");
      }
      const int scale = std::max(1, static_cast<int>(std::lround(cell / mosaic_.cell_m())));
      const int64_t s = scale;
      const uint64_t cells = static_cast<uint64_t>(box.width()) * box.height() / (s * s);
      if (cells > kMaxDetailCells) {
        return Ack(c.id(), false,
                   "box holds " + std::to_string(cells) + " cells, more than " +
                       std::to_string(kMaxDetailCells) + "; ask a coarser cell_m");
      }
      // As EncodePartialImage renders it: grown to whole cells of the detail's grid.
      const uint64_t rendered =
          static_cast<uint64_t>(CeilDiv(box.col1, s) - FloorDiv(box.col0, s)) *
          static_cast<uint64_t>(CeilDiv(box.row1, s) - FloorDiv(box.row0, s)) * (s * s);
      if (rendered > kMaxDetailRenderedCells) {
        return Ack(c.id(), false,
                   "box needs " + std::to_string(rendered) + " mosaic cells rendered, more than " +
                       std::to_string(kMaxDetailRenderedCells) + "; ask a smaller box");
      }
      const auto [q_min, q_max] = QualityRange(codec_);
      if (d.quality() > 0 && q_max > 0 &&
          (d.quality() < static_cast<uint32_t>(q_min) ||
           d.quality() > static_cast<uint32_t>(q_max))) {
        return Ack(c.id(), false,
                   "quality " + std::to_string(d.quality()) + " is outside " +
                       GreyCodecName(codec_) + "'s " + std::to_string(q_min) + ".." +
                       std::to_string(q_max));
      }
      const int quality =
          d.quality() > 0 ? static_cast<int>(d.quality()) : static_cast<int>(quality_);
      wire::PartialMosaic pm;
      // At the mosaic's own cell the ATR reads the rendered box too, and its findings go along.
      cv::Mat values, alpha;
      if (scale == 1) mosaic_.Render(box, &values, &alpha);
      if (Status s = scale == 1 ? EncodePartialImage(values, alpha, box, mosaic_.cell_m(), zone_,
                                                     EncodeOptions(quality, scale), &pm)
                                : EncodePartialImage(mosaic_, box, zone_,
                                                     EncodeOptions(quality, scale), &pm);
          !s.ok()) {
        return Ack(c.id(), false, "detail mosaic: " + s.message());
      }
      pm.set_id(next_partial_id_++);
      pm.set_vehicle_id(config_.vehicle_id());
      pm.set_first_frame(0);
      pm.set_last_frame(last_frame_);
      pm.set_end_time_s(last_frame_s_);
      pm.set_frame_count(static_cast<uint32_t>(counters_.frames_processed));
      pm.set_detail(true);
      pm.set_request_command_id(c.id());
      if (scale == 1) {
        bool near_expected = false;
        for (wire::Detection& det :
             DetectOn({values, alpha, box.col0, box.row0, mosaic_.cell_m()},
                      {},  // The frames seen from anywhere: no shadow direction.
                      &near_expected)) {
          executor_.NoteReportedTarget(det.id(), {det.x_m(), det.y_m()});
          *pm.add_detections() = std::move(det);
        }
        counters_.detections_sent += pm.detections_size();
      }
      // The pose is the last ping's, stamped with its time: the detail depends on the ping the
      // request came after, not on when within that ping it arrived (a resumed mission's output
      // is the uninterrupted one's).
      *pm.mutable_vehicle_pose() = CurrentPose(last_frame_s_);
      out->push_back(Envelope(wire::KIND_PARTIAL_MOSAIC, now_s, pm));
      ++counters_.partial_mosaics_sent;
      counters_.partial_bytes_sent += out->back().size();
      std::string note =
          "detail mosaic " + std::to_string(pm.id()) + ": " + std::to_string(pm.width_cells()) +
          "x" + std::to_string(pm.height_cells()) + " cells of " + Num(pm.georef().cell_m()) + " m";
      if (d.cell_m() > 0 && d.cell_m() < mosaic_.cell_m()) note += " (the finest this mosaic has)";
      return Ack(c.id(), true, note, true);
    }
    case wire::Command::ACTION_NOT_SET:
      break;
  }
  return Ack(c.id(), false, "command has no action");
}

void Vehicle::SendAck(const wire::CommandAck& ack, double now_s, Outbox* out) {
  out->push_back(Envelope(wire::KIND_COMMAND_ACK, now_s, ack));
}

void Vehicle::SendExecuted(uint64_t id, double now_s, Outbox* out) {
  wire::CommandAck& ack = acks_[id];
  ack.set_executed(true);
  ++counters_.commands_executed;
  SendAck(ack, now_s, out);
}

void Vehicle::FinishMission(double now_s, Outbox* out) {
  source_done_ = true;
  executor_.Complete();
  if (partial_frames_ > 0) PublishPartial(now_s, out);
  spdlog::info("mission complete after {} pings", counters_.frames_processed);
}

std::vector<uint8_t> Vehicle::MakeStatus(double now_s, uint64_t backlog_bytes,
                                         uint32_t backlog_messages) {
  wire::VehicleStatus st;
  *st.mutable_pose() = CurrentPose(now_s);
  st.set_speed_mps(sim_ ? sim_->speed_mps() : 0.0);
  switch (executor_.phase()) {
    case MissionPhase::kSecondLook:
    case MissionPhase::kReturning:
      st.set_mission_state(wire::MISSION_GOING_BACK);
      break;
    case MissionPhase::kComplete:
      st.set_mission_state(wire::MISSION_COMPLETE);
      break;
    case MissionPhase::kSurveying:
      st.set_mission_state(counters_.frames_processed == 0 ? wire::MISSION_STARTING
                                                           : wire::MISSION_SURVEYING);
      break;
  }
  st.set_sonar_range_m(range_m_);
  st.set_sonar_tilt_deg(tilt_deg_);
  st.set_queue_backlog_bytes(backlog_bytes);
  st.set_queue_backlog_messages(backlog_messages);
  st.set_frames_processed(counters_.frames_processed);
  st.set_partial_mosaics_sent(counters_.partial_mosaics_sent);
  return Envelope(wire::KIND_VEHICLE_STATUS, now_s, st);
}

std::vector<uint8_t> Vehicle::Envelope(wire::MessageKind kind, double now_s,
                                       const google::protobuf::MessageLite& payload) {
  ++counters_.messages_sent;
  return MakeEnvelope(config_.vehicle_id(), kVesselId, next_message_id_++, kind, now_s, payload);
}

wire::Pose Vehicle::CurrentPose(double now_s) const {
  wire::Pose p;
  const Eigen::Vector2d xy = position();
  p.set_x_m(xy.x());
  p.set_y_m(xy.y());
  if (auto ll = frame_.ToLatLon(xy); ll.ok()) {
    p.set_lat_deg(ll->lat_deg);
    p.set_lon_deg(ll->lon_deg);
  }
  p.set_heading_deg(last_pose_.z());
  if (sim_) p.set_altitude_m(sim_->true_pose().altitude_m);
  p.set_timestamp_s(now_s);
  return p;
}

}  // namespace fls::subsea
