#include "fls/sim/trajectory.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <utility>

#include "enum_names.h"

namespace fls::sim {
namespace {

using internal::Num;

using internal::Path;
using internal::PathPoint;
using internal::PathSegment;

constexpr double kPi = std::numbers::pi;
constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kDegToRad = kPi / 180.0;
// Planned turns use this fraction of the maximum turn rate: a margin for the autopilot.
constexpr double kTurnRateMargin = 0.8;
// A corner is flown by (cut with a fillet) when the fillet passes this close to the waypoint.
constexpr double kFlyByToleranceM = 0.5;
// Below this an angle (rad) or distance (m) is treated as zero when planning.
constexpr double kAngleEpsRad = 1e-10;
constexpr double kDistanceEpsM = 1e-9;

constexpr std::array<std::pair<Pattern, std::string_view>, 5> kPatternNames = {{
    {Pattern::kLawnmower, "lawnmower"},
    {Pattern::kCircle, "circle"},
    {Pattern::kCross, "cross"},
    {Pattern::kTransect, "transect"},
    {Pattern::kStatic, "static"},
}};

// Into [0, 2 pi), with values within kAngleEpsRad of either end snapped to 0.
double Mod2Pi(double a) {
  double r = std::fmod(a, kTwoPi);
  if (r < 0.0) r += kTwoPi;
  if (r < kAngleEpsRad || r > kTwoPi - kAngleEpsRad) r = 0.0;
  return r;
}

// Into (-pi, pi].
double WrapPi(double a) {
  double r = std::fmod(a + kPi, kTwoPi);
  if (r < 0.0) r += kTwoPi;
  return r - kPi;
}

double Wrap360(double deg) {
  double r = std::fmod(deg, 360.0);
  if (r < 0.0) r += 360.0;
  if (r >= 360.0) r = 0.0;  // fmod of a tiny negative plus 360 can round to 360.
  return r;
}

// Heading (degrees clockwise from north) to a direction of travel (rad counter-clockwise from
// east) and back.
double ThetaFromHeading(double heading_deg) { return (90.0 - heading_deg) * kDegToRad; }
double HeadingFromTheta(double theta_rad) { return Wrap360(90.0 - theta_rad / kDegToRad); }

Eigen::Vector2d Direction(double theta_rad) { return {std::cos(theta_rad), std::sin(theta_rad)}; }

double Bearing(const Eigen::Vector2d& from, const Eigen::Vector2d& to) {
  const Eigen::Vector2d d = to - from;
  return std::atan2(d.y(), d.x());
}

PathPoint MakePoint(const Eigen::Vector2d& p, double theta_rad) {
  return {p.x(), p.y(), theta_rad};
}

Eigen::Vector2d Position(const PathPoint& p) { return {p.x_m, p.y_m}; }

PathPoint Evaluate(const PathSegment& seg, double s_m) {
  if (seg.turn == 0) {
    return {seg.x0_m + s_m * std::cos(seg.theta0_rad), seg.y0_m + s_m * std::sin(seg.theta0_rad),
            seg.theta0_rad};
  }
  const double k = seg.turn * seg.radius_m;
  const double cx = seg.x0_m - k * std::sin(seg.theta0_rad);
  const double cy = seg.y0_m + k * std::cos(seg.theta0_rad);
  const double theta = seg.theta0_rad + seg.turn * s_m / seg.radius_m;
  return {cx + k * std::sin(theta), cy - k * std::cos(theta), theta};
}

PathSegment Straight(const PathPoint& from, double length_m) {
  return {from.x_m, from.y_m, from.theta_rad, 0, 0.0, length_m};
}

PathSegment Arc(const PathPoint& from, int turn, double radius_m, double angle_rad) {
  return {from.x_m, from.y_m, from.theta_rad, turn, radius_m, radius_m * angle_rad};
}

void AppendLine(Path& path, const Eigen::Vector2d& from, const Eigen::Vector2d& to) {
  path.Append(Straight(MakePoint(from, Bearing(from, to)), (to - from).norm()));
}

// The shortest path from pose a to pose b made of arcs of radius_m and straight lines (Dubins,
// after A. Walker's formulation). Each of the six words is checked by evaluating where it ends.
std::vector<PathSegment> DubinsSegments(const PathPoint& a, const PathPoint& b, double radius_m) {
  const double dx = b.x_m - a.x_m;
  const double dy = b.y_m - a.y_m;
  const double dist = std::hypot(dx, dy);
  if (dist < kDistanceEpsM && std::abs(WrapPi(b.theta_rad - a.theta_rad)) < kAngleEpsRad) {
    return {};
  }
  const double d = dist / radius_m;
  const double phi = dist > 0.0 ? std::atan2(dy, dx) : 0.0;
  const double alpha = Mod2Pi(a.theta_rad - phi);
  const double beta = Mod2Pi(b.theta_rad - phi);
  const double sa = std::sin(alpha), sb = std::sin(beta);
  const double ca = std::cos(alpha), cb = std::cos(beta);
  const double c_ab = std::cos(alpha - beta);
  const double d2 = d * d;

  struct Word {
    std::array<int, 3> turns;  // +1 left, -1 right, 0 straight.
    std::array<double, 3> params;
  };
  std::vector<Word> words;
  {  // LSL
    const double p2 = 2.0 + d2 - 2.0 * c_ab + 2.0 * d * (sa - sb);
    if (p2 >= 0.0) {
      const double t1 = std::atan2(cb - ca, d + sa - sb);
      words.push_back({{1, 0, 1}, {Mod2Pi(t1 - alpha), std::sqrt(p2), Mod2Pi(beta - t1)}});
    }
  }
  {  // RSR
    const double p2 = 2.0 + d2 - 2.0 * c_ab + 2.0 * d * (sb - sa);
    if (p2 >= 0.0) {
      const double t1 = std::atan2(ca - cb, d - sa + sb);
      words.push_back({{-1, 0, -1}, {Mod2Pi(alpha - t1), std::sqrt(p2), Mod2Pi(t1 - beta)}});
    }
  }
  {  // LSR
    const double p2 = -2.0 + d2 + 2.0 * c_ab + 2.0 * d * (sa + sb);
    if (p2 >= 0.0) {
      const double p = std::sqrt(p2);
      const double t0 = std::atan2(-ca - cb, d + sa + sb) - std::atan2(-2.0, p);
      words.push_back({{1, 0, -1}, {Mod2Pi(t0 - alpha), p, Mod2Pi(t0 - beta)}});
    }
  }
  {  // RSL
    const double p2 = -2.0 + d2 + 2.0 * c_ab - 2.0 * d * (sa + sb);
    if (p2 >= 0.0) {
      const double p = std::sqrt(p2);
      const double t0 = std::atan2(ca + cb, d - sa - sb) - std::atan2(2.0, p);
      words.push_back({{-1, 0, 1}, {Mod2Pi(alpha - t0), p, Mod2Pi(beta - t0)}});
    }
  }
  {  // RLR
    const double t0 = (6.0 - d2 + 2.0 * c_ab + 2.0 * d * (sa - sb)) / 8.0;
    if (std::abs(t0) <= 1.0) {
      const double ph = std::atan2(ca - cb, d - sa + sb);
      const double p = Mod2Pi(kTwoPi - std::acos(t0));
      const double t = Mod2Pi(alpha - ph + Mod2Pi(p / 2.0));
      words.push_back({{-1, 1, -1}, {t, p, Mod2Pi(alpha - beta - t + p)}});
    }
  }
  {  // LRL
    const double t0 = (6.0 - d2 + 2.0 * c_ab + 2.0 * d * (sb - sa)) / 8.0;
    if (std::abs(t0) <= 1.0) {
      const double ph = std::atan2(ca - cb, d + sa - sb);
      const double p = Mod2Pi(kTwoPi - std::acos(t0));
      const double t = Mod2Pi(-alpha - ph + p / 2.0);
      words.push_back({{1, -1, 1}, {t, p, Mod2Pi(beta - alpha - t + p)}});
    }
  }

  const double tolerance_m = 1e-9 * (1.0 + dist + radius_m);
  std::vector<PathSegment> best;
  double best_length = std::numeric_limits<double>::infinity();
  std::vector<PathSegment> closest;  // Fallback should rounding defeat every word.
  double closest_miss = std::numeric_limits<double>::infinity();
  for (const Word& w : words) {
    std::vector<PathSegment> segs;
    PathPoint at = a;
    double length = 0.0;
    for (int i = 0; i < 3; ++i) {
      const PathSegment seg = w.turns[i] == 0 ? Straight(at, w.params[i] * radius_m)
                                              : Arc(at, w.turns[i], radius_m, w.params[i]);
      at = Evaluate(seg, seg.length_m);
      length += seg.length_m;
      if (seg.length_m > 0.0) segs.push_back(seg);
    }
    const double miss_m = std::hypot(at.x_m - b.x_m, at.y_m - b.y_m);
    const double miss_rad = std::abs(WrapPi(at.theta_rad - b.theta_rad));
    if (miss_m < tolerance_m && miss_rad < 1e-9) {
      if (length < best_length) {
        best_length = length;
        best = std::move(segs);
      }
    } else if (miss_m + radius_m * miss_rad < closest_miss) {
      closest_miss = miss_m + radius_m * miss_rad;
      closest = std::move(segs);
    }
  }
  if (best_length < std::numeric_limits<double>::infinity()) return best;
  assert(false && "no Dubins word reached the goal pose");
  return closest;
}

// A finite double; the field named `what` is refused otherwise.
bool ReadFinite(ByteReader& r, double* v, const char* what) {
  if (!r.F64(v, what)) return false;
  if (!std::isfinite(*v)) return r.FailAt(r.offset() - 8, std::string(what) + " is not finite");
  return true;
}

void SavePoint(ByteWriter& w, const PathPoint& p) {
  w.F64(p.x_m);
  w.F64(p.y_m);
  w.F64(p.theta_rad);
}

bool LoadPoint(ByteReader& r, PathPoint* p, const char* what) {
  return ReadFinite(r, &p->x_m, what) && ReadFinite(r, &p->y_m, what) &&
         ReadFinite(r, &p->theta_rad, what);
}

// A distance along a path of `length_m`.
bool LoadDistance(ByteReader& r, double* s_m, double length_m, const char* what) {
  if (!ReadFinite(r, s_m, what)) return false;
  if (*s_m < 0.0 || *s_m > length_m) {
    return r.FailAt(r.offset() - 8, std::string(what) + " " + Num(*s_m) + " m is off a path of " +
                                        Num(length_m) + " m");
  }
  return true;
}

void AppendDubins(Path& path, const PathPoint& a, const PathPoint& b, double radius_m) {
  for (const PathSegment& seg : DubinsSegments(a, b, radius_m)) path.Append(seg);
}

// The route of a detour from `from` through `waypoints` (consecutive duplicates removed).
Path BuildVisit(const PathPoint& from, const std::vector<Eigen::Vector2d>& waypoints,
                double radius_m) {
  Path path;
  const size_t n = waypoints.size();
  if (n == 0) return path;
  const Eigen::Vector2d here = Position(from);
  double theta0 = from.theta_rad;
  if (n >= 2) {
    theta0 = Bearing(waypoints[0], waypoints[1]);
  } else if ((waypoints[0] - here).norm() > kDistanceEpsM) {
    theta0 = Bearing(here, waypoints[0]);
  }
  AppendDubins(path, from, MakePoint(waypoints[0], theta0), radius_m);

  Eigen::Vector2d leg_start = waypoints[0];
  for (size_t i = 0; i + 1 < n; ++i) {
    const Eigen::Vector2d& corner = waypoints[i + 1];
    const double theta_in = Bearing(waypoints[i], corner);
    if (i + 2 == n) {
      AppendLine(path, leg_start, corner);
      break;
    }
    const Eigen::Vector2d& next = waypoints[i + 2];
    const double theta_out = Bearing(corner, next);
    const double delta = WrapPi(theta_out - theta_in);
    const double half = std::abs(delta) / 2.0;
    const double tangent_m = radius_m * std::tan(half);
    const double sagitta_m = radius_m * (1.0 / std::cos(half) - 1.0);
    if (std::abs(delta) < kAngleEpsRad) {
      AppendLine(path, leg_start, corner);
      leg_start = corner;
    } else if (half < kPi / 4.0 && sagitta_m <= kFlyByToleranceM &&
               (corner - leg_start).norm() >= tangent_m && (next - corner).norm() >= tangent_m) {
      // Fly by: a fillet tangent to both legs.
      const Eigen::Vector2d fillet_start = corner - tangent_m * Direction(theta_in);
      AppendLine(path, leg_start, fillet_start);
      path.Append(
          Arc(MakePoint(fillet_start, theta_in), delta > 0.0 ? 1 : -1, radius_m, std::abs(delta)));
      leg_start = corner + tangent_m * Direction(theta_out);
    } else {
      // Fly over, then turn back onto the next leg through the same waypoint.
      AppendLine(path, leg_start, corner);
      AppendDubins(path, MakePoint(corner, theta_in), MakePoint(corner, theta_out), radius_m);
      leg_start = corner;
    }
  }
  return path;
}

Path BuildPlan(const TrajectoryConfig& c, const PathPoint& start, double radius_m) {
  Path path;
  const double theta = ThetaFromHeading(c.heading_deg);
  const Eigen::Vector2d u = Direction(theta);
  const Eigen::Vector2d starboard = Direction(theta - kPi / 2.0);
  const Eigen::Vector2d origin = Position(start);
  const Eigen::Vector2d centre(c.centre_x_m, c.centre_y_m);
  switch (c.pattern) {
    case Pattern::kLawnmower: {
      PathPoint previous_end = start;
      for (int k = 0; k < c.lanes; ++k) {
        const Eigen::Vector2d base = origin + k * c.lane_spacing_m * starboard;
        const bool outbound = k % 2 == 0;
        const Eigen::Vector2d a = outbound ? base : base + c.lane_length_m * u;
        const Eigen::Vector2d b = outbound ? base + c.lane_length_m * u : base;
        const double lane_theta = outbound ? theta : theta + kPi;
        if (k > 0) AppendDubins(path, previous_end, MakePoint(a, lane_theta), radius_m);
        AppendLine(path, a, b);
        previous_end = MakePoint(b, lane_theta);
      }
      break;
    }
    case Pattern::kCircle: {
      const Eigen::Vector2d v = origin - centre;
      const double psi = v.norm() > kDistanceEpsM ? std::atan2(v.y(), v.x()) : theta + kPi / 2.0;
      const Eigen::Vector2d entry = centre + c.circle_radius_m * Direction(psi);
      const PathPoint entry_pose = MakePoint(entry, psi - kPi / 2.0);  // Clockwise tangent.
      AppendDubins(path, start, entry_pose, radius_m);
      path.Append(Arc(entry_pose, -1, c.circle_radius_m, kTwoPi * c.circle_laps));
      break;
    }
    case Pattern::kCross: {
      const Eigen::Vector2d u2 = starboard;  // heading_deg + 90.
      const Eigen::Vector2d a1 = centre - c.cross_arm_m * u;
      const Eigen::Vector2d b1 = centre + c.cross_arm_m * u;
      const Eigen::Vector2d a2 = centre - c.cross_arm_m * u2;
      const Eigen::Vector2d b2 = centre + c.cross_arm_m * u2;
      const double theta2 = theta - kPi / 2.0;
      AppendDubins(path, start, MakePoint(a1, theta), radius_m);
      AppendLine(path, a1, b1);
      AppendDubins(path, MakePoint(b1, theta), MakePoint(a2, theta2), radius_m);
      AppendLine(path, a2, b2);
      break;
    }
    case Pattern::kTransect:
      AppendLine(path, origin, origin + c.lane_length_m * u);
      break;
    case Pattern::kStatic:
      break;
  }
  return path;
}

}  // namespace

Result<Pattern> ParsePattern(std::string_view name) {
  return internal::ParseName(kPatternNames, name, "trajectory pattern");
}

std::string_view PatternName(Pattern value) { return internal::NameOf(kPatternNames, value); }

Status TrajectoryConfig::Validate() const {
  const auto bad = [](const std::string& field, double value, const std::string& want) {
    return Status::InvalidArgument("trajectory config: " + field + " = " + Num(value) +
                                   " is invalid; " + want);
  };
  const std::array<std::pair<const char*, double>, 13> all = {{
      {"speed_mps", speed_mps},
      {"max_turn_rate_deg_s", max_turn_rate_deg_s},
      {"start_x_m", start_x_m},
      {"start_y_m", start_y_m},
      {"centre_x_m", centre_x_m},
      {"centre_y_m", centre_y_m},
      {"heading_deg", heading_deg},
      {"lane_length_m", lane_length_m},
      {"lane_spacing_m", lane_spacing_m},
      {"circle_radius_m", circle_radius_m},
      {"cross_arm_m", cross_arm_m},
      {"depth_m", depth_m},
      {"altitude_m", altitude_m},
  }};
  for (const auto& [field, value] : all) {
    if (!std::isfinite(value)) return bad(field, value, "give a finite number");
  }
  if (depth_m < 0.0) return bad("depth_m", depth_m, "give a depth >= 0");
  if (altitude_m < 0.0) return bad("altitude_m", altitude_m, "give an altitude >= 0");
  if (pattern == Pattern::kStatic) return Status::Ok();
  if (speed_mps <= 0.0) return bad("speed_mps", speed_mps, "a moving pattern needs a speed > 0");
  if (max_turn_rate_deg_s <= 0.0) {
    return bad("max_turn_rate_deg_s", max_turn_rate_deg_s, "give a turn rate > 0");
  }
  switch (pattern) {
    case Pattern::kLawnmower:
      if (lanes < 1) return bad("lanes", lanes, "give at least 1 lane");
      if (lane_spacing_m <= 0.0) return bad("lane_spacing_m", lane_spacing_m, "give a spacing > 0");
      [[fallthrough]];
    case Pattern::kTransect:
      if (lane_length_m <= 0.0) return bad("lane_length_m", lane_length_m, "give a length > 0");
      break;
    case Pattern::kCircle: {
      const double min_radius_m = speed_mps / (max_turn_rate_deg_s * kDegToRad);
      if (circle_radius_m < min_radius_m) {
        return bad("circle_radius_m", circle_radius_m,
                   "it is tighter than the vehicle can turn (minimum " + Num(min_radius_m) +
                       " m at speed_mps " + Num(speed_mps) + " and max_turn_rate_deg_s " +
                       Num(max_turn_rate_deg_s) +
                       "); raise circle_radius_m or max_turn_rate_deg_s, or lower speed_mps");
      }
      if (circle_laps < 1) return bad("circle_laps", circle_laps, "give at least 1 lap");
      break;
    }
    case Pattern::kCross:
      if (cross_arm_m <= 0.0) return bad("cross_arm_m", cross_arm_m, "give an arm > 0");
      break;
    case Pattern::kStatic:
      break;
  }
  return Status::Ok();
}

namespace internal {

void Path::Append(const PathSegment& segment) {
  if (!(segment.length_m > 0.0)) return;
  segments_.push_back(segment);
  ends_m_.push_back(length_m() + segment.length_m);
}

PathPoint Path::At(double s_m, const PathPoint& start) const {
  if (segments_.empty()) return start;
  s_m = std::clamp(s_m, 0.0, length_m());
  size_t i = std::upper_bound(ends_m_.begin(), ends_m_.end(), s_m) - ends_m_.begin();
  if (i >= segments_.size()) i = segments_.size() - 1;
  const double seg_start_m = i == 0 ? 0.0 : ends_m_[i - 1];
  return Evaluate(segments_[i], s_m - seg_start_m);
}

void Path::SaveState(ByteWriter& w) const {
  w.U32(static_cast<uint32_t>(segments_.size()));
  for (const PathSegment& seg : segments_) {
    w.F64(seg.x0_m);
    w.F64(seg.y0_m);
    w.F64(seg.theta0_rad);
    w.U8(static_cast<uint8_t>(seg.turn + 1));
    w.F64(seg.radius_m);
    w.F64(seg.length_m);
  }
}

bool Path::LoadState(ByteReader& r) {
  constexpr size_t kSegmentBytes = 5 * 8 + 1;
  uint32_t n = 0;
  if (!r.Count(&n, kSegmentBytes, "path segment count")) return false;
  segments_.clear();
  ends_m_.clear();
  for (uint32_t i = 0; i < n; ++i) {
    PathSegment seg;
    uint8_t turn = 0;
    if (!ReadFinite(r, &seg.x0_m, "path segment x0_m") ||
        !ReadFinite(r, &seg.y0_m, "path segment y0_m") ||
        !ReadFinite(r, &seg.theta0_rad, "path segment theta0_rad") ||
        !r.U8(&turn, "path segment turn") ||
        !ReadFinite(r, &seg.radius_m, "path segment radius_m") ||
        !ReadFinite(r, &seg.length_m, "path segment length_m")) {
      return false;
    }
    if (turn > 2)
      return r.FailAt(r.offset() - 17,
                      "path segment turn " + std::to_string(turn) + " is not 0, 1 or 2");
    seg.turn = static_cast<int>(turn) - 1;
    if (seg.turn != 0 && !(seg.radius_m > 0.0)) {
      return r.FailAt(r.offset() - 16, "path arc radius_m " + Num(seg.radius_m) + " is not > 0");
    }
    if (!(seg.length_m > 0.0)) {
      return r.FailAt(r.offset() - 8, "path segment length_m " + Num(seg.length_m) + " is not > 0");
    }
    // Appending the same segments in the same order gives the same cumulative lengths.
    Append(seg);
  }
  return true;
}

}  // namespace internal

Trajectory::Trajectory(const TrajectoryConfig& config) : config_(config) {
  assert(config.Validate().ok());
  const double planned_rate_rad_s = config.max_turn_rate_deg_s * kDegToRad * kTurnRateMargin;
  turn_radius_m_ = planned_rate_rad_s > 0.0 ? config.speed_mps / planned_rate_rad_s : 0.0;
  start_ = {config.start_x_m, config.start_y_m, ThetaFromHeading(config.heading_deg)};
  planned_ = BuildPlan(config, start_, turn_radius_m_);
  UpdatePose();
}

bool Trajectory::finished() const {
  return config_.pattern != Pattern::kStatic && mode_ == Mode::kPlanned &&
         s_m_ >= planned_.length_m();
}

PathPoint Trajectory::Current() const {
  return mode_ == Mode::kPlanned ? planned_.At(s_m_, start_)
                                 : active_.At(active_s_m_, active_start_);
}

const TruePose& Trajectory::Step(double dt_s) {
  assert(dt_s >= 0.0);
  if (!(dt_s > 0.0)) return pose_;
  pose_.t_s += dt_s;
  double to_go_m = config_.pattern == Pattern::kStatic ? 0.0 : config_.speed_mps * dt_s;
  while (to_go_m > 0.0) {
    if (mode_ == Mode::kPlanned) {
      const double room_m = planned_.length_m() - s_m_;
      if (to_go_m >= room_m) {
        s_m_ = planned_.length_m();
        break;  // Finished: the rest of the step is spent holding position.
      }
      s_m_ += to_go_m;
      to_go_m = 0.0;
    } else {
      const double room_m = active_.length_m() - active_s_m_;
      if (to_go_m >= room_m) {
        to_go_m -= room_m;
        active_s_m_ = active_.length_m();
        OnActivePathDone();
      } else {
        active_s_m_ += to_go_m;
        to_go_m = 0.0;
      }
    }
  }
  UpdatePose();
  return pose_;
}

void Trajectory::OnActivePathDone() {
  if (mode_ == Mode::kDetourReturn) {
    mode_ = Mode::kPlanned;
    return;
  }
  completed_.push_back(active_id_);
  if (!queue_.empty()) {
    PendingDetour next = std::move(queue_.front());
    queue_.pop_front();
    StartDetour(std::move(next));
    return;
  }
  const PathPoint here = Current();
  active_ = Path();
  AppendDubins(active_, here, planned_.At(resume_s_m_, start_), turn_radius_m_);
  active_start_ = here;
  active_s_m_ = 0.0;
  mode_ = active_.empty() ? Mode::kPlanned : Mode::kDetourReturn;
}

void Trajectory::StartDetour(PendingDetour detour) {
  const PathPoint here = Current();
  active_ = BuildVisit(here, detour.waypoints, turn_radius_m_);
  active_start_ = here;
  active_s_m_ = 0.0;
  active_id_ = detour.id;
  mode_ = Mode::kDetourVisit;
}

uint64_t Trajectory::InsertDetour(std::vector<Eigen::Vector2d> waypoints) {
  const uint64_t id = next_id_++;
  std::vector<Eigen::Vector2d> points;
  for (const Eigen::Vector2d& w : waypoints) {
    if (points.empty() || (w - points.back()).norm() > kDistanceEpsM) points.push_back(w);
  }
  if (points.empty() || config_.pattern == Pattern::kStatic) {
    completed_.push_back(id);
    return id;
  }
  PendingDetour detour{id, std::move(points)};
  switch (mode_) {
    case Mode::kPlanned:
      resume_s_m_ = s_m_;
      StartDetour(std::move(detour));
      break;
    case Mode::kDetourVisit:
      queue_.push_back(std::move(detour));
      break;
    case Mode::kDetourReturn:
      StartDetour(std::move(detour));
      break;
  }
  return id;
}

std::vector<uint64_t> Trajectory::TakeCompletedDetours() { return std::exchange(completed_, {}); }

std::vector<Eigen::Vector2d> Trajectory::SecondLookCross(Eigen::Vector2d centre, double radius_m) {
  return {centre - Eigen::Vector2d(radius_m, 0.0), centre + Eigen::Vector2d(radius_m, 0.0),
          centre - Eigen::Vector2d(0.0, radius_m), centre + Eigen::Vector2d(0.0, radius_m)};
}

void Trajectory::SaveState(ByteWriter& w) const {
  w.F64(planned_.length_m());
  w.U8(static_cast<uint8_t>(mode_));
  w.F64(s_m_);
  active_.SaveState(w);
  w.F64(active_s_m_);
  SavePoint(w, active_start_);
  w.U64(active_id_);
  w.F64(resume_s_m_);
  w.U32(static_cast<uint32_t>(queue_.size()));
  for (const PendingDetour& d : queue_) {
    w.U64(d.id);
    w.U32(static_cast<uint32_t>(d.waypoints.size()));
    for (const Eigen::Vector2d& p : d.waypoints) {
      w.F64(p.x());
      w.F64(p.y());
    }
  }
  w.U32(static_cast<uint32_t>(completed_.size()));
  for (uint64_t id : completed_) w.U64(id);
  w.U64(next_id_);
  w.F64(pose_.t_s);
  w.F64(pose_.x_m);
  w.F64(pose_.y_m);
  w.F64(pose_.heading_deg);
  w.F64(pose_.speed_mps);
  w.F64(pose_.depth_m);
  w.F64(pose_.altitude_m);
}

bool Trajectory::LoadState(ByteReader& r) {
  double planned_m = 0.0;
  if (!r.F64(&planned_m, "trajectory planned length")) return false;
  if (planned_m != planned_.length_m()) {
    return r.FailAt(r.offset() - 8, "trajectory state is for a planned route of " + Num(planned_m) +
                                        " m, this one is " + Num(planned_.length_m()) +
                                        " m (another config?)");
  }
  uint8_t mode = 0;
  if (!r.U8(&mode, "trajectory mode")) return false;
  if (mode > static_cast<uint8_t>(Mode::kDetourReturn)) {
    return r.FailAt(r.offset() - 1, "trajectory mode " + std::to_string(mode) + " is unknown");
  }
  mode_ = static_cast<Mode>(mode);
  if (!LoadDistance(r, &s_m_, planned_.length_m(), "trajectory planned progress") ||
      !active_.LoadState(r) ||
      !LoadDistance(r, &active_s_m_, active_.length_m(), "trajectory detour progress") ||
      !LoadPoint(r, &active_start_, "trajectory detour start") ||
      !r.U64(&active_id_, "trajectory detour id") ||
      !LoadDistance(r, &resume_s_m_, planned_.length_m(), "trajectory resume point")) {
    return false;
  }

  constexpr size_t kDetourBytes = 8 + 4 + 16;  // Id, count, at least one waypoint.
  uint32_t n = 0;
  if (!r.Count(&n, kDetourBytes, "trajectory queued detour count")) return false;
  if (n > 0 && mode_ != Mode::kDetourVisit) {
    return r.FailAt(r.offset() - 4, "trajectory has queued detours but no detour being visited");
  }
  queue_.clear();
  for (uint32_t i = 0; i < n; ++i) {
    PendingDetour d;
    uint32_t points = 0;
    if (!r.U64(&d.id, "queued detour id") || !r.Count(&points, 16, "queued detour waypoints")) {
      return false;
    }
    if (points == 0) return r.FailAt(r.offset() - 4, "queued detour has no waypoints");
    d.waypoints.resize(points);
    for (Eigen::Vector2d& p : d.waypoints) {
      if (!ReadFinite(r, &p.x(), "queued detour waypoint x_m") ||
          !ReadFinite(r, &p.y(), "queued detour waypoint y_m")) {
        return false;
      }
    }
    queue_.push_back(std::move(d));
  }
  if (!r.Count(&n, 8, "trajectory completed detour count")) return false;
  completed_.assign(n, 0);
  for (uint64_t& id : completed_) {
    if (!r.U64(&id, "completed detour id")) return false;
  }
  if (!r.U64(&next_id_, "trajectory next detour id")) return false;
  const auto issued = [this](uint64_t id) { return id >= 1 && id < next_id_; };
  const bool ids_issued = (mode_ == Mode::kPlanned || issued(active_id_)) &&
                          std::all_of(queue_.begin(), queue_.end(),
                                      [&](const PendingDetour& d) { return issued(d.id); }) &&
                          std::all_of(completed_.begin(), completed_.end(), issued);
  if (!ids_issued) {
    return r.FailAt(r.offset() - 8,
                    "trajectory detour ids are not below the next id " + std::to_string(next_id_));
  }
  return ReadFinite(r, &pose_.t_s, "trajectory pose t_s") &&
         ReadFinite(r, &pose_.x_m, "trajectory pose x_m") &&
         ReadFinite(r, &pose_.y_m, "trajectory pose y_m") &&
         ReadFinite(r, &pose_.heading_deg, "trajectory pose heading_deg") &&
         ReadFinite(r, &pose_.speed_mps, "trajectory pose speed_mps") &&
         ReadFinite(r, &pose_.depth_m, "trajectory pose depth_m") &&
         ReadFinite(r, &pose_.altitude_m, "trajectory pose altitude_m");
}

void Trajectory::UpdatePose() {
  const PathPoint p = Current();
  pose_.x_m = p.x_m;
  pose_.y_m = p.y_m;
  pose_.heading_deg = config_.pattern == Pattern::kStatic ? Wrap360(config_.heading_deg)
                                                          : HeadingFromTheta(p.theta_rad);
  const bool moving = config_.pattern != Pattern::kStatic && !finished();
  pose_.speed_mps = moving ? config_.speed_mps : 0.0;
  pose_.depth_m = config_.depth_m;
  pose_.altitude_m = config_.altitude_m;
}

}  // namespace fls::sim
