#include "fls/subsea/nav_filter.h"

#include "fls/common/byte_codec.h"

#include <algorithm>
#include <cmath>

namespace fls::subsea {
NavSample NavFilter::Filter(const NavSample& measured, double t_s) {
  NavSample out = measured;
  const double z[2] = {measured.x_m, measured.y_m};
  // Measurement noise: what the navigation says of itself, or the configured tolerance.
  const double sigma =
      measured.position_stddev_m > 0 ? measured.position_stddev_m : config_.tolerance_m / 3.0;
  const double r = sigma * sigma;
  if (!started_) {
    started_ = true;
    t_s_ = t_s;
    heading_deg_ = measured.heading_deg;
    Reset(z, r);
    last_repaired_ = false;
    return out;
  }
  const double dt = std::max(0.0, t_s - t_s_);
  t_s_ = t_s;
  // Predict each axis with a constant-velocity model; the acceleration bound is the process
  // noise.
  const double q = config_.max_accel_mps2 * config_.max_accel_mps2;
  double d2 = 0.0, innovation2 = 0.0;
  for (Axis& a : axes_) {
    a.p += a.v * dt;
    a.v = std::clamp(a.v, -config_.max_speed_mps, config_.max_speed_mps);
    const double p00 =
        a.P[0][0] + dt * (a.P[0][1] + a.P[1][0]) + dt * dt * a.P[1][1] + q * dt * dt * dt * dt / 4;
    const double p01 = a.P[0][1] + dt * a.P[1][1] + q * dt * dt * dt / 2;
    const double p11 = a.P[1][1] + q * dt * dt;
    a.P[0][0] = p00;
    a.P[0][1] = a.P[1][0] = p01;
    a.P[1][1] = p11;
  }
  for (int i = 0; i < 2; ++i) {
    const double y = z[i] - axes_[i].p;
    d2 += y * y / (axes_[i].P[0][0] + r);
    innovation2 += y * y;
  }
  // A jump: outside 4 sigma of the prediction and farther from it than the vehicle could have
  // strayed since its last good sample (noise, plus the acceleration bound over that time).
  // The physical bound does not widen with the filter's own uncertainty while it dead-reckons,
  // so a jump that lasts a few seconds cannot creep in.
  const double since_good_s = rejecting_since_s_ >= 0 ? t_s - rejecting_since_s_ + dt : dt;
  const double bound_m = config_.tolerance_m + 3.0 * std::sqrt(r) +
                         0.5 * config_.max_accel_mps2 * since_good_s * since_good_s;
  bool jump = d2 > 16.0 && innovation2 > bound_m * bound_m;
  if (!jump && rejecting_since_s_ >= 0) {
    // The physical bound grows while the filter dead-reckons; a measurement still displaced by
    // about the jump first seen is the same jump, not the vehicle's own manoeuvre.
    const double noise_m = config_.tolerance_m + 3.0 * std::sqrt(r);
    const double dx = z[0] - axes_[0].p - jump_m_[0], dy = z[1] - axes_[1].p - jump_m_[1];
    jump = innovation2 > noise_m * noise_m && dx * dx + dy * dy < bound_m * bound_m &&
           dx * dx + dy * dy < 0.25 * innovation2;
  }
  const bool lasted = rejecting_since_s_ >= 0 && t_s - rejecting_since_s_ >= config_.reacquire_s;
  if (jump && !lasted) {
    if (rejecting_since_s_ < 0) {
      rejecting_since_s_ = t_s;
      jump_m_[0] = z[0] - axes_[0].p;
      jump_m_[1] = z[1] - axes_[1].p;
    }
    last_repaired_ = true;
    ++repaired_;
  } else if (jump) {
    ++reacquired_;  // It has lasted too long to be a jump: follow the measurements again.
    Reset(z, r);
    rejecting_since_s_ = -1.0;
    last_repaired_ = false;
  } else if (rejecting_since_s_ >= 0) {
    // Back from a jump: take the position, keep the velocity, reset the position variance.
    for (int i = 0; i < 2; ++i) {
      axes_[i].p = z[i];
      axes_[i].P[0][0] = r;
      axes_[i].P[0][1] = axes_[i].P[1][0] = 0.0;
    }
    rejecting_since_s_ = -1.0;
    last_repaired_ = false;
  } else {
    for (int i = 0; i < 2; ++i) {
      Axis& a = axes_[i];
      const double s = a.P[0][0] + r;
      const double k0 = a.P[0][0] / s, k1 = a.P[1][0] / s;
      const double y = z[i] - a.p;
      a.p += k0 * y;
      a.v += k1 * y;
      const double p00 = (1 - k0) * a.P[0][0];
      const double p01 = (1 - k0) * a.P[0][1];
      const double p11 = a.P[1][1] - k1 * a.P[0][1];
      a.P[0][0] = p00;
      a.P[0][1] = a.P[1][0] = p01;
      a.P[1][1] = p11;
    }
    rejecting_since_s_ = -1.0;
    last_repaired_ = false;
  }
  out.x_m = axes_[0].p;
  out.y_m = axes_[1].p;
  out.position_stddev_m = std::sqrt(std::max(axes_[0].P[0][0], axes_[1].P[0][0]));
  // Lat/lon belong to the raw position; the caller derives them from x/y.
  out.lat_deg = 0.0;
  out.lon_deg = 0.0;
  const double tau = config_.heading_time_constant_s;
  const double k = tau > 0 && dt > 0 ? dt / (tau + dt) : 1.0;
  heading_deg_ = std::fmod(
      heading_deg_ + k * std::remainder(measured.heading_deg - heading_deg_, 360.0) + 360.0, 360.0);
  out.heading_deg = heading_deg_;
  return out;
}

void NavFilter::Reset(const double z[2], double r) {
  for (int i = 0; i < 2; ++i) {
    axes_[i].p = z[i];
    axes_[i].v = 0.0;
    axes_[i].P[0][0] = r;
    axes_[i].P[0][1] = axes_[i].P[1][0] = 0.0;
    axes_[i].P[1][1] = config_.max_speed_mps * config_.max_speed_mps;
  }
}

void NavFilter::SaveState(ByteWriter& w) const {
  w.Bool(started_);
  w.F64(t_s_);
  for (const Axis& a : axes_) {
    w.F64(a.p);
    w.F64(a.v);
    for (const auto& row : a.P) {
      for (double x : row) w.F64(x);
    }
  }
  w.F64(heading_deg_);
  w.F64(rejecting_since_s_);
  w.Bool(last_repaired_);
  w.U64(repaired_);
  w.U64(reacquired_);
}

bool NavFilter::LoadState(ByteReader& r) {
  r.Bool(&started_, "nav filter started");
  r.F64(&t_s_, "nav filter time");
  for (Axis& a : axes_) {
    r.F64(&a.p, "nav filter position");
    r.F64(&a.v, "nav filter velocity");
    for (auto& row : a.P) {
      for (double& x : row) r.F64(&x, "nav filter covariance");
    }
  }
  r.F64(&heading_deg_, "nav filter heading");
  r.F64(&rejecting_since_s_, "nav filter rejecting since");
  r.Bool(&last_repaired_, "nav filter last repaired");
  r.U64(&repaired_, "nav filter repaired");
  r.U64(&reacquired_, "nav filter reacquired");
  return r.ok();
}

}  // namespace fls::subsea
