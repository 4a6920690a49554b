// Image formation of the simulated FLS: for every beam and range sample, the seabed's
// reflectivity under the ground point, shaped by the vertical beam pattern around the tilt and
// the grazing angle from the sonar's height; the near-range water column and blind zone;
// objects with a bright highlight (stronger broadside for cylinders) and an acoustic shadow of
// the geometric length r*h/(H-h); multiplicative speckle (Rayleigh or K-distributed); per-ping
// changes of insonification (wave-driven pitch and roll, gain); optional echosounder blobs at
// fixed bearings and DVL streaks; a darker seam between heads. Deterministic for (seed, ping).
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "fls/sim/seabed.h"
#include "fls/sim/sonar_model.h"

namespace fls::sim {

struct InterferenceConfig {
  bool echosounder = false;
  std::vector<double> echosounder_bearings_deg;  // One per head when empty.
  double echosounder_probability = 0.7;          // Of a blob on a given ping, per bearing.
  bool dvl = false;
  std::vector<double> dvl_bearings_deg;  // Three across the fan when empty.
};

// Where the sonar is for one ping.
struct PingGeometry {
  double x_m = 0.0;  // Local frame.
  double y_m = 0.0;
  double heading_deg = 0.0;  // Of the sonar's axis.
  double height_m = 5.0;     // Of the sonar above the seabed.
  double range_m = 30.0;
  double tilt_deg = 10.0;  // Down from horizontal.
};

class SonarRenderer {
 public:
  // `bits` is 8 or 16; `variability` scales the per-ping insonification changes (0: none).
  SonarRenderer(const SonarModel& model, int beams, int samples, int bits, uint64_t seed,
                InterferenceConfig interference, double variability);

  // Renders ping number `ping` into `*image` (samples x beams, CV_8UC1 or CV_16UC1).
  void Render(const SeabedMap& seabed, const std::vector<SeabedObject>& objects,
              const PingGeometry& geometry, uint64_t ping, cv::Mat* image) const;

  const std::vector<double>& bearings_deg() const { return bearings_deg_; }
  const InterferenceConfig& interference() const { return interference_; }
  int beams() const { return beams_; }
  int samples() const { return samples_; }

 private:
  SonarModel model_;
  int beams_;
  int samples_;
  int bits_;
  uint64_t seed_;
  InterferenceConfig interference_;
  double variability_;
  std::vector<double> bearings_deg_;
  std::vector<float> seam_gain_;  // Per beam.
  std::vector<float> speckle_;    // Unit-mean amplitudes, indexed by a fast hash.
  std::vector<float> noise_;      // Rayleigh, unit mean.
};

}  // namespace fls::sim
