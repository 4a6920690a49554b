// The built-in minimal synthetic sonar: a vehicle that follows waypoints at constant speed
// over a procedural seabed (sand ripples, texture, a few bright objects) and a fan-shaped
// sonar with multiplicative speckle. Deterministic for a seed. The full simulator (with
// shadows, interference, navigation errors and ground truth files) supersedes it as the
// default source; this one stays as the small, fast source of tests.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <optional>
#include <random>
#include <vector>

#include "fls/common/sonar_frame.h"
#include "fls/proto/config.pb.h"

namespace fls::subsea {

// A point object on the seabed, local frame.
struct SyntheticTarget {
  double x_m = 0.0;
  double y_m = 0.0;
  double radius_m = 0.6;
};

class SyntheticSource {
 public:
  explicit SyntheticSource(const config::SyntheticSourceConfig& config);

  // The next ping, or nullopt once `frames` pings were made. The frame's nav is the true
  // pose (local x/y; lat/lon are left to the caller, who knows the mission origin).
  std::optional<SonarFrame> Next();

  // Settings for the pings that follow.
  void SetRange(double range_m) { range_m_ = range_m; }
  void SetTilt(double tilt_deg) { tilt_deg_ = tilt_deg; }
  double range_m() const { return range_m_; }
  double tilt_deg() const { return tilt_deg_; }

  // Interrupts the route for a short cross pattern of half-size `radius_m` centred on
  // (x_m, y_m), then resumes the planned leg. Returns an id that DetourDone() reports.
  uint64_t GoBack(double x_m, double y_m, double radius_m);
  // The ids of detours completed since the last call.
  std::vector<uint64_t> TakeCompletedDetours();
  bool on_detour() const { return !detour_ids_.empty(); }

  const std::vector<SyntheticTarget>& targets() const { return targets_; }
  uint64_t frames_made() const { return next_ping_; }
  bool done() const { return next_ping_ >= config_.frames(); }
  Eigen::Vector2d position() const { return position_; }
  double heading_deg() const { return heading_deg_; }

  // Seabed reflectivity at a local point, 0..1.
  double Reflectivity(double x_m, double y_m) const;

 private:
  void Step(double dt_s);

  config::SyntheticSourceConfig config_;
  std::vector<double> bearings_deg_;
  std::vector<SyntheticTarget> targets_;
  std::mt19937_64 rng_;
  uint64_t next_ping_ = 0;
  double range_m_;
  double tilt_deg_;
  Eigen::Vector2d position_;
  double heading_deg_;
  struct Waypoint {
    Eigen::Vector2d xy;
    uint64_t detour_id = 0;  // Non-zero: the last waypoint of that detour.
  };
  std::deque<Waypoint> route_;
  std::vector<uint64_t> detour_ids_;  // Detours in progress.
  std::vector<uint64_t> completed_detours_;
  uint64_t next_detour_id_ = 1;
};

}  // namespace fls::subsea
