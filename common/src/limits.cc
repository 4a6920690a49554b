#include "fls/common/limits.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <utility>
#include <vector>

namespace fls::limits {

std::string Num(double value) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", value);
  return buf;
}

Status CheckFrame(const SonarFrame& f) {
  const std::string at = "ping " + std::to_string(f.ping_id) + ": ";
  auto bad = [&](const std::string& m) { return Status::InvalidArgument(at + m); };
  if (f.beams() < 1 || f.beams() > kMaxBeams) {
    return bad(std::to_string(f.beams()) + " beams, outside 1.." + std::to_string(kMaxBeams));
  }
  if (f.samples() < 1 || f.samples() > kMaxSamples) {
    return bad(std::to_string(f.samples()) + " range samples per beam, outside 1.." +
               std::to_string(kMaxSamples));
  }
  if (f.bearings_deg.size() != static_cast<size_t>(f.beams())) {
    return bad(std::to_string(f.bearings_deg.size()) + " bearings for " +
               std::to_string(f.beams()) + " beams");
  }
  if (!(f.range_resolution_m > 0 && f.range_resolution_m <= kMaxRangeResolutionM)) {
    return bad("range_resolution_m " + Num(f.range_resolution_m) + " is outside (0, " +
               Num(kMaxRangeResolutionM) + "]");
  }
  if (!(f.range_start_m >= 0 && f.range_start_m < kMaxRangeM)) {
    return bad("range_start_m " + Num(f.range_start_m) + " is outside [0, " + Num(kMaxRangeM) +
               ")");
  }
  if (!(f.range_max_m() <= kMaxRangeM)) {
    return bad("the far range " + Num(f.range_max_m()) + " m (range_start_m " +
               Num(f.range_start_m) + " + " + std::to_string(f.samples()) + " samples x " +
               Num(f.range_resolution_m) + " m) is beyond " + Num(kMaxRangeM) + " m");
  }
  for (double b : f.bearings_deg) {
    if (!std::isfinite(b)) return bad("a bearing is not a finite number");
  }
  const double fov = f.bearings_deg.back() - f.bearings_deg.front();
  if (!(fov >= 0 && fov <= kMaxFieldOfViewDeg)) {
    return bad("bearings from " + Num(f.bearings_deg.front()) + " to " +
               Num(f.bearings_deg.back()) + " deg: the field of view must be 0.." +
               Num(kMaxFieldOfViewDeg) + " deg, ascending");
  }
  if (!(f.sound_speed_mps > 0 && f.sound_speed_mps <= kMaxSoundSpeedMps)) {
    return bad("sound_speed_mps " + Num(f.sound_speed_mps) + " is outside (0, " +
               Num(kMaxSoundSpeedMps) + "]");
  }
  return Status::Ok();
}

double FanBoxCells(const SonarFrame& f, double cell_m, double near_cut_m) {
  if (f.bearings_deg.empty() || !(cell_m > 0)) return INFINITY;
  const double far = f.range_max_m();
  const double near = std::min(far, std::max(f.range_start_m, near_cut_m));
  const double to_rad = std::numbers::pi / 180.0;
  // The fan's outline from the sonar (the apex, which the projector's box holds too): both
  // arcs, sampled. Its grid-aligned box depends on the heading, so the largest over headings.
  std::vector<std::pair<double, double>> outline = {{0.0, 0.0}};
  constexpr int kArcPoints = 32;
  const double b0 = f.bearings_deg.front(), b1 = f.bearings_deg.back();
  for (int i = 0; i <= kArcPoints; ++i) {
    const double b = (b0 + (b1 - b0) * i / kArcPoints) * to_rad;
    for (double r : {near, far}) outline.emplace_back(r * std::cos(b), r * std::sin(b));
  }
  double largest = 0.0;
  constexpr int kHeadings = 72;  // Every 2.5 deg over half a turn (the box repeats after).
  for (int k = 0; k < kHeadings; ++k) {
    const double h = k * std::numbers::pi / kHeadings;
    const double c = std::cos(h), s = std::sin(h);
    double e_lo = 0, e_hi = 0, n_lo = 0, n_hi = 0;
    for (const auto& [fwd, stb] : outline) {
      const double e = fwd * s + stb * c, n = fwd * c - stb * s;
      e_lo = std::min(e_lo, e), e_hi = std::max(e_hi, e);
      n_lo = std::min(n_lo, n), n_hi = std::max(n_hi, n);
    }
    // Two cells more each way: the box is rounded out to whole cells at both ends.
    largest = std::max(largest, (e_hi - e_lo + 2 * cell_m) * (n_hi - n_lo + 2 * cell_m));
  }
  // Between sampled headings (and arc points) the box can be a little larger.
  return 1.05 * largest / (cell_m * cell_m);
}

Status CheckCellForFrame(double cell_m, const SonarFrame& f, double near_cut_m,
                         const std::string& what) {
  if (!(cell_m > 0 && cell_m < kMaxCellM)) {
    return Status::OutOfRange(what + " " + Num(cell_m) + " m is outside (0, " +
                                   Num(kMaxCellM) + ")");
  }
  const double finest_by_resolution = kMinCellOverRangeResolution * f.range_resolution_m;
  // The cell at which the fan's box holds kMaxCellsPerPing cells (the box grows as 1/cell^2).
  const double cells = FanBoxCells(f, cell_m, near_cut_m);
  const double finest_by_size = 1.0005 * cell_m * std::sqrt(cells / kMaxCellsPerPing);
  const double finest = std::max({finest_by_resolution, finest_by_size, kMinCellM});
  const std::string sonar = f.sonar_model.empty() ? "the sonar" : f.sonar_model;
  const std::string use = "; use at least " + Num(finest) + " m";
  if (cell_m < finest_by_resolution) {
    return Status::OutOfRange(what + " " + Num(cell_m) + " m is finer than " +
                                   Num(kMinCellOverRangeResolution) + " of " + sonar +
                                   "'s range resolution (" + Num(f.range_resolution_m) +
                                   " m): finer cells hold no more detail" + use);
  }
  if (cell_m < kMinCellM) {
    return Status::OutOfRange(what + " " + Num(cell_m) + " m is finer than the finest cell, " +
                                   Num(kMinCellM) + " m" + use);
  }
  if (cells > kMaxCellsPerPing) {
    return Status::OutOfRange(what + " " + Num(cell_m) + " m: one ping of " + sonar + " (to " +
                                   Num(f.range_max_m()) + " m) would cover " + Num(cells) +
                                   " cells, more than the bound " + Num(kMaxCellsPerPing) + use);
  }
  return Status::Ok();
}

}  // namespace fls::limits
