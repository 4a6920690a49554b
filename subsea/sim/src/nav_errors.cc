#include "fls/sim/nav_errors.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <locale>
#include <numbers>
#include <sstream>
#include <string>
#include <utility>

#include "enum_names.h"

namespace fls::sim {
namespace {

using internal::Num;

constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kDegToRad = std::numbers::pi / 180.0;
// The INS drift direction takes a random-walk step this often (mission seconds).
constexpr double kDriftTickS = 1.0;

constexpr std::array<std::pair<VehicleKind, std::string_view>, 3> kKindNames = {{
    {VehicleKind::kAsv, "asv"},
    {VehicleKind::kRov, "rov"},
    {VehicleKind::kAuv, "auv"},
}};

// Independent seeds for the model's streams (SplitMix64 finaliser).
uint64_t StreamSeed(uint64_t seed, uint64_t stream) {
  uint64_t z = seed + 0x9E3779B97F4A7C15ULL * (stream + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

double Wrap360(double deg) {
  double r = std::fmod(deg, 360.0);
  if (r < 0.0) r += 360.0;
  if (r >= 360.0) r = 0.0;
  return r;
}

// A finite double; the field named `what` is refused otherwise.
bool ReadFinite(ByteReader& r, double* v, const char* what) {
  if (!r.F64(v, what)) return false;
  if (!std::isfinite(*v)) return r.FailAt(r.offset() - 8, std::string(what) + " is not finite");
  return true;
}

}  // namespace

Result<VehicleKind> ParseVehicleKind(std::string_view name) {
  return internal::ParseName(kKindNames, name, "vehicle kind");
}

std::string_view VehicleKindName(VehicleKind value) { return internal::NameOf(kKindNames, value); }

NavErrorConfig NavErrorConfig::For(VehicleKind kind) {
  NavErrorConfig c;  // The member defaults are the ASV's.
  c.kind = kind;
  if (kind == VehicleKind::kAsv) return c;
  c.position_noise_m = 0.02;
  c.heading_noise_deg = 0.05;
  c.heading_bias_deg = 0.05;
  c.speed_noise_mps = 0.01;
  c.depth_noise_m = 0.05;
  c.altitude_noise_m = 0.1;
  c.random_jumps_per_hour = 0.0;
  if (kind == VehicleKind::kRov) {
    c.ins_drift_mps = 0.02;
    c.usbl_interval_s = 10.0;
    c.usbl_noise_m = 0.5;
  } else {
    c.ins_drift_mps = 0.01;
    c.usbl_interval_s = 30.0;
    c.usbl_noise_m = 1.0;
  }
  return c;
}

Status NavErrorConfig::Validate() const {
  const std::array<std::pair<const char*, double>, 15> non_negative = {{
      {"position_noise_m", position_noise_m},
      {"position_noise_tau_s", position_noise_tau_s},
      {"heading_noise_deg", heading_noise_deg},
      {"speed_noise_mps", speed_noise_mps},
      {"depth_noise_m", depth_noise_m},
      {"altitude_noise_m", altitude_noise_m},
      {"random_jumps_per_hour", random_jumps_per_hour},
      {"jump_min_m", jump_min_m},
      {"jump_max_m", jump_max_m},
      {"jump_min_duration_s", jump_min_duration_s},
      {"jump_max_duration_s", jump_max_duration_s},
      {"ins_drift_mps", ins_drift_mps},
      {"ins_drift_wander_deg_sqrt_s", ins_drift_wander_deg_sqrt_s},
      {"usbl_interval_s", usbl_interval_s},
      {"usbl_noise_m", usbl_noise_m},
  }};
  for (const auto& [field, value] : non_negative) {
    if (!std::isfinite(value) || value < 0.0) {
      return Status::InvalidArgument("nav error config: " + std::string(field) + " = " +
                                     Num(value) + " is invalid; give a finite number >= 0");
    }
  }
  if (!std::isfinite(heading_bias_deg)) {
    return Status::InvalidArgument("nav error config: heading_bias_deg = " + Num(heading_bias_deg) +
                                   " is invalid; give a finite number");
  }
  if (jump_min_m > jump_max_m) {
    return Status::InvalidArgument("nav error config: jump_min_m = " + Num(jump_min_m) +
                                   " exceeds jump_max_m = " + Num(jump_max_m));
  }
  if (jump_min_duration_s > jump_max_duration_s) {
    return Status::InvalidArgument(
        "nav error config: jump_min_duration_s = " + Num(jump_min_duration_s) +
        " exceeds jump_max_duration_s = " + Num(jump_max_duration_s));
  }
  for (size_t i = 0; i < jumps.size(); ++i) {
    const DgpsJump& j = jumps[i];
    if (!std::isfinite(j.start_s) || !std::isfinite(j.duration_s) || j.duration_s < 0.0 ||
        !std::isfinite(j.dx_m) || !std::isfinite(j.dy_m)) {
      return Status::InvalidArgument("nav error config: jumps[" + std::to_string(i) +
                                     "] needs finite values and duration_s >= 0");
    }
  }
  return Status::Ok();
}

double NavErrorModel::Stream::Uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }

double NavErrorModel::Stream::Gaussian() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  const double u1 = 1.0 - Uniform();  // In (0, 1]: the log stays finite.
  const double u2 = Uniform();
  const double r = std::sqrt(-2.0 * std::log(u1));
  spare_ = r * std::sin(kTwoPi * u2);
  has_spare_ = true;
  return r * std::cos(kTwoPi * u2);
}

double NavErrorModel::Stream::Exponential(double rate) { return -std::log(1.0 - Uniform()) / rate; }

void NavErrorModel::Stream::SaveState(ByteWriter& w) const {
  // The engine's own text form: the standard fixes it, so it reads back to the same stream.
  std::ostringstream out;
  out.imbue(std::locale::classic());
  out << engine_;
  w.String(out.str());
  w.Bool(has_spare_);
  w.F64(spare_);
}

bool NavErrorModel::Stream::LoadState(ByteReader& r) {
  std::string text;
  if (!r.String(&text, "random stream engine")) return false;
  std::istringstream in(text);
  in.imbue(std::locale::classic());
  in >> engine_;
  if (in.fail() || !(in >> std::ws).eof()) {
    return r.FailAt(r.offset() - text.size(), "random stream engine state does not parse");
  }
  return r.Bool(&has_spare_, "random stream has_spare") &&
         ReadFinite(r, &spare_, "random stream spare");
}

NavErrorModel::NavErrorModel(NavErrorConfig config)
    : config_(std::move(config)),
      position_rng_(StreamSeed(config_.seed, 0)),
      heading_rng_(StreamSeed(config_.seed, 1)),
      aux_rng_(StreamSeed(config_.seed, 2)),
      jump_rng_(StreamSeed(config_.seed, 3)),
      drift_rng_(StreamSeed(config_.seed, 4)),
      usbl_rng_(StreamSeed(config_.seed, 5)) {
  assert(config_.Validate().ok());
  drift_theta_rad_ = kTwoPi * drift_rng_.Uniform();
}

double NavErrorModel::ins_variance_m2() const {
  const double grown_m = config_.ins_drift_mps * since_fix_s_;
  return variance_after_fix_m2_ + grown_m * grown_m;
}

void NavErrorModel::AdvanceInsTo(double t_s) {
  if (!has_ins()) return;
  const double wander_rad =
      config_.ins_drift_wander_deg_sqrt_s * kDegToRad * std::sqrt(kDriftTickS);
  const auto integrate = [this](double dt_s) {
    ins_error_m_ += config_.ins_drift_mps * dt_s *
                    Eigen::Vector2d(std::cos(drift_theta_rad_), std::sin(drift_theta_rad_));
    since_fix_s_ += dt_s;
  };
  while (true) {
    const double next_tick_s = origin_s_ + static_cast<double>(drift_ticks_ + 1) * kDriftTickS;
    const double next_fix_s =
        config_.usbl_interval_s > 0.0
            ? origin_s_ + static_cast<double>(fixes_ + 1) * config_.usbl_interval_s
            : std::numeric_limits<double>::infinity();
    const double next_s = std::min(next_tick_s, next_fix_s);
    if (next_s > t_s) {
      integrate(t_s - ins_t_s_);
      ins_t_s_ = t_s;
      return;
    }
    integrate(next_s - ins_t_s_);
    ins_t_s_ = next_s;
    if (next_tick_s <= next_s) {
      ++drift_ticks_;
      drift_theta_rad_ += wander_rad * drift_rng_.Gaussian();
    }
    if (next_fix_s <= next_s) {
      ++fixes_;
      // Blend toward the fix with the filter's gain; the fix's own error is usbl_noise_m.
      const double p_m2 = ins_variance_m2();
      const double r_m2 = config_.usbl_noise_m * config_.usbl_noise_m;
      const double gain = p_m2 + r_m2 > 0.0 ? p_m2 / (p_m2 + r_m2) : 1.0;
      const Eigen::Vector2d fix_error_m =
          config_.usbl_noise_m * Eigen::Vector2d(usbl_rng_.Gaussian(), usbl_rng_.Gaussian());
      ins_error_m_ += gain * (fix_error_m - ins_error_m_);
      variance_after_fix_m2_ = (1.0 - gain) * p_m2;
      since_fix_s_ = 0.0;
      fix_since_last_sample_ = true;
    }
  }
}

void NavErrorModel::DrawJumpsUpTo(double t_s) {
  const double rate_per_s = config_.random_jumps_per_hour / 3600.0;
  while (next_jump_s_ <= t_s) {
    DgpsJump jump;
    jump.start_s = next_jump_s_;
    const double magnitude_m =
        config_.jump_min_m + (config_.jump_max_m - config_.jump_min_m) * jump_rng_.Uniform();
    const double direction_rad = kTwoPi * jump_rng_.Uniform();
    jump.duration_s =
        config_.jump_min_duration_s +
        (config_.jump_max_duration_s - config_.jump_min_duration_s) * jump_rng_.Uniform();
    jump.dx_m = magnitude_m * std::cos(direction_rad);
    jump.dy_m = magnitude_m * std::sin(direction_rad);
    random_jumps_.push_back(jump);
    next_jump_s_ += jump_rng_.Exponential(rate_per_s);
  }
}

void NavErrorModel::SaveState(ByteWriter& w) const {
  w.U64(config_.seed);
  w.U8(static_cast<uint8_t>(config_.kind));
  for (const Stream* s :
       {&position_rng_, &heading_rng_, &aux_rng_, &jump_rng_, &drift_rng_, &usbl_rng_}) {
    s->SaveState(w);
  }
  w.Bool(started_);
  w.F64(origin_s_);
  w.F64(last_t_s_);
  w.F64(noise_m_.x());
  w.F64(noise_m_.y());
  w.U32(static_cast<uint32_t>(random_jumps_.size()));
  for (const DgpsJump& j : random_jumps_) {
    w.F64(j.start_s);
    w.F64(j.duration_s);
    w.F64(j.dx_m);
    w.F64(j.dy_m);
  }
  w.F64(next_jump_s_);
  w.U64(first_live_jump_);
  w.F64(ins_t_s_);
  w.F64(ins_error_m_.x());
  w.F64(ins_error_m_.y());
  w.F64(drift_theta_rad_);
  w.U64(drift_ticks_);
  w.U64(fixes_);
  w.F64(since_fix_s_);
  w.F64(variance_after_fix_m2_);
  w.Bool(fix_since_last_sample_);
}

bool NavErrorModel::LoadState(ByteReader& r) {
  uint64_t seed = 0;
  uint8_t kind = 0;
  if (!r.U64(&seed, "nav error seed") || !r.U8(&kind, "nav error vehicle kind")) return false;
  if (seed != config_.seed || kind != static_cast<uint8_t>(config_.kind)) {
    return r.FailAt(r.offset() - 9, "nav error state is for seed " + std::to_string(seed) +
                                        " and vehicle kind " + std::to_string(kind) +
                                        ", this model has seed " + std::to_string(config_.seed) +
                                        " and kind " + std::string(VehicleKindName(config_.kind)) +
                                        " (another config?)");
  }
  for (Stream* s :
       {&position_rng_, &heading_rng_, &aux_rng_, &jump_rng_, &drift_rng_, &usbl_rng_}) {
    if (!s->LoadState(r)) return false;
  }
  if (!r.Bool(&started_, "nav error started") || !ReadFinite(r, &origin_s_, "nav error origin_s") ||
      !ReadFinite(r, &last_t_s_, "nav error last_t_s") ||
      !ReadFinite(r, &noise_m_.x(), "nav error noise x_m") ||
      !ReadFinite(r, &noise_m_.y(), "nav error noise y_m")) {
    return false;
  }
  uint32_t n = 0;
  if (!r.Count(&n, 4 * 8, "nav error random jump count")) return false;
  random_jumps_.assign(n, DgpsJump{});
  for (DgpsJump& j : random_jumps_) {
    if (!ReadFinite(r, &j.start_s, "random jump start_s") ||
        !ReadFinite(r, &j.duration_s, "random jump duration_s") ||
        !ReadFinite(r, &j.dx_m, "random jump dx_m") ||
        !ReadFinite(r, &j.dy_m, "random jump dy_m")) {
      return false;
    }
  }
  // Infinite while no random jump is due.
  if (!r.F64(&next_jump_s_, "nav error next jump")) return false;
  if (std::isnan(next_jump_s_)) return r.FailAt(r.offset() - 8, "nav error next jump is NaN");
  uint64_t first_live = 0;
  if (!r.U64(&first_live, "nav error first live jump")) return false;
  if (first_live > random_jumps_.size()) {
    return r.FailAt(r.offset() - 8, "nav error first live jump " + std::to_string(first_live) +
                                        " is past the " + std::to_string(random_jumps_.size()) +
                                        " jumps drawn");
  }
  first_live_jump_ = static_cast<size_t>(first_live);
  return ReadFinite(r, &ins_t_s_, "nav error ins_t_s") &&
         ReadFinite(r, &ins_error_m_.x(), "nav error INS error x_m") &&
         ReadFinite(r, &ins_error_m_.y(), "nav error INS error y_m") &&
         ReadFinite(r, &drift_theta_rad_, "nav error drift direction") &&
         r.U64(&drift_ticks_, "nav error drift ticks") && r.U64(&fixes_, "nav error USBL fixes") &&
         ReadFinite(r, &since_fix_s_, "nav error time since fix") &&
         ReadFinite(r, &variance_after_fix_m2_, "nav error variance after fix") &&
         r.Bool(&fix_since_last_sample_, "nav error fix since last sample");
}

NavSample NavErrorModel::Measure(const TruePose& truth) {
  const double t_s = truth.t_s;
  assert(std::isfinite(t_s));
  assert(!started_ || t_s >= last_t_s_);
  const double sigma_m = config_.position_noise_m;
  const Eigen::Vector2d draw(position_rng_.Gaussian(), position_rng_.Gaussian());
  if (!started_) {
    started_ = true;
    origin_s_ = t_s;
    ins_t_s_ = t_s;
    if (has_ins() && config_.usbl_interval_s > 0.0) {
      // The INS was initialised from a USBL fix: it starts with that fix's error.
      const double r_m = config_.usbl_noise_m;
      ins_error_m_ = r_m * Eigen::Vector2d(usbl_rng_.Gaussian(), usbl_rng_.Gaussian());
      variance_after_fix_m2_ = r_m * r_m;
    }
    if (config_.random_jumps_per_hour > 0.0) {
      next_jump_s_ = t_s + jump_rng_.Exponential(config_.random_jumps_per_hour / 3600.0);
    }
    noise_m_ = sigma_m * draw;
  } else if (config_.position_noise_tau_s > 0.0) {
    const double a = std::exp(-(t_s - last_t_s_) / config_.position_noise_tau_s);
    noise_m_ = a * noise_m_ + std::sqrt(1.0 - a * a) * sigma_m * draw;
  } else {
    noise_m_ = sigma_m * draw;
  }
  last_t_s_ = t_s;
  AdvanceInsTo(t_s);
  DrawJumpsUpTo(t_s);

  // Random jumps start in order and last at most jump_max_duration_s: skip those long over.
  while (first_live_jump_ < random_jumps_.size() &&
         random_jumps_[first_live_jump_].start_s + config_.jump_max_duration_s < t_s) {
    ++first_live_jump_;
  }
  Eigen::Vector2d jump_m = Eigen::Vector2d::Zero();
  const auto add_if_active = [&](const DgpsJump& j) {
    if (t_s >= j.start_s && t_s < j.start_s + j.duration_s)
      jump_m += Eigen::Vector2d(j.dx_m, j.dy_m);
  };
  for (const DgpsJump& j : config_.jumps) add_if_active(j);
  for (size_t i = first_live_jump_; i < random_jumps_.size(); ++i) add_if_active(random_jumps_[i]);
  const Eigen::Vector2d error_m = ins_error_m_ + jump_m + noise_m_;

  NavSample s;
  s.x_m = truth.x_m + error_m.x();
  s.y_m = truth.y_m + error_m.y();
  s.heading_deg = Wrap360(truth.heading_deg + config_.heading_bias_deg +
                          config_.heading_noise_deg * heading_rng_.Gaussian());
  s.speed_mps = std::max(0.0, truth.speed_mps + config_.speed_noise_mps * aux_rng_.Gaussian());
  s.depth_m = std::max(0.0, truth.depth_m + config_.depth_noise_m * aux_rng_.Gaussian());
  s.altitude_m = std::max(0.0, truth.altitude_m + config_.altitude_noise_m * aux_rng_.Gaussian());
  if (has_ins()) {
    s.source = fix_since_last_sample_ ? NavSource::kUsbl : NavSource::kIns;
    s.position_stddev_m = std::sqrt(ins_variance_m2() + sigma_m * sigma_m);
  } else {
    s.source = NavSource::kDgps;
    s.position_stddev_m = sigma_m;
  }
  fix_since_last_sample_ = false;
  s.heading_stddev_deg = config_.heading_noise_deg;
  return s;
}

}  // namespace fls::sim
