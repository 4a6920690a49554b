// What the vehicle's navigation reports, given where it truly is: an ASV's DGPS (white or
// correlated noise, occasional jumps of several metres, heading noise and bias) or an ROV's or
// AUV's INS (a slowly wandering drift, pulled back by periodic USBL fixes). The true pose stays
// with the caller, so truth and measurement are kept side by side. Deterministic for a seed.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <random>
#include <string_view>
#include <vector>

#include "fls/common/byte_codec.h"
#include "fls/common/sonar_frame.h"
#include "fls/common/status.h"
#include "fls/sim/trajectory.h"

namespace fls::sim {

enum class VehicleKind { kAsv, kRov, kAuv };

// "asv" | "rov" | "auv"; anything else is InvalidArgument listing the valid names.
Result<VehicleKind> ParseVehicleKind(std::string_view name);
// The name ParseVehicleKind accepts for `kind`.
std::string_view VehicleKindName(VehicleKind kind);

// A position jump: for start_s <= t < start_s + duration_s the measured position is off by
// (dx_m, dy_m) (east, north) on top of the other errors.
struct DgpsJump {
  double start_s = 0.0;
  double duration_s = 0.0;
  double dx_m = 0.0;
  double dy_m = 0.0;
};

// Error model settings; all sigmas are 1-sigma, position ones per axis. The member defaults are
// For(VehicleKind::kAsv).
struct NavErrorConfig {
  VehicleKind kind = VehicleKind::kAsv;
  // White position noise (per axis), or first-order Gauss-Markov noise of the same standard
  // deviation when position_noise_tau_s > 0 (its correlation time).
  double position_noise_m = 0.3;
  double position_noise_tau_s = 0.0;
  double heading_noise_deg = 0.5;
  double heading_bias_deg = 0.3;  // Added to every measured heading.
  double speed_noise_mps = 0.05;
  double depth_noise_m = 0.0;
  double altitude_noise_m = 0.1;
  // Jumps at given times (any vehicle kind), and jumps drawn at random: a Poisson process of
  // random_jumps_per_hour, each of a uniform magnitude in [jump_min_m, jump_max_m] in a uniform
  // direction, lasting a uniform [jump_min_duration_s, jump_max_duration_s].
  std::vector<DgpsJump> jumps;
  double random_jumps_per_hour = 4.0;
  double jump_min_m = 3.0;
  double jump_max_m = 8.0;
  double jump_min_duration_s = 2.0;
  double jump_max_duration_s = 6.0;
  // INS drift: the position error grows at ins_drift_mps in a direction drawn per seed that
  // wanders as a random walk of ins_drift_wander_deg_sqrt_s (per square-root second).
  double ins_drift_mps = 0.0;
  double ins_drift_wander_deg_sqrt_s = 0.2;
  // USBL fixes every usbl_interval_s (0: none) with usbl_noise_m per axis. A fix blends the INS
  // estimate toward the fix with a Kalman gain P / (P + usbl_noise_m^2), where P is the
  // filter's position variance (it grows as (ins_drift_mps * time since the last fix)^2 on top
  // of what was left after that fix): not a reset, so the error stays bounded but not zero.
  // With USBL the INS starts from a fix (error and variance of one fix); without, from truth.
  double usbl_interval_s = 0.0;
  double usbl_noise_m = 0.5;
  uint64_t seed = 1;

  // Defaults per vehicle:
  //   asv: DGPS, 0.3 m noise, heading 0.5 deg noise + 0.3 deg bias, 4 random jumps per hour;
  //   rov: PHINS-like INS, 0.02 m noise, heading 0.05 deg + 0.05 deg bias, drift 0.02 m/s,
  //        USBL every 10 s with 0.5 m noise, no jumps;
  //   auv: INS, drift 0.01 m/s, USBL every 30 s with 1 m noise (longer slant ranges), no jumps.
  static NavErrorConfig For(VehicleKind kind);

  // OK, or InvalidArgument naming the first bad field and its value.
  Status Validate() const;
};

// Turns true poses into what the navigation would report. Not thread-safe; copyable (a copy
// continues the same random streams).
class NavErrorModel {
 public:
  // `config` must pass Validate() (asserted).
  explicit NavErrorModel(NavErrorConfig config);

  // The measured navigation sample for `truth`. Calls must come with non-decreasing t_s
  // (asserted); the model's clock starts at the first call's t_s. Fills x_m, y_m, heading_deg
  // (in [0, 360)), speed_mps, depth_m, altitude_m (all three clamped at >= 0), source (kDgps
  // for the ASV; kIns for ROV/AUV, or kUsbl when a USBL fix was taken since the previous
  // sample) and the standard deviations a filter would report (which know nothing of jumps or
  // the heading bias). lat_deg / lon_deg are left 0: the caller knows the origin. Drift, USBL
  // fixes and random jumps run on their own schedule, so they do not depend on how often this
  // is called; the white noise is drawn per call.
  NavSample Measure(const TruePose& truth);

  const NavErrorConfig& config() const { return config_; }
  // The random jumps drawn so far (those starting at or before the latest Measure).
  const std::vector<DgpsJump>& random_jumps() const { return random_jumps_; }
  // The INS position error (estimate - truth, metres east/north) without noise or jumps, at the
  // latest Measure; zero for an ASV.
  Eigen::Vector2d ins_error_m() const { return ins_error_m_; }

  // Appends the state the config does not determine (the random streams, the clock, the
  // Gauss-Markov noise, the random jumps drawn, the INS error and filter state) to `w`.
  void SaveState(ByteWriter& w) const;
  // Restores what SaveState wrote, into a model made from the same config. False with r's
  // error set when the bytes do not decode or do not fit this model (another seed or vehicle
  // kind); this model is then left in an unspecified state.
  bool LoadState(ByteReader& r);

 private:
  // One random stream: mt19937_64 with an own uniform and Box-Muller, so the numbers do not
  // depend on the standard library's distributions.
  class Stream {
   public:
    explicit Stream(uint64_t seed) : engine_(seed) {}
    double Uniform();  // In [0, 1).
    double Gaussian();
    double Exponential(double rate);
    void SaveState(ByteWriter& w) const;
    bool LoadState(ByteReader& r);

   private:
    std::mt19937_64 engine_;
    bool has_spare_ = false;
    double spare_ = 0.0;
  };

  bool has_ins() const { return config_.kind != VehicleKind::kAsv; }
  void AdvanceInsTo(double t_s);  // Drift steps and USBL fixes up to t_s.
  void DrawJumpsUpTo(double t_s);
  double ins_variance_m2() const;

  NavErrorConfig config_;
  Stream position_rng_;
  Stream heading_rng_;
  Stream aux_rng_;  // Speed, depth, altitude.
  Stream jump_rng_;
  Stream drift_rng_;
  Stream usbl_rng_;

  bool started_ = false;
  double origin_s_ = 0.0;
  double last_t_s_ = 0.0;
  Eigen::Vector2d noise_m_ = Eigen::Vector2d::Zero();  // Gauss-Markov state.

  std::vector<DgpsJump> random_jumps_;
  double next_jump_s_ = std::numeric_limits<double>::infinity();
  size_t first_live_jump_ = 0;  // Earlier random jumps are over.

  // INS error state, valid at ins_t_s_.
  double ins_t_s_ = 0.0;
  Eigen::Vector2d ins_error_m_ = Eigen::Vector2d::Zero();
  double drift_theta_rad_ = 0.0;
  uint64_t drift_ticks_ = 0;
  uint64_t fixes_ = 0;
  double since_fix_s_ = 0.0;
  double variance_after_fix_m2_ = 0.0;
  bool fix_since_last_sample_ = false;
};

}  // namespace fls::sim
