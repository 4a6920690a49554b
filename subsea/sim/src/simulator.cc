#include "fls/sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <span>
#include <string>
#include <string_view>

namespace fls::sim {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr double kSeabedCellM = 0.05;
constexpr double kMaxSeabedCells = 60e6;  // 60 MB of seabed at most; coarser cells beyond.
// The layout SaveState writes; LoadState refuses any other.
constexpr uint32_t kStateVersion = 1;

// Mine-like shapes in turn: cylinder, truncated cone, sphere.
SeabedObject MineLike(uint32_t id, uint32_t n, double x, double y, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  SeabedObject o;
  o.id = id;
  o.mine_like = true;
  o.x_m = x;
  o.y_m = y;
  o.orientation_deg = std::floor(u(rng) * 180.0);
  switch (n % 3) {
    case 0:
      o.kind = ObjectKind::kCylinder;
      o.length_m = 2.0;
      o.width_m = 0.55;
      o.height_m = 0.55;
      o.reflectivity = 1.1;
      break;
    case 1:
      o.kind = ObjectKind::kTruncatedCone;
      o.length_m = o.width_m = 1.0;
      o.height_m = 0.7;
      o.reflectivity = 1.0;
      o.orientation_deg = 0;
      break;
    default:
      o.kind = ObjectKind::kSphere;
      o.length_m = o.width_m = 1.0;
      o.height_m = 1.0;
      o.reflectivity = 1.0;
      o.orientation_deg = 0;
  }
  return o;
}

SeabedObject Rock(uint32_t id, double x, double y, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  SeabedObject o;
  o.id = id;
  o.kind = ObjectKind::kRock;
  o.mine_like = false;
  o.x_m = x;
  o.y_m = y;
  o.length_m = 0.6 + 1.4 * u(rng);
  o.width_m = o.length_m * (0.5 + 0.5 * u(rng));
  o.height_m = 0.15 + 0.45 * u(rng);
  o.orientation_deg = std::floor(u(rng) * 180.0);
  o.reflectivity = 0.6 + 0.3 * u(rng);
  return o;
}

}  // namespace

Status ValidateSimulatorConfig(const config::SimulatorConfig& c) {
  auto bad = [](const std::string& m) { return Status::InvalidArgument(m); };
  if (auto p = ParsePattern(c.scenario()); !p.ok()) return bad("scenario: " + p.status().message());
  auto model = SonarModelByName(c.sonar());
  if (!model.ok()) return bad("sonar: " + model.status().message());
  if (auto s = ParseSeabedType(c.seabed()); !s.ok()) return bad("seabed: " + s.status().message());
  if (c.has_vehicle()) {
    if (auto v = ParseVehicleKind(c.vehicle()); !v.ok())
      return bad("vehicle: " + v.status().message());
  }
  if (c.frames() < 1) return bad("frames must be >= 1");
  if (c.has_ping_rate_hz() &&
      !(c.ping_rate_hz() > 0 && c.ping_rate_hz() <= model->max_ping_rate_hz)) {
    return bad("ping_rate_hz must be in (0, " + std::to_string(model->max_ping_rate_hz) + "] for " +
               c.sonar());
  }
  if (c.has_beams() && (c.beams() < 2 || c.beams() > 2048)) return bad("beams must be 2..2048");
  if (c.has_samples() && (c.samples() < 16 || c.samples() > 8192))
    return bad("samples must be 16..8192");
  if (c.has_range_m() &&
      !(c.range_m() >= model->min_range_m && c.range_m() <= model->max_range_m)) {
    return bad("range_m must be in " + std::to_string(model->min_range_m) + ".." +
               std::to_string(model->max_range_m) + " for " + c.sonar());
  }
  if (c.has_tilt_deg() && !(c.tilt_deg() >= 0 && c.tilt_deg() <= 60))
    return bad("tilt_deg must be 0..60");
  if (c.bits() != 8 && c.bits() != 16) return bad("bits must be 8 or 16");
  if (!(c.speed_mps() >= 0 && c.speed_mps() <= 10)) return bad("speed_mps must be 0..10");
  if (c.has_altitude_m() && !(c.altitude_m() > 0.5 && c.altitude_m() < 200))
    return bad("altitude_m must be in (0.5, 200)");
  if (c.has_heads() && (c.heads() < 1 || c.heads() > 12)) return bad("heads must be 1..12");
  if (c.has_pan_deg() && !(c.pan_deg() >= -180 && c.pan_deg() <= 180))
    return bad("pan_deg must be -180..180");
  if (!(c.insonification_variability() >= 0 && c.insonification_variability() <= 5)) {
    return bad("insonification_variability must be 0..5");
  }
  if (!(c.lane_length_m() > 0 && c.lane_spacing_m() > 0 && c.lanes() >= 1 &&
        c.circle_radius_m() > 0)) {
    return bad("lane_length_m, lane_spacing_m, circle_radius_m must be > 0 and lanes >= 1");
  }
  if (c.targets() > 200 || c.clutter() > 2000)
    return bad("at most 200 targets and 2000 clutter objects");
  if (c.target_kinds() != "mixed" && c.target_kinds() != "cylinders") {
    return bad("target_kinds '" + c.target_kinds() + "' is not mixed or cylinders");
  }
  return Status::Ok();
}

Result<std::unique_ptr<Simulator>> Simulator::Create(const config::SimulatorConfig& c,
                                                     const geo::LatLon& origin) {
  if (Status s = ValidateSimulatorConfig(c); !s.ok()) return s;
  auto frame = geo::LocalFrame::Create(origin);
  if (!frame.ok()) return frame.status().WithContext("mission origin");
  SonarModel model = SonarModelByName(c.sonar()).value();
  if (c.has_beams()) model.beams = static_cast<int>(c.beams());
  if (c.has_samples()) model.samples = static_cast<int>(c.samples());
  if (c.has_heads()) model.heads = static_cast<int>(c.heads());
  const Pattern pattern = ParsePattern(c.scenario()).value();
  const VehicleKind kind = c.has_vehicle()              ? ParseVehicleKind(c.vehicle()).value()
                           : pattern == Pattern::kCross ? VehicleKind::kRov
                                                        : VehicleKind::kAsv;
  const double height_m = c.has_altitude_m()          ? c.altitude_m()
                          : kind == VehicleKind::kAsv ? 5.0
                                                      : 3.0;
  const double range_m = c.has_range_m() ? c.range_m() : model.default_range_m;
  const double rate_hz = c.has_ping_rate_hz() ? c.ping_rate_hz() : model.default_ping_rate_hz;

  TrajectoryConfig t;
  t.pattern = pattern;
  t.speed_mps = pattern == Pattern::kStatic ? 0.0 : c.speed_mps();
  t.lane_length_m = c.lane_length_m();
  t.lane_spacing_m = c.lane_spacing_m();
  t.lanes = static_cast<int>(c.lanes());
  t.circle_radius_m = c.circle_radius_m();
  t.cross_arm_m = c.lane_length_m() / 2;
  t.heading_deg = 90.0;
  t.altitude_m = height_m;
  if (pattern == Pattern::kCircle) {
    // Start on the orbit's west point heading north: clockwise, the target to starboard.
    t.start_x_m = t.centre_x_m - t.circle_radius_m;
    t.heading_deg = 0.0;
  } else if (pattern == Pattern::kCross) {
    // Start at the beginning of the first pass, so the vehicle does not loop out first.
    t.start_x_m = t.centre_x_m - t.cross_arm_m * std::sin(t.heading_deg * kDegToRad);
    t.start_y_m = t.centre_y_m - t.cross_arm_m * std::cos(t.heading_deg * kDegToRad);
  }
  if (pattern == Pattern::kTransect) {
    t.lane_length_m = std::max(c.lane_length_m(), c.speed_mps() * c.frames() / rate_hz + 10.0);
  }

  if (Status s = t.Validate(); !s.ok()) return s.WithContext("trajectory");
  // A dry run of the planned route gives the area the seabed must cover.
  double x0 = 0, x1 = 0, y0 = 0, y1 = 0;
  std::vector<Eigen::Vector2d> path;
  {
    Trajectory dry(t);
    const double dt = std::max(0.2, 1.0 / rate_hz);
    const uint64_t steps = static_cast<uint64_t>(c.frames() / rate_hz / dt) + 2;
    x0 = x1 = dry.pose().x_m;
    y0 = y1 = dry.pose().y_m;
    for (uint64_t i = 0; i < steps; ++i) {
      const TruePose& p = dry.Step(dt);
      x0 = std::min(x0, p.x_m), x1 = std::max(x1, p.x_m);
      y0 = std::min(y0, p.y_m), y1 = std::max(y1, p.y_m);
      if (i % 10 == 0) path.emplace_back(p.x_m, p.y_m);
    }
    path.emplace_back(dry.pose().x_m, dry.pose().y_m);
  }
  const double margin = model.max_range_m + 20.0;
  double cell = kSeabedCellM;
  const double area = (x1 - x0 + 2 * margin) * (y1 - y0 + 2 * margin);
  if (area / (cell * cell) > kMaxSeabedCells) cell = std::sqrt(area / kMaxSeabedCells);
  SeabedMap seabed = SeabedMap::Generate(ParseSeabedType(c.seabed()).value(), x0 - margin,
                                         y0 - margin, x1 + margin, y1 + margin, cell, c.seed());

  // Objects: mine-like targets where the sonar will see them, and rocks as clutter.
  std::mt19937_64 rng(c.seed() * 0x9E3779B97F4A7C15ull + 17);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<SeabedObject> objects;
  uint32_t id = 1;
  auto far_from_all = [&](double x, double y, double min_m) {
    return std::all_of(objects.begin(), objects.end(), [&](const SeabedObject& o) {
      return std::hypot(o.x_m - x, o.y_m - y) >= min_m;
    });
  };
  const double swath_m = std::min(range_m * 0.6, 25.0);
  if (pattern == Pattern::kCircle || pattern == Pattern::kCross) {
    objects.push_back(MineLike(id++, 0, t.centre_x_m, t.centre_y_m, rng));
  } else if (pattern == Pattern::kStatic) {
    objects.push_back(MineLike(id++, 0, t.start_x_m + 0.45 * range_m, t.start_y_m + 1.0, rng));
  }
  for (uint32_t n = static_cast<uint32_t>(objects.size()), tries = 0;
       n < c.targets() && tries < 10000; ++tries) {
    const Eigen::Vector2d& p = path[static_cast<size_t>(u(rng) * path.size()) % path.size()];
    double x = 0, y = 0;
    if (pattern == Pattern::kLawnmower) {
      // A surveyed mine field: beside a lane the vehicle flies (east from x = 0, lanes stacked
      // south), between it and the next, so the forward-looking sonar passes over it; never
      // off the ends of the lanes, where the vehicle only turns.
      const double spacing = t.lane_spacing_m, length = t.lane_length_m;
      const double lane = std::round(-p.y() / spacing);
      if (std::abs(p.y() + lane * spacing) > 0.5 || p.x() < 0.15 * length ||
          p.x() > 0.85 * length) {
        continue;
      }
      const double side = u(rng) < 0.5 ? -1.0 : 1.0;
      x = p.x();
      y = -lane * spacing + side * (0.1 + 0.35 * u(rng)) * spacing;
    } else {
      const double a = u(rng) * 2 * std::numbers::pi, d = (0.3 + 0.7 * u(rng)) * swath_m;
      x = p.x() + d * std::cos(a);
      y = p.y() + d * std::sin(a);
    }
    if (!far_from_all(x, y, 8.0)) continue;
    objects.push_back(MineLike(id++, c.target_kinds() == "cylinders" ? 0 : n, x, y, rng));
    ++n;
  }
  for (uint32_t n = 0, tries = 0; n < c.clutter() && tries < 20000; ++tries) {
    const Eigen::Vector2d& p = path[static_cast<size_t>(u(rng) * path.size()) % path.size()];
    const double a = u(rng) * 2 * std::numbers::pi, d = u(rng) * range_m;
    const double x = p.x() + d * std::cos(a), y = p.y() + d * std::sin(a);
    if (!far_from_all(x, y, 4.0)) continue;
    objects.push_back(Rock(id++, x, y, rng));
    ++n;
  }

  NavErrorConfig nav = NavErrorConfig::For(kind);
  nav.seed = c.seed() * 7 + 3;
  if (c.has_ins_drift_mps()) nav.ins_drift_mps = c.ins_drift_mps();
  if (c.has_usbl_interval_s()) nav.usbl_interval_s = c.usbl_interval_s();
  if (c.has_random_jumps_per_hour()) nav.random_jumps_per_hour = c.random_jumps_per_hour();
  if (!c.nav_errors()) {
    // Measured = true: no noise, bias, jumps or drift.
    nav.position_noise_m = nav.heading_noise_deg = nav.heading_bias_deg = 0.0;
    nav.speed_noise_mps = nav.depth_noise_m = nav.altitude_noise_m = 0.0;
    nav.random_jumps_per_hour = 0.0;
    nav.ins_drift_mps = 0.0;
    nav.usbl_interval_s = 0.0;
  }
  if (c.dgps_jump_m() > 0) {
    const double mid_s = c.frames() / rate_hz / 2;
    nav.jumps.push_back({mid_s, 3.0, c.dgps_jump_m() * 0.8, c.dgps_jump_m() * 0.6});
  }
  auto sim = std::unique_ptr<Simulator>(new Simulator(
      c, std::move(frame.value()), model, t, nav, std::move(seabed), std::move(objects), height_m));
  sim->ping_rate_hz_ = rate_hz;
  sim->range_m_ = range_m;
  sim->tilt_deg_ = c.has_tilt_deg() ? c.tilt_deg() : model.default_tilt_deg;
  sim->pan_deg_ = c.has_pan_deg() ? c.pan_deg() : pattern == Pattern::kCircle ? 90.0 : 0.0;
  return sim;
}

Simulator::Simulator(const config::SimulatorConfig& config, geo::LocalFrame frame, SonarModel model,
                     TrajectoryConfig trajectory, NavErrorConfig nav, SeabedMap seabed,
                     std::vector<SeabedObject> objects, double height_m)
    : config_(config),
      frame_(std::move(frame)),
      model_(model),
      trajectory_(trajectory),
      nav_(std::move(nav)),
      seabed_(std::move(seabed)),
      objects_(std::move(objects)),
      renderer_(model_, model_.beams, model_.samples, static_cast<int>(config.bits()),
                config.seed(), InterferenceConfig{config.echosounder(), {}, 0.7, config.dvl(), {}},
                config.insonification_variability()),
      height_m_(height_m),
      ping_rate_hz_(model.default_ping_rate_hz),
      range_m_(model.default_range_m),
      tilt_deg_(model.default_tilt_deg) {}

std::string Simulator::Describe() const {
  return "simulator " + model_.name + " " + config_.scenario() + " seed " +
         std::to_string(config_.seed());
}

Status Simulator::SetRange(double range_m) {
  if (!(range_m >= model_.min_range_m && range_m <= model_.max_range_m)) {
    return Status::InvalidArgument("range_m " + std::to_string(range_m) + " is outside " +
                                   model_.name + "'s " + std::to_string(model_.min_range_m) + ".." +
                                   std::to_string(model_.max_range_m) + " m");
  }
  range_m_ = range_m;
  return Status::Ok();
}

Status Simulator::SetTilt(double tilt_deg) {
  if (!(tilt_deg >= 0 && tilt_deg <= 60)) {
    return Status::InvalidArgument("tilt_deg " + std::to_string(tilt_deg) + " is outside 0..60");
  }
  tilt_deg_ = tilt_deg;
  return Status::Ok();
}

std::optional<SonarFrame> Simulator::Next() {
  if (done()) return std::nullopt;
  if (next_ping_ > 0) trajectory_.Step(1.0 / ping_rate_hz_);
  const TruePose& truth = trajectory_.pose();

  SonarFrame f;
  f.ping_id = next_ping_;
  f.timestamp_s = truth.t_s;
  f.sonar_model = model_.name;
  f.bearings_deg = renderer_.bearings_deg();
  f.range_start_m = 0.0;
  f.range_resolution_m = range_m_ / renderer_.samples();
  f.sound_speed_mps = 1500.0;
  f.mount.tilt_deg = tilt_deg_;
  f.mount.pan_deg = pan_deg_;
  f.settings = {range_m_, 50.0, tilt_deg_};
  renderer_.Render(
      seabed_, objects_,
      {truth.x_m, truth.y_m, truth.heading_deg + pan_deg_, height_m_, range_m_, tilt_deg_},
      next_ping_, &f.image);
  NavSample nav = nav_.Measure(truth);
  if (auto ll = frame_.ToLatLon({nav.x_m, nav.y_m}); ll.ok()) {
    nav.lat_deg = ll->lat_deg;
    nav.lon_deg = ll->lon_deg;
  }
  f.nav = nav;

  nlohmann::json t = {
      {"ping_id", f.ping_id},
      {"t_s", truth.t_s},
      {"true", {{"x_m", truth.x_m}, {"y_m", truth.y_m}, {"heading_deg", truth.heading_deg}}},
      {"measured", {{"x_m", nav.x_m}, {"y_m", nav.y_m}, {"heading_deg", nav.heading_deg}}},
      {"nav_source", NavSourceName(nav.source)},
      {"range_m", range_m_},
      {"tilt_deg", tilt_deg_}};
  if (auto ll = frame_.ToLatLon({truth.x_m, truth.y_m}); ll.ok()) {
    t["true"]["lat"] = ll->lat_deg;
    t["true"]["lon"] = ll->lon_deg;
  }
  t["detour"] = trajectory_.on_detour();
  frames_truth_.push_back(std::move(t));
  if (trajectory_.on_detour() && detour_pings_ < kMaxDetourPings) ++detour_pings_;
  ++next_ping_;
  return f;
}

nlohmann::json Simulator::TruthJson() const {
  nlohmann::json targets = nlohmann::json::array();
  nlohmann::json clutter = nlohmann::json::array();
  for (const SeabedObject& o : objects_) {
    nlohmann::json j = {{"id", o.id},
                        {"kind", ObjectKindName(o.kind)},
                        {"x_m", o.x_m},
                        {"y_m", o.y_m},
                        {"length_m", o.length_m},
                        {"width_m", o.width_m},
                        {"height_m", o.height_m},
                        {"orientation_deg", o.orientation_deg}};
    if (auto ll = frame_.ToLatLon({o.x_m, o.y_m}); ll.ok()) {
      j["lat"] = ll->lat_deg;
      j["lon"] = ll->lon_deg;
    }
    (o.mine_like ? targets : clutter).push_back(std::move(j));
  }
  return {{"origin", {{"lat", frame_.origin().lat_deg}, {"lon", frame_.origin().lon_deg}}},
          {"targets", targets},
          {"clutter", clutter},
          {"sonar", model_.name},
          {"scenario", config_.scenario()},
          {"seabed", config_.seabed()},
          {"seed", config_.seed()},
          {"sonar_height_m", height_m_},
          {"interference",
           {{"echosounder", config_.echosounder()},
            {"echosounder_bearings_deg", renderer_.interference().echosounder_bearings_deg},
            {"dvl", config_.dvl()},
            {"dvl_bearings_deg", renderer_.interference().dvl_bearings_deg}}},
          {"frames", frames_truth_}};
}

void Simulator::SaveState(ByteWriter& w) const {
  w.U32(kStateVersion);
  w.String(model_.name);
  w.String(config_.scenario());
  w.U64(config_.seed());
  w.U32(static_cast<uint32_t>(renderer_.beams()));
  w.U32(static_cast<uint32_t>(renderer_.samples()));
  w.U64(next_ping_);
  w.U64(detour_pings_);
  w.F64(range_m_);
  w.F64(tilt_deg_);
  w.F64(pan_deg_);
  trajectory_.SaveState(w);
  nav_.SaveState(w);
  w.String(frames_truth_.dump());
}

bool Simulator::LoadState(ByteReader& r) {
  uint32_t version = 0;
  if (!r.U32(&version, "simulator state version")) return false;
  if (version != kStateVersion) {
    return r.FailAt(r.offset() - 4, "simulator state version " + std::to_string(version) +
                                        " is not " + std::to_string(kStateVersion));
  }
  const size_t identity_at = r.offset();
  std::string sonar, scenario;
  uint64_t seed = 0;
  uint32_t beams = 0, samples = 0;
  if (!r.String(&sonar, "simulator sonar") || !r.String(&scenario, "simulator scenario") ||
      !r.U64(&seed, "simulator seed") || !r.U32(&beams, "simulator beams") ||
      !r.U32(&samples, "simulator samples")) {
    return false;
  }
  if (sonar != model_.name || scenario != config_.scenario() || seed != config_.seed() ||
      beams != static_cast<uint32_t>(renderer_.beams()) ||
      samples != static_cast<uint32_t>(renderer_.samples())) {
    return r.FailAt(identity_at, "simulator state is for " + sonar + " " + std::to_string(beams) +
                                     "x" + std::to_string(samples) + " " + scenario + " seed " +
                                     std::to_string(seed) + ", not this " + Describe() +
                                     " (another config?)");
  }

  if (!r.U64(&next_ping_, "simulator pings made") ||
      !r.U64(&detour_pings_, "simulator detour pings")) {
    return false;
  }
  if (next_ping_ > config_.frames() + kMaxDetourPings ||
      detour_pings_ > std::min(next_ping_, kMaxDetourPings)) {
    return r.FailAt(r.offset() - 16, std::to_string(next_ping_) + " pings made with " +
                                         std::to_string(detour_pings_) +
                                         " on detours do not fit a mission of " +
                                         std::to_string(config_.frames()) + " frames");
  }
  // Through the setters, so a restored setting is checked as a commanded one.
  double range_m = 0.0, tilt_deg = 0.0;
  if (!r.F64(&range_m, "simulator range_m")) return false;
  if (Status s = SetRange(range_m); !s.ok()) return r.FailAt(r.offset() - 8, s.message());
  if (!r.F64(&tilt_deg, "simulator tilt_deg")) return false;
  if (Status s = SetTilt(tilt_deg); !s.ok()) return r.FailAt(r.offset() - 8, s.message());
  if (!r.F64(&pan_deg_, "simulator pan_deg")) return false;
  if (!(pan_deg_ >= -180.0 && pan_deg_ <= 180.0)) {
    return r.FailAt(r.offset() - 8,
                    "simulator pan_deg " + std::to_string(pan_deg_) + " is outside -180..180");
  }
  if (!trajectory_.LoadState(r) || !nav_.LoadState(r)) return false;

  std::string_view truth;
  {
    std::span<const uint8_t> bytes;
    if (!r.BytesView(&bytes, "simulator ground truth")) return false;
    truth = {reinterpret_cast<const char*>(bytes.data()), bytes.size()};
  }
  const size_t truth_at = r.offset() - truth.size();
  nlohmann::json frames =
      nlohmann::json::parse(truth.begin(), truth.end(), nullptr, /*allow_exceptions=*/false);
  if (frames.is_discarded() || !frames.is_array()) {
    return r.FailAt(truth_at, "simulator ground truth is not a JSON array");
  }
  if (frames.size() != next_ping_) {
    return r.FailAt(truth_at, "simulator ground truth holds " + std::to_string(frames.size()) +
                                  " frames, not the " + std::to_string(next_ping_) + " made");
  }
  frames_truth_ = std::move(frames);
  return true;
}

}  // namespace fls::sim
