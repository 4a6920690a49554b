#include "fls/subsea/helm.h"

#include <cassert>

namespace fls::subsea {

Status SimulatorHelm::Steerable() const {
  if (sim_->config().scenario() == "static") {
    return Status::Unavailable(
        "the simulated sonar is static (scenario static): it cannot be steered");
  }
  return Status::Ok();
}

Eigen::Vector2d SimulatorHelm::position_m() const {
  const sim::TruePose& p = sim_->true_pose();
  return {p.x_m, p.y_m};
}

uint64_t SimulatorHelm::FlyDetour(std::vector<Eigen::Vector2d> waypoints) {
  return sim_->InsertDetour(std::move(waypoints));
}

uint64_t UnsteerableHelm::FlyDetour(std::vector<Eigen::Vector2d> /*waypoints*/) {
  assert(false && "FlyDetour on a helm that cannot steer");
  return 0;
}

}  // namespace fls::subsea
