// The vehicle's motion as the mission executor sees it: the few things a GO BACK needs from an
// autopilot (where the vehicle is, how tight it turns, fly these waypoints and come back). The
// simulator implements it here (SimulatorHelm); a real vehicle's autopilot driver would too.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "fls/common/status.h"
#include "fls/sim/simulator.h"

namespace fls::subsea {

// Not thread-safe; called from the vehicle's one thread.
class Helm {
 public:
  virtual ~Helm() = default;

  // OK when the vehicle can be steered; else Unavailable with a sentence saying why (a
  // recording replays the track it was made on).
  virtual Status Steerable() const = 0;
  // Where the vehicle is now: local frame (x east, y north), metres.
  virtual Eigen::Vector2d position_m() const = 0;
  // The tightest turn the vehicle flies, metres (> 0 when steerable).
  virtual double turn_radius_m() const = 0;
  // Interrupts the planned mission: flies straight legs through `waypoints` (local frame) in
  // order, then back to the point and heading where it left the plan, and resumes the plan from
  // there. A detour asked for during another one queues behind it. Returns the detour's id,
  // unique for this Helm. Call only when Steerable().
  virtual uint64_t FlyDetour(std::vector<Eigen::Vector2d> waypoints) = 0;
  // Ids of detours whose waypoints have all been flown since the last call, in order.
  virtual std::vector<uint64_t> TakeCompletedDetours() = 0;
  // True from FlyDetour until the vehicle is back on its planned route.
  virtual bool on_detour() const = 0;
};

// The simulated vehicle's helm: `*sim` flies the detours (Trajectory::InsertDetour). A static
// scenario (a sonar on a pier) cannot be steered. `*sim` must outlive this helm.
class SimulatorHelm final : public Helm {
 public:
  explicit SimulatorHelm(sim::Simulator* sim) : sim_(sim) {}

  Status Steerable() const override;
  Eigen::Vector2d position_m() const override;
  double turn_radius_m() const override { return sim_->trajectory().turn_radius_m(); }
  uint64_t FlyDetour(std::vector<Eigen::Vector2d> waypoints) override;
  std::vector<uint64_t> TakeCompletedDetours() override { return sim_->TakeCompletedDetours(); }
  bool on_detour() const override { return sim_->on_detour(); }

 private:
  sim::Simulator* sim_;
};

// A vehicle nobody can steer from here (a recording replayed): Steerable() answers `why`.
class UnsteerableHelm final : public Helm {
 public:
  explicit UnsteerableHelm(std::string why) : why_(std::move(why)) {}

  Status Steerable() const override { return Status::Unavailable(why_); }
  Eigen::Vector2d position_m() const override { return Eigen::Vector2d::Zero(); }
  double turn_radius_m() const override { return 0.0; }
  uint64_t FlyDetour(std::vector<Eigen::Vector2d> waypoints) override;
  std::vector<uint64_t> TakeCompletedDetours() override { return {}; }
  bool on_detour() const override { return false; }

 private:
  std::string why_;
};

}  // namespace fls::subsea
