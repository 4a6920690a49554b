// The forward-looking sonars the simulator imitates, after the paper's section 2.1 and 5 and
// the makers' data: field of view, range, beams, range samples, ping rate, heads, vertical
// beam width and noise character. Every field can be overridden by the simulator config.
#pragma once

#include <string>
#include <vector>

#include "fls/common/status.h"

namespace fls::sim {

struct SonarModel {
  std::string name;
  double fov_deg = 130.0;
  double max_range_m = 50.0;
  double min_range_m = 1.0;
  double default_range_m = 30.0;
  int beams = 512;
  int samples = 1024;
  double max_ping_rate_hz = 15.0;
  double default_ping_rate_hz = 10.0;
  int heads = 1;  // > 1: heads side by side, a darker seam between them.
  double vertical_beamwidth_deg = 20.0;
  double default_tilt_deg = 10.0;
  double bearing_warp = 0.0;   // 0: even bearings; > 0: denser at the centre (Oculus-like).
  double speckle_shape = 0.0;  // 0: Rayleigh; > 0: K-distributed with this shape (spikier).
  double noise_floor = 6.0;    // Additive electronic noise, 8-bit counts.
  double gain = 1.0;           // Overall brightness.

  // `beams` bearings in degrees, ascending, spanning the field of view.
  std::vector<double> Bearings(int beam_count) const;
  // The bearings of the head centres and of the seams between heads.
  std::vector<double> HeadCentresDeg() const;
  std::vector<double> SeamsDeg() const;
};

// The model called `name` (blueview-p900-130, reson-7128, oculus-m750d); an error lists them.
Result<SonarModel> SonarModelByName(const std::string& name);
std::vector<std::string> SonarModelNames();

}  // namespace fls::sim
