#include "fls/subsea/synthetic_source.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace fls::subsea {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

// A hash of integer lattice coordinates to [0, 1), for value noise.
double Hash01(int64_t x, int64_t y, uint64_t seed) {
  uint64_t h = seed ^ (static_cast<uint64_t>(x) * 0x9E3779B97F4A7C15ull) ^
               (static_cast<uint64_t>(y) * 0xC2B2AE3D27D4EB4Full);
  h ^= h >> 31;
  h *= 0xBF58476D1CE4E5B9ull;
  h ^= h >> 29;
  return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0);
}

// Smooth value noise with lattice spacing `scale_m`, in [0, 1).
double ValueNoise(double x_m, double y_m, double scale_m, uint64_t seed) {
  const double u = x_m / scale_m, v = y_m / scale_m;
  const double fu = std::floor(u), fv = std::floor(v);
  const int64_t iu = static_cast<int64_t>(fu), iv = static_cast<int64_t>(fv);
  double tu = u - fu, tv = v - fv;
  tu = tu * tu * (3 - 2 * tu);
  tv = tv * tv * (3 - 2 * tv);
  const double a = Hash01(iu, iv, seed), b = Hash01(iu + 1, iv, seed);
  const double c = Hash01(iu, iv + 1, seed), d = Hash01(iu + 1, iv + 1, seed);
  return (a * (1 - tu) + b * tu) * (1 - tv) + (c * (1 - tu) + d * tu) * tv;
}

}  // namespace

SyntheticSource::SyntheticSource(const config::SyntheticSourceConfig& config)
    : config_(config),
      rng_(config.seed()),
      range_m_(config.range_m()),
      tilt_deg_(config.tilt_deg()),
      position_(config.start_x_m(), config.start_y_m()),
      heading_deg_(config.heading_deg()) {
  const int beams = static_cast<int>(config_.beams());
  bearings_deg_.resize(beams);
  for (int b = 0; b < beams; ++b) {
    bearings_deg_[b] = -config_.fov_deg() / 2 + config_.fov_deg() * b / std::max(1, beams - 1);
  }
  // The planned leg: straight on along the initial heading, long enough for every ping.
  const double leg_m = config_.speed_mps() * config_.frames() / config_.ping_rate_hz() + 100.0;
  const Eigen::Vector2d dir(std::sin(heading_deg_ * kDegToRad), std::cos(heading_deg_ * kDegToRad));
  route_.push_back({position_ + dir * leg_m, 0});
  // Targets along the swath, ahead of the vehicle.
  std::uniform_real_distribution<double> along(8.0, std::max(9.0, leg_m - 100.0 + 20.0));
  std::uniform_real_distribution<double> across(-12.0, 12.0);
  const Eigen::Vector2d side(dir.y(), -dir.x());
  for (uint32_t i = 0; i < config_.targets(); ++i) {
    const Eigen::Vector2d p = position_ + dir * along(rng_) + side * across(rng_);
    targets_.push_back({p.x(), p.y(), 0.6});
  }
}

double SyntheticSource::Reflectivity(double x_m, double y_m) const {
  const uint64_t seed = config_.seed();
  // Sand ripples with a wandering phase, plus two octaves of texture.
  const double phase = 2.0 * ValueNoise(x_m, y_m, 9.0, seed + 11);
  const double ripples = 0.5 + 0.5 * std::sin((x_m * 0.8 + y_m * 0.6) * 2.0 + phase * 3.0);
  const double texture =
      0.6 * ValueNoise(x_m, y_m, 4.0, seed + 3) + 0.4 * ValueNoise(x_m, y_m, 1.2, seed + 5);
  double r = 0.22 + 0.12 * ripples + 0.28 * texture;
  for (const SyntheticTarget& t : targets_) {
    const double d2 = (x_m - t.x_m) * (x_m - t.x_m) + (y_m - t.y_m) * (y_m - t.y_m);
    if (d2 < t.radius_m * t.radius_m) r = 1.0;
  }
  return r;
}

std::optional<SonarFrame> SyntheticSource::Next() {
  if (done()) return std::nullopt;
  const double dt_s = 1.0 / config_.ping_rate_hz();
  if (next_ping_ > 0) Step(dt_s);

  SonarFrame f;
  f.ping_id = next_ping_;
  f.timestamp_s = static_cast<double>(next_ping_) * dt_s;
  const int beams = static_cast<int>(config_.beams());
  const int samples = static_cast<int>(config_.samples());
  f.bearings_deg = bearings_deg_;
  f.range_start_m = 0.0;
  f.range_resolution_m = range_m_ / samples;
  f.sound_speed_mps = 1500.0;
  f.settings = {range_m_, 50.0, tilt_deg_};
  f.mount.tilt_deg = tilt_deg_;
  f.sonar_model = "synthetic";
  NavSample nav;
  nav.x_m = position_.x();
  nav.y_m = position_.y();
  nav.heading_deg = heading_deg_;
  nav.speed_mps = config_.speed_mps();
  nav.altitude_m = config_.altitude_m();
  nav.source = NavSource::kDgps;
  f.nav = nav;

  // Image formation: reflectivity of the seabed under each (beam, range) cell, a near-range
  // blind zone and water column, a gentle fall-off with range, Rayleigh speckle.
  f.image.create(samples, beams, CV_8UC1);
  const double h = std::max(0.5, config_.altitude_m());
  const double blind_m = h / std::tan(std::min(80.0, tilt_deg_ + 10.0) * kDegToRad);
  std::uniform_real_distribution<double> unit(1e-12, 1.0);
  const double hs = heading_deg_ * kDegToRad;
  std::vector<double> s_cos(beams), s_sin(beams);
  for (int b = 0; b < beams; ++b) {
    const double a = hs + bearings_deg_[b] * kDegToRad;
    s_sin[b] = std::sin(a);
    s_cos[b] = std::cos(a);
  }
  for (int s = 0; s < samples; ++s) {
    const double r = f.range_start_m + (s + 0.5) * f.range_resolution_m;
    uint8_t* row = f.image.ptr<uint8_t>(s);
    const double falloff = r < blind_m ? 0.08 : 1.0 / (1.0 + 0.015 * r);
    for (int b = 0; b < beams; ++b) {
      const double x = position_.x() + r * s_sin[b];
      const double y = position_.y() + r * s_cos[b];
      // Rayleigh amplitude with unit mean.
      const double speckle = std::sqrt(-2.0 * std::log(unit(rng_))) / 1.2533141373155;
      const double v = 230.0 * Reflectivity(x, y) * falloff * speckle;
      row[b] = static_cast<uint8_t>(std::clamp(v, 0.0, 255.0));
    }
  }
  ++next_ping_;
  return f;
}

void SyntheticSource::Step(double dt_s) {
  double travel_m = config_.speed_mps() * dt_s;
  while (travel_m > 0.0 && !route_.empty()) {
    const Eigen::Vector2d to = route_.front().xy - position_;
    const double dist = to.norm();
    if (dist > 1e-9)
      heading_deg_ = std::fmod(std::atan2(to.x(), to.y()) / kDegToRad + 360.0, 360.0);
    if (dist > travel_m) {
      position_ += to / dist * travel_m;
      return;
    }
    position_ = route_.front().xy;
    travel_m -= dist;
    if (const uint64_t id = route_.front().detour_id; id != 0) {
      completed_detours_.push_back(id);
      detour_ids_.erase(std::remove(detour_ids_.begin(), detour_ids_.end(), id), detour_ids_.end());
    }
    route_.pop_front();
  }
}

uint64_t SyntheticSource::GoBack(double x_m, double y_m, double radius_m) {
  const uint64_t id = next_detour_id_++;
  const Eigen::Vector2d c(x_m, y_m);
  // A cross: west to east through the point, then south to north.
  const Waypoint legs[] = {{c + Eigen::Vector2d(-radius_m, 0), 0},
                           {c + Eigen::Vector2d(radius_m, 0), 0},
                           {c + Eigen::Vector2d(0, -radius_m), 0},
                           {c + Eigen::Vector2d(0, radius_m), id}};
  for (auto it = std::rbegin(legs); it != std::rend(legs); ++it) route_.push_front(*it);
  detour_ids_.push_back(id);
  return id;
}

std::vector<uint64_t> SyntheticSource::TakeCompletedDetours() {
  return std::exchange(completed_detours_, {});
}

}  // namespace fls::subsea
