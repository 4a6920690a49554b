#include "fls/sim/sonar_model.h"

#include <cmath>
#include <numbers>

namespace fls::sim {

std::vector<double> SonarModel::Bearings(int beam_count) const {
  std::vector<double> b(beam_count);
  const double half = fov_deg / 2.0;
  for (int i = 0; i < beam_count; ++i) {
    const double u = beam_count > 1 ? -1.0 + 2.0 * i / (beam_count - 1) : 0.0;
    // Warped spacing: u + w * u^3, renormalised, keeps the ends at +-half and packs the centre.
    const double w = bearing_warp;
    b[i] = half * (u + w * u * u * u) / (1.0 + w);
  }
  return b;
}

std::vector<double> SonarModel::HeadCentresDeg() const {
  std::vector<double> c;
  for (int h = 0; h < heads; ++h) c.push_back(-fov_deg / 2 + fov_deg * (h + 0.5) / heads);
  return c;
}

std::vector<double> SonarModel::SeamsDeg() const {
  std::vector<double> s;
  for (int h = 1; h < heads; ++h) s.push_back(-fov_deg / 2 + fov_deg * h / heads);
  return s;
}

std::vector<std::string> SonarModelNames() {
  return {"blueview-p900-130", "reson-7128", "oculus-m750d"};
}

Result<SonarModel> SonarModelByName(const std::string& name) {
  SonarModel m;
  m.name = name;
  if (name == "blueview-p900-130") {
    // 900 kHz, 130 deg from two heads, 50 m, about 5 cm range resolution; noisy (paper 5.1).
    m.fov_deg = 130;
    m.max_range_m = 50;
    m.default_range_m = 40;
    m.beams = 512;
    m.samples = 1024;
    m.max_ping_rate_hz = 15;
    m.default_ping_rate_hz = 10;
    m.heads = 2;
    m.vertical_beamwidth_deg = 20;
    m.default_tilt_deg = 10;
    m.speckle_shape = 3.0;
    m.noise_floor = 10;
    return m;
  }
  if (name == "reson-7128") {
    // SeaBat 7128: 128 deg, up to 100 m (200 m max), finer range (2.5 cm), less noise (5.1).
    m.fov_deg = 128;
    m.max_range_m = 100;
    m.default_range_m = 50;
    m.beams = 256;
    m.samples = 2000;
    m.max_ping_rate_hz = 50;
    m.default_ping_rate_hz = 10;
    m.heads = 1;
    m.vertical_beamwidth_deg = 15;
    m.default_tilt_deg = 8;
    m.speckle_shape = 0.0;
    m.noise_floor = 4;
    return m;
  }
  if (name == "oculus-m750d") {
    // Oculus M750d (low frequency): 130 deg, 512 beams unevenly spaced, up to 40 Hz.
    m.fov_deg = 130;
    m.max_range_m = 120;
    m.default_range_m = 30;
    m.beams = 512;
    m.samples = 800;
    m.max_ping_rate_hz = 40;
    m.default_ping_rate_hz = 15;
    m.heads = 1;
    m.vertical_beamwidth_deg = 20;
    m.default_tilt_deg = 10;
    m.bearing_warp = 0.35;
    m.speckle_shape = 6.0;
    m.noise_floor = 6;
    return m;
  }
  std::string names;
  for (const auto& n : SonarModelNames()) names += (names.empty() ? "" : ", ") + n;
  return Status::InvalidArgument("unknown sonar '" + name + "'; known: " + names);
}

}  // namespace fls::sim
