#include "fls/subsea/projector.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace fls::subsea {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

// Fractional beam index of `bearing_deg` in an ascending table; -1 outside it.
double BeamIndex(const std::vector<double>& table, double bearing_deg) {
  if (table.size() < 2 || bearing_deg < table.front() || bearing_deg > table.back()) return -1.0;
  const auto it = std::upper_bound(table.begin(), table.end(), bearing_deg);
  const size_t hi = std::min<size_t>(static_cast<size_t>(it - table.begin()), table.size() - 1);
  const size_t lo = hi - 1;
  const double span = table[hi] - table[lo];
  return static_cast<double>(lo) + (span > 0 ? (bearing_deg - table[lo]) / span : 0.0);
}

template <typename T>
double Bilinear(const cv::Mat& image, double row, double col) {
  const int r0 = static_cast<int>(row), c0 = static_cast<int>(col);
  const int r1 = std::min(r0 + 1, image.rows - 1), c1 = std::min(c0 + 1, image.cols - 1);
  const double fr = row - r0, fc = col - c0;
  const double a = image.at<T>(r0, c0), b = image.at<T>(r0, c1);
  const double c = image.at<T>(r1, c0), d = image.at<T>(r1, c1);
  return (a * (1 - fc) + b * fc) * (1 - fr) + (c * (1 - fc) + d * fc) * fr;
}

}  // namespace

SonarPose2d SonarPoseFromVehicle(double easting_m, double northing_m, double vehicle_heading_deg,
                                 const SonarMount& mount) {
  const double h = vehicle_heading_deg * kDegToRad;
  // Forward is (sin h, cos h) in (east, north); starboard is (cos h, -sin h).
  SonarPose2d p;
  p.easting_m = easting_m + mount.lever_x_m * std::sin(h) + mount.lever_y_m * std::cos(h);
  p.northing_m = northing_m + mount.lever_x_m * std::cos(h) - mount.lever_y_m * std::sin(h);
  p.heading_deg = vehicle_heading_deg + mount.pan_deg;
  return p;
}

GridRaster ProjectFrame(const SonarFrame& frame, const SonarPose2d& pose, double cell_m,
                        const FanCut& cut) {
  GridRaster out;
  if (frame.image.empty() || frame.bearings_deg.size() != static_cast<size_t>(frame.beams()) ||
      frame.beams() < 2 || frame.range_resolution_m <= 0.0) {
    return out;
  }
  const double r_min = std::max(frame.range_start_m, cut.near_m);
  const double r_max = frame.range_max_m();
  const double b_min = frame.bearings_deg.front() + cut.edge_deg;
  const double b_max = frame.bearings_deg.back() - cut.edge_deg;
  if (r_min >= r_max || b_min >= b_max) return out;

  const double h = pose.heading_deg * kDegToRad;
  const double fe = std::sin(h), fn = std::cos(h);   // Forward unit vector (east, north).
  const double se = std::cos(h), sn = -std::sin(h);  // Starboard unit vector.

  // Bounding box of the fan: its apex plus points along the far arc and the edges.
  double e_lo = pose.easting_m, e_hi = pose.easting_m, n_lo = pose.northing_m,
         n_hi = pose.northing_m;
  for (int i = 0; i <= 32; ++i) {
    const double b = (b_min + (b_max - b_min) * i / 32.0) * kDegToRad;
    for (double r : {r_min, r_max}) {
      const double fwd = r * std::cos(b), stb = r * std::sin(b);
      const double e = pose.easting_m + fwd * fe + stb * se;
      const double n = pose.northing_m + fwd * fn + stb * sn;
      e_lo = std::min(e_lo, e), e_hi = std::max(e_hi, e);
      n_lo = std::min(n_lo, n), n_hi = std::max(n_hi, n);
    }
  }
  const int64_t col0 = static_cast<int64_t>(std::floor(e_lo / cell_m));
  const int64_t col1 = static_cast<int64_t>(std::floor(e_hi / cell_m)) + 1;
  const int64_t row0 = static_cast<int64_t>(std::floor(-n_hi / cell_m));
  const int64_t row1 = static_cast<int64_t>(std::floor(-n_lo / cell_m)) + 1;
  out.col0 = col0;
  out.row0 = row0;
  out.values =
      cv::Mat::zeros(static_cast<int>(row1 - row0), static_cast<int>(col1 - col0), CV_8UC1);
  out.mask = cv::Mat::zeros(out.values.size(), CV_8UC1);

  const bool sixteen = frame.image.depth() == CV_16U;
  const double max_row = frame.samples() - 1;
  for (int y = 0; y < out.values.rows; ++y) {
    const double n = -(static_cast<double>(row0 + y) + 0.5) * cell_m - pose.northing_m;
    uint8_t* v = out.values.ptr<uint8_t>(y);
    uint8_t* m = out.mask.ptr<uint8_t>(y);
    for (int x = 0; x < out.values.cols; ++x) {
      const double e = (static_cast<double>(col0 + x) + 0.5) * cell_m - pose.easting_m;
      const double fwd = e * fe + n * fn;
      const double stb = e * se + n * sn;
      const double r = std::hypot(fwd, stb);
      if (r < r_min || r > r_max) continue;
      const double bearing = std::atan2(stb, fwd) / kDegToRad;
      if (bearing < b_min || bearing > b_max) continue;
      const double beam = BeamIndex(frame.bearings_deg, bearing);
      if (beam < 0) continue;
      const double row =
          std::clamp((r - frame.range_start_m) / frame.range_resolution_m - 0.5, 0.0, max_row);
      const double value = sixteen ? Bilinear<uint16_t>(frame.image, row, beam) / 256.0
                                   : Bilinear<uint8_t>(frame.image, row, beam);
      v[x] = static_cast<uint8_t>(std::clamp(std::lround(value), 0L, 255L));
      m[x] = 255;
    }
  }
  return out;
}

}  // namespace fls::subsea
