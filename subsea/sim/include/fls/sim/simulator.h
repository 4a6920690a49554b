// The sonar simulator as a FrameSource: a vehicle flies a scenario's trajectory over a
// generated seabed with mine-like objects and clutter; each ping is rendered from the true
// pose and carries the measured (erroneous) navigation; the ground truth is kept beside it.
// The same config gives identical frames; another seed gives other data.
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "fls/common/byte_codec.h"
#include "fls/common/frame_source.h"
#include "fls/common/geo.h"
#include "fls/proto/config.pb.h"
#include "fls/sim/nav_errors.h"
#include "fls/sim/seabed.h"
#include "fls/sim/sonar_model.h"
#include "fls/sim/sonar_renderer.h"
#include "fls/sim/trajectory.h"

namespace fls::sim {

// Checks a simulator config; the message names the field.
Status ValidateSimulatorConfig(const config::SimulatorConfig& config);

class Simulator final : public FrameSource {
 public:
  // `config` must be valid; `origin` is the mission origin (local 0, 0).
  static Result<std::unique_ptr<Simulator>> Create(const config::SimulatorConfig& config,
                                                   const geo::LatLon& origin);

  std::optional<SonarFrame> Next() override;
  const Status& status() const override { return status_; }
  std::string Describe() const override;
  double Progress() const override {
    return static_cast<double>(next_ping_) / static_cast<double>(config_.frames());
  }
  // Range within the sonar's limits and tilt within 0..60 deg; the next ping uses them.
  Status SetRange(double range_m) override;
  Status SetTilt(double tilt_deg) override;

  // Steering (a GO BACK's second look, planned by the mission executor in fls-subsea): the
  // vehicle leaves the plan to fly `waypoints` (local frame), returns and resumes the plan where
  // it left it; as Trajectory::InsertDetour, whose id it returns.
  uint64_t InsertDetour(std::vector<Eigen::Vector2d> waypoints) {
    return trajectory_.InsertDetour(std::move(waypoints));
  }
  std::vector<uint64_t> TakeCompletedDetours() { return trajectory_.TakeCompletedDetours(); }
  bool on_detour() const { return trajectory_.on_detour(); }
  // The vehicle's motion (turn radius, progress along the plan).
  const Trajectory& trajectory() const { return trajectory_; }

  // `frames` pings of the planned mission; pings flown on a GO BACK detour come on top (at
  // most kMaxDetourPings in all), so a second look does not cut the survey short.
  bool done() const { return next_ping_ >= config_.frames() + detour_pings_; }
  uint64_t frames_made() const { return next_ping_; }
  uint64_t detour_pings() const { return detour_pings_; }
  static constexpr uint64_t kMaxDetourPings = 100000;
  double ping_interval_s() const { return 1.0 / ping_rate_hz_; }
  double range_m() const { return range_m_; }
  double tilt_deg() const { return tilt_deg_; }
  double speed_mps() const { return config_.speed_mps(); }
  const TruePose& true_pose() const { return trajectory_.pose(); }
  const SonarModel& model() const { return model_; }
  const std::vector<SeabedObject>& objects() const { return objects_; }
  const SeabedMap& seabed() const { return seabed_; }
  const SonarRenderer& renderer() const { return renderer_; }
  const geo::LocalFrame& frame() const { return frame_; }
  const config::SimulatorConfig& config() const { return config_; }

  // The ground truth so far, as fls-sim's --truth file: origin, targets (the contract's keys),
  // sonar, scenario, seed, and the true and measured pose of every frame made.
  nlohmann::json TruthJson() const;

  // Appends the simulator's mutable state (what its config does not determine: the pings made,
  // range, tilt, pan, the trajectory's progress and detours, the navigation errors' random
  // streams and state, the ground truth recorded so far) to `w`.
  void SaveState(ByteWriter& w) const;
  // Restores what SaveState wrote, into a simulator made from the same config. False with r's
  // error set (ByteReader::Fail) when the bytes do not decode or do not fit this simulator;
  // this simulator is then left in an unspecified state and should be discarded.
  bool LoadState(ByteReader& r);

 private:
  Simulator(const config::SimulatorConfig& config, geo::LocalFrame frame, SonarModel model,
            TrajectoryConfig trajectory, NavErrorConfig nav, SeabedMap seabed,
            std::vector<SeabedObject> objects, double height_m);

  config::SimulatorConfig config_;
  geo::LocalFrame frame_;
  SonarModel model_;
  Trajectory trajectory_;
  NavErrorModel nav_;
  SeabedMap seabed_;
  std::vector<SeabedObject> objects_;
  SonarRenderer renderer_;
  double height_m_;
  double pan_deg_ = 0.0;
  double ping_rate_hz_;
  double range_m_;
  double tilt_deg_;
  uint64_t next_ping_ = 0;
  Status status_;
  uint64_t detour_pings_ = 0;  // Pings made on a detour.
  nlohmann::json frames_truth_ = nlohmann::json::array();
};

}  // namespace fls::sim
