#include "fls/subsea/mission_executor.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <utility>

#include "fls/common/byte_codec.h"
#include "fls/common/limits.h"
#include "fls/common/log.h"

namespace fls::subsea {
namespace {

constexpr double kPi = std::numbers::pi;
// A circle's corners are flown by when the turn's fillet passes this close to them (the
// trajectory flies over, and loops back through, a corner it would miss by more than 0.5 m).
constexpr double kCornerFilletTolM = 0.4;
constexpr int kMinCircleCorners = 12;
constexpr int kMaxCircleCorners = 100000;
constexpr uint32_t kMaxCircleLaps = 10;

constexpr std::array<std::pair<SecondLookPattern, std::string_view>, 2> kPatternNames = {{
    {SecondLookPattern::kCross, "cross"},
    {SecondLookPattern::kCircle, "circle"},
}};

using limits::Num;

// A distance to the metre, never in exponent notation.
std::string Metres(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.0f", v);
  return buf;
}

// `v` to one decimal, or to as many more (up to four) as it takes to stay above `below`.
std::string NumAbove(double v, double below) {
  char buf[32];
  for (int digits = 1; digits <= 4; ++digits) {
    std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
    if (std::strtod(buf, nullptr) > below) break;
  }
  return buf;
}

}  // namespace

Result<SecondLookPattern> ParseSecondLookPattern(std::string_view name) {
  for (const auto& [pattern, n] : kPatternNames) {
    if (n == name) return pattern;
  }
  return Status::InvalidArgument("second-look pattern '" + std::string(name) +
                                 "' is not cross or circle");
}

std::string_view SecondLookPatternName(SecondLookPattern pattern) {
  for (const auto& [p, n] : kPatternNames) {
    if (p == pattern) return n;
  }
  return "?";
}

std::string_view MissionPhaseName(MissionPhase phase) {
  switch (phase) {
    case MissionPhase::kSurveying:
      return "surveying";
    case MissionPhase::kSecondLook:
      return "second look";
    case MissionPhase::kReturning:
      return "returning";
    case MissionPhase::kComplete:
      return "complete";
  }
  return "?";
}

Status ValidateSecondLookConfig(const config::SecondLookConfig& c) {
  if (auto p = ParseSecondLookPattern(c.pattern()); !p.ok()) {
    return Status::InvalidArgument("second_look.pattern: " + p.status().message());
  }
  if (!(c.radius_m() > 0 && c.radius_m() <= MissionExecutor::kMaxRadiusM)) {
    return Status::InvalidArgument("second_look.radius_m " + Num(c.radius_m()) +
                                   " must be in (0, " + Num(MissionExecutor::kMaxRadiusM) + "]");
  }
  if (c.circle_laps() < 1 || c.circle_laps() > kMaxCircleLaps) {
    return Status::InvalidArgument("second_look.circle_laps " + std::to_string(c.circle_laps()) +
                                   " must be 1.." + std::to_string(kMaxCircleLaps));
  }
  return Status::Ok();
}

SecondLookOptions SecondLookOptionsFrom(const config::SecondLookConfig& c) {
  SecondLookOptions o;
  if (auto p = ParseSecondLookPattern(c.pattern()); p.ok()) o.pattern = *p;
  o.radius_m = c.radius_m();
  o.circle_laps = static_cast<int>(c.circle_laps());
  return o;
}

std::vector<Eigen::Vector2d> PlanSecondLook(SecondLookPattern pattern, Eigen::Vector2d centre,
                                            double radius_m, int laps, Eigen::Vector2d from,
                                            double turn_radius_m) {
  if (pattern == SecondLookPattern::kCross) {
    return {centre - Eigen::Vector2d(radius_m, 0.0), centre + Eigen::Vector2d(radius_m, 0.0),
            centre - Eigen::Vector2d(0.0, radius_m), centre + Eigen::Vector2d(0.0, radius_m)};
  }
  // The polygon's sides are tangent to the circle; a fillet of the turn radius at each corner
  // is tangent to both sides, so the path never dips inside the circle. Two fillets fit on a
  // side when radius >= turn radius: a hair more keeps rounding from making them overlap.
  const double r = std::max(radius_m, turn_radius_m * (1.0 + 1e-9));
  int corners = kMinCircleCorners;
  for (; corners < kMaxCircleCorners; ++corners) {
    const double excess = 1.0 / std::cos(kPi / corners) - 1.0;  // sec(half the turn) - 1.
    if (r * excess <= kCirclePathTolM && turn_radius_m * excess <= kCornerFilletTolM) break;
  }
  const double corner_m = r / std::cos(kPi / corners);
  const Eigen::Vector2d away = from - centre;
  const double start_rad = away.norm() > 1e-9 ? std::atan2(away.y(), away.x()) : kPi / 2.0;
  std::vector<Eigen::Vector2d> waypoints;
  waypoints.reserve(static_cast<size_t>(corners) * std::max(1, laps) + 1);
  for (int k = 0; k <= corners * std::max(1, laps); ++k) {
    const double a = start_rad - 2.0 * kPi * (k % corners) / corners;  // Clockwise.
    waypoints.push_back(centre + corner_m * Eigen::Vector2d(std::cos(a), std::sin(a)));
  }
  return waypoints;
}

MissionExecutor::MissionExecutor(std::unique_ptr<Helm> helm, geo::LocalFrame frame,
                                 SecondLookOptions options)
    : helm_(std::move(helm)), frame_(std::move(frame)), options_(options) {
  assert(helm_ != nullptr);
}

Result<std::string> MissionExecutor::GoBack(uint64_t command_id, const wire::GoBack& g) {
  auto reject = [](std::string why) { return Status::InvalidArgument(std::move(why)); };
  if (Status s = helm_->Steerable(); !s.ok()) return s;
  if (complete_) return Status::Unavailable("mission complete: no pings left for a second look");

  Eigen::Vector2d point;
  std::string what;
  if (g.has_target_id()) {
    const std::string id = std::to_string(g.target_id());
    if (g.lat_deg() != 0.0 || g.lon_deg() != 0.0) {
      return reject("go_back gives both target_id " + id +
                    " and lat_deg/lon_deg: give one or the other");
    }
    const auto it = targets_.find(g.target_id());
    if (it == targets_.end()) {
      return reject("unknown target " + id + ": this vehicle has reported no detection " + id);
    }
    point = it->second;
    what = " (target " + id + ")";
  } else {
    if (!std::isfinite(g.lat_deg()) || !std::isfinite(g.lon_deg())) {
      return reject("go_back lat_deg " + Num(g.lat_deg()) + ", lon_deg " + Num(g.lon_deg()) +
                    ": give finite numbers");
    }
    auto xy = frame_.ToLocal({g.lat_deg(), g.lon_deg()});
    if (!xy.ok()) return reject("go_back position: " + xy.status().message());
    point = *xy;
  }

  const double radius_m = g.radius_m() == 0.0 ? options_.radius_m : g.radius_m();
  if (!(radius_m > 0.0 && radius_m <= kMaxRadiusM)) {
    return reject("radius_m " + Num(g.radius_m()) + " must be in (0, " + Num(kMaxRadiusM) +
                  "] (0: the vehicle's default, " + Num(options_.radius_m) + " m)");
  }
  SecondLookPattern pattern = options_.pattern;
  switch (g.pattern()) {
    case wire::GoBack::PATTERN_DEFAULT:
      break;
    case wire::GoBack::CROSS:
      pattern = SecondLookPattern::kCross;
      break;
    case wire::GoBack::CIRCLE:
      pattern = SecondLookPattern::kCircle;
      break;
    default:
      return reject("pattern " + std::to_string(static_cast<int>(g.pattern())) +
                    " is not PATTERN_DEFAULT, CROSS or CIRCLE");
  }
  const Eigen::Vector2d here = helm_->position_m();
  const double distance_m = (point - here).norm();
  if (distance_m > kMaxDistanceM) {
    return reject("go_back point is " + Metres(distance_m) + " m away, more than " +
                  Num(kMaxDistanceM) + " m");
  }
  const double turn_m = helm_->turn_radius_m();
  if (pattern == SecondLookPattern::kCircle && radius_m < turn_m) {
    return reject("circle radius " + Num(radius_m) + " m is tighter than the vehicle's " +
                  NumAbove(turn_m, radius_m) + " m turn radius");
  }

  const int laps = options_.circle_laps;
  const uint64_t detour =
      helm_->FlyDetour(PlanSecondLook(pattern, point, radius_m, laps, here, turn_m));
  detour_to_command_[detour] = command_id;
  std::string note =
      "second look: " + std::string(SecondLookPatternName(pattern)) + " of " + Num(radius_m) + " m";
  if (pattern == SecondLookPattern::kCircle) {
    note += ", " + std::to_string(laps) + (laps == 1 ? " lap" : " laps");
  }
  return note + " at " + Metres(distance_m) + " m" + what;
}

void MissionExecutor::NoteReportedTarget(uint32_t id, Eigen::Vector2d xy_m) { targets_[id] = xy_m; }

std::vector<uint64_t> MissionExecutor::Poll() {
  std::vector<uint64_t> executed;
  for (uint64_t detour : helm_->TakeCompletedDetours()) {
    const auto it = detour_to_command_.find(detour);
    if (it == detour_to_command_.end()) continue;  // Not ours (or already reported).
    executed.push_back(it->second);
    spdlog::info("second look of command {} flown; {}", it->second,
                 detour_to_command_.size() > 1 ? "the next one" : "back to the survey");
    detour_to_command_.erase(it);
  }
  return executed;
}

MissionPhase MissionExecutor::phase() const {
  if (!detour_to_command_.empty()) return MissionPhase::kSecondLook;
  if (helm_->on_detour()) return MissionPhase::kReturning;
  if (complete_) return MissionPhase::kComplete;
  return MissionPhase::kSurveying;
}

void MissionExecutor::SaveState(ByteWriter& w) const {
  w.Bool(complete_);
  w.U32(static_cast<uint32_t>(targets_.size()));
  for (const auto& [id, xy] : targets_) {
    w.U32(id);
    w.F64(xy.x());
    w.F64(xy.y());
  }
  w.U32(static_cast<uint32_t>(detour_to_command_.size()));
  for (const auto& [detour, command] : detour_to_command_) {
    w.U64(detour);
    w.U64(command);
  }
}

bool MissionExecutor::LoadState(ByteReader& r) {
  r.Bool(&complete_, "executor complete");
  uint32_t n = 0;
  targets_.clear();
  if (!r.Count(&n, 20, "executor targets")) return false;
  for (uint32_t i = 0; i < n; ++i) {
    uint32_t id = 0;
    double x = 0, y = 0;
    r.U32(&id, "executor target id");
    r.F64(&x, "executor target x");
    r.F64(&y, "executor target y");
    targets_[id] = {x, y};
  }
  detour_to_command_.clear();
  if (!r.Count(&n, 16, "executor detours")) return false;
  for (uint32_t i = 0; i < n; ++i) {
    uint64_t detour = 0, command = 0;
    r.U64(&detour, "executor detour id");
    r.U64(&command, "executor detour command");
    detour_to_command_[detour] = command;
  }
  return r.ok();
}

}  // namespace fls::subsea
