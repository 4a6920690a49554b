// fls-bench mosaic: FanProjector + TileMosaic::AddRaster per frame on one thread, against
// OpenCV's own path on the same frames and the same cells: cv::remap of the polar frame to a
// Cartesian image in the sonar's frame, cv::warpAffine of it into a mosaic-sized canvas and a
// whole-canvas blend (cv::accumulate of the values and the coverage under the warped mask).
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "fls/bench/suites.h"
#include "fls/common/sonar_frame.h"
#include "fls/common/status.h"
#include "fls/common/tile_mosaic.h"
#include "fls/subsea/projector.h"
#include "fls/subsea/registration.h"

namespace fls::bench {

namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
using Clock = std::chrono::steady_clock;

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double PeakRssMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux.
}

// A pool of frames: uneven bearings, seabed-like texture (blurred noise, a few
// bright blobs, speckle) and a range-dependent gain, so interpolation does real work.
std::vector<SonarFrame> MakeFrames(const MosaicBenchOptions& o) {
  std::vector<SonarFrame> pool;
  cv::RNG rng(1234);
  std::vector<double> bearings(o.beams);
  for (int b = 0; b < o.beams; ++b) {
    // A phased array's beams: even in sin(bearing), so wider apart towards the edges.
    const double u = -1.0 + 2.0 * b / (o.beams - 1);
    bearings[b] = std::asin(u * std::sin(o.fov_deg / 2 * kDegToRad)) / kDegToRad;
  }
  for (int i = 0; i < o.pool; ++i) {
    cv::Mat texture(o.samples, o.beams, CV_32FC1), speckle(o.samples, o.beams, CV_32FC1);
    rng.fill(texture, cv::RNG::UNIFORM, 0.0, 1.0);
    cv::GaussianBlur(texture, texture, cv::Size(0, 0), 6.0);
    cv::normalize(texture, texture, 20.0, 140.0, cv::NORM_MINMAX);
    rng.fill(speckle, cv::RNG::NORMAL, 0.0, 25.0);
    texture += speckle;
    for (int k = 0; k < 6; ++k) {
      cv::circle(texture, cv::Point(rng.uniform(0, o.beams), rng.uniform(0, o.samples)),
                 rng.uniform(3, 12), cv::Scalar(240), cv::FILLED);
    }
    SonarFrame f;
    f.ping_id = static_cast<uint64_t>(i);
    texture.convertTo(f.image, CV_8UC1);
    f.bearings_deg = bearings;
    f.range_start_m = 0.0;
    f.range_resolution_m = o.range_m / o.samples;
    pool.push_back(std::move(f));
  }
  return pool;
}

// A lawnmower track: north-south legs of 150 m, 30 m apart, joined by half circles; 0.2 m per
// ping (2 m/s at 10 Hz).
std::vector<subsea::SonarPose2d> MakeTrack(int frames) {
  constexpr double kStepM = 0.2;
  // Long runs spread over about 1 km^2 (500 m legs 40 m apart); short ones stay compact.
  const bool large = frames >= 20000;
  const double kLegM = large ? 500.0 : 150.0, kSpacingM = large ? 40.0 : 30.0;
  constexpr double kE0 = 500000.0, kN0 = 4770000.0;
  const double turn_m = std::numbers::pi * kSpacingM / 2;
  std::vector<subsea::SonarPose2d> track;
  for (int i = 0; i < frames; ++i) {
    double s = i * kStepM;
    int leg = 0;
    while (s >= kLegM + turn_m) s -= kLegM + turn_m, ++leg;
    const bool north = leg % 2 == 0;
    const double e_leg = kE0 + leg * kSpacingM;
    subsea::SonarPose2d p;
    if (s < kLegM) {
      p.easting_m = e_leg;
      p.northing_m = north ? kN0 + s : kN0 + kLegM - s;
      p.heading_deg = north ? 0.0 : 180.0;
    } else {                                           // Half circle to the east, to the next leg.
      const double a = (s - kLegM) / (kSpacingM / 2);  // 0..pi.
      const double ce = e_leg + kSpacingM / 2;
      const double cn = north ? kN0 + kLegM : kN0;
      p.easting_m = ce - kSpacingM / 2 * std::cos(a);
      p.northing_m = north ? cn + kSpacingM / 2 * std::sin(a) : cn - kSpacingM / 2 * std::sin(a);
      p.heading_deg = north ? a / kDegToRad : 180.0 - a / kDegToRad;
    }
    track.push_back(p);
  }
  return track;
}

// The OpenCV path: remap maps from the sonar's Cartesian image (rows forward from far to near,
// cols starboard) to the polar image, built once; per frame remap, warpAffine, accumulate.
class OpenCvMosaic {
 public:
  OpenCvMosaic(const SonarFrame& f, double cell_m, CellBox canvas) : cell_m_(cell_m), box_(canvas) {
    const double r_max = f.range_max_m();
    double half = 0;
    for (double b : f.bearings_deg) half = std::max(half, std::abs(std::sin(b * kDegToRad)));
    half_cols_ = static_cast<int>(std::ceil(r_max * half / cell_m));
    rows_ = static_cast<int>(std::ceil(r_max / cell_m));
    map_x_.create(rows_, 2 * half_cols_, CV_32FC1);
    map_y_.create(rows_, 2 * half_cols_, CV_32FC1);
    const std::vector<double>& t = f.bearings_deg;
    for (int y = 0; y < rows_; ++y) {
      for (int x = 0; x < 2 * half_cols_; ++x) {
        const double fwd = (rows_ - y - 0.5) * cell_m, stb = (x - half_cols_ + 0.5) * cell_m;
        const double r = std::hypot(fwd, stb), b = std::atan2(stb, fwd) / kDegToRad;
        float bx = -1, by = -1;
        if (r <= r_max && b >= t.front() && b <= t.back()) {
          const size_t hi =
              std::min<size_t>(std::upper_bound(t.begin(), t.end(), b) - t.begin(), t.size() - 1);
          bx = static_cast<float>(hi - 1 + (b - t[hi - 1]) / (t[hi] - t[hi - 1]));
          by = static_cast<float>((r - f.range_start_m) / f.range_resolution_m - 0.5);
        }
        map_x_.at<float>(y, x) = bx;
        map_y_.at<float>(y, x) = by;
      }
    }
    cv::Mat ones(f.samples(), f.beams(), CV_8UC1, cv::Scalar(255));
    cv::remap(ones, cart_mask_, map_x_, map_y_, cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
    sum_ =
        cv::Mat::zeros(static_cast<int>(box_.height()), static_cast<int>(box_.width()), CV_32FC1);
    weight_ = cv::Mat::zeros(sum_.size(), CV_32FC1);
  }

  void Add(const SonarFrame& f, const subsea::SonarPose2d& pose) {
    cv::remap(f.image, cart_, map_x_, map_y_, cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
    // Cartesian pixel (x, y) -> canvas pixel: the apex is at (half_cols_, rows_) in cart_.
    const double h = pose.heading_deg * kDegToRad;
    const double ax = pose.easting_m / cell_m_ - static_cast<double>(box_.col0);
    const double ay = -pose.northing_m / cell_m_ - static_cast<double>(box_.row0);
    // Starboard (+x in cart_) is (cos h, sin h) in canvas (x east, y south); forward (-y) is
    // (sin h, -cos h).
    const double c = std::cos(h), s = std::sin(h);
    cv::Matx23d m(c, -s, 0, s, c, 0);
    m(0, 2) = ax - 0.5 + s * (rows_ - 0.5) + c * (0.5 - half_cols_);
    m(1, 2) = ay - 0.5 - c * (rows_ - 0.5) + s * (0.5 - half_cols_);
    cv::warpAffine(cart_, warped_, m, sum_.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, 0);
    cv::warpAffine(cart_mask_, warped_mask_, m, sum_.size(), cv::INTER_NEAREST, cv::BORDER_CONSTANT,
                   0);
    cv::accumulate(warped_, sum_, warped_mask_);
    cv::add(weight_, cv::Scalar(1.0), weight_, warped_mask_);
  }

  double CoveredCells() const { return cv::countNonZero(weight_); }

 private:
  double cell_m_;
  CellBox box_;
  int half_cols_ = 0, rows_ = 0;
  cv::Mat map_x_, map_y_, cart_mask_, cart_, warped_, warped_mask_, sum_, weight_;
};

}  // namespace

Result<nlohmann::json> RunMosaicBench(const MosaicBenchOptions& o) {
  if (o.frames < 1 || o.baseline_frames < 1 || o.repetitions < 1 || o.pool < 1 || o.beams < 2 ||
      o.samples < 2 || o.cell_m <= 0 || o.range_m <= 0 || o.fov_deg <= 0 || o.fov_deg >= 178) {
    return Status::InvalidArgument(
        "mosaic bench: frames, baseline frames, repetitions and pool must be >= 1, beams and "
        "samples >= 2, cell and range > 0, fov in (0, 178) deg");
  }
  cv::setNumThreads(1);
  const std::vector<SonarFrame> pool = MakeFrames(o);
  const std::vector<subsea::SonarPose2d> track = MakeTrack(o.frames);
  const subsea::FanCut cut{o.near_m, o.edge_deg};

  // Ours: one sustained run, each frame timed.
  TileMosaic mosaic(o.cell_m);
  std::error_code ec;
  if (o.memory_budget_mb > 0) {
    if (Status s = mosaic.EnableSpill(std::filesystem::temp_directory_path(ec).string(),
                                      static_cast<size_t>(o.memory_budget_mb) << 20);
        !s.ok()) {
      return s;
    }
  }
  subsea::FanProjector projector(o.cell_m, cut);
  subsea::RegistrationOptions reg;  // The vehicle's defaults (mosaic.search_radius_cells, ...).
  reg.search_radius_cells = 10;
  reg.patch_cells = 96;
  reg.decimation = o.decimation;
  uint64_t correlated = 0, corrected = 0;
  std::vector<double> ms(o.frames);
  std::vector<double> register_ms;  // RegisterOnMosaic alone, per correlated frame.
  register_ms.reserve(o.frames);
  const auto t_all = Clock::now();
  for (int i = 0; i < o.frames; ++i) {
    const auto t0 = Clock::now();
    const SonarFrame& frame = pool[i % pool.size()];
    subsea::GridRaster g;
    if (o.correlate_every > 0 && i > 0 && i % o.correlate_every == 0) {
      // As the vehicle: project the registration patch at the navigation pose, register it, and
      // project the frame once where registration puts it (the pool's frames are not a real
      // survey, so the shift itself means nothing here; its cost does).
      const auto footprint = projector.FootprintOf(frame, track[i]);
      const auto clip = footprint ? subsea::RegistrationClip(*footprint, reg) : std::nullopt;
      const subsea::GridRaster probe =
          clip ? projector.Project(frame, track[i], *clip) : projector.Project(frame, track[i]);
      const auto r0 = Clock::now();
      const subsea::RegistrationResult rr =
          subsea::RegisterOnMosaic(mosaic, probe, subsea::Matcher::kNcc, reg);
      register_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - r0).count());
      ++correlated;
      subsea::SonarPose2d p = track[i];
      if (rr.ok) {
        p.easting_m += rr.dx_cells * o.cell_m;
        p.northing_m -= rr.dy_cells * o.cell_m;
        ++corrected;
      }
      g = projector.Project(frame, p);
    } else {
      g = projector.Project(frame, track[i]);
    }
    mosaic.AddRaster(g.col0, g.row0, g.values, g.mask);
    ms[i] = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  }
  if (Status s = mosaic.spill_status(); !s.ok()) return s;
  const double total_s = std::chrono::duration<double>(Clock::now() - t_all).count();
  const double fps = o.frames / total_s;
  std::vector<double> block_fps;
  const int block = std::max(1, o.frames / o.repetitions);
  for (int b = 0; b + block <= o.frames; b += block) {
    double sum = 0;
    for (int i = b; i < b + block; ++i) sum += ms[i];
    block_fps.push_back(1000.0 * block / sum);
  }
  auto mean_ms = [&](int from, int to) {
    double sum = 0;
    for (int i = from; i < to; ++i) sum += ms[i];
    return sum / (to - from);
  };

  // The fast path against the reference ProjectFrame on one frame, so a fast wrong answer shows.
  double max_diff = 0.0, mask_disagree = 0.0;
  {
    const subsea::GridRaster fast = projector.Project(pool[0], track[o.frames / 2]);
    const subsea::GridRaster ref =
        subsea::ProjectFrame(pool[0], track[o.frames / 2], o.cell_m, cut);
    cv::Mat both, diff, xor_mask;
    cv::bitwise_and(fast.mask, ref.mask, both);
    cv::absdiff(fast.values, ref.values, diff);
    cv::minMaxLoc(diff, nullptr, &max_diff, nullptr, nullptr, both);
    cv::bitwise_xor(fast.mask, ref.mask, xor_mask);
    mask_disagree =
        static_cast<double>(cv::countNonZero(xor_mask)) / std::max(1, cv::countNonZero(ref.mask));
  }
  const double rss = PeakRssMb();  // Ours (and the frame pool), before the baseline's canvases.

  // Baseline: the same first frames and poses, same cells. "mosaic" is a canvas of the area our
  // mosaic covers at the end of the run (the baseline); "cropped" is the fairest case
  // for OpenCV, a canvas cropped to what those first frames cover.
  const int nb = std::min(o.baseline_frames, o.frames);
  CellBox cropped;
  for (int i = 0; i < nb; ++i) {
    const subsea::GridRaster g = projector.Project(pool[i % pool.size()], track[i]);
    cropped = cropped.Union({g.col0, g.row0, g.col0 + g.values.cols, g.row0 + g.values.rows});
  }
  struct BaselineRun {
    double fps = 0.0, block_median_fps = 0.0;
  };
  auto run_baseline = [&](const CellBox& canvas) {
    OpenCvMosaic baseline(pool[0], o.cell_m, canvas);
    std::vector<double> base_ms(nb);
    const auto b_all = Clock::now();
    for (int i = 0; i < nb; ++i) {
      const auto t0 = Clock::now();
      baseline.Add(pool[i % pool.size()], track[i]);
      base_ms[i] = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    }
    BaselineRun r;
    r.fps = nb / std::chrono::duration<double>(Clock::now() - b_all).count();
    std::vector<double> blocks;
    const int bblock = std::max(1, nb / o.repetitions);
    for (int b = 0; b + bblock <= nb; b += bblock) {
      double sum = 0;
      for (int i = b; i < b + bblock; ++i) sum += base_ms[i];
      blocks.push_back(1000.0 * bblock / sum);
    }
    r.block_median_fps = Median(blocks);
    return r;
  };
  const CellBox area = mosaic.Bounds();
  // A mosaic-sized canvas of a large run would not fit OpenCV's path at all (float sum and
  // weight over every cell): it is run only up to 50 M cells.
  constexpr double kMaxCanvasCells = 5e7;
  const bool run_full =
      static_cast<double>(area.width()) * static_cast<double>(area.height()) <= kMaxCanvasCells;
  const BaselineRun full = run_full ? run_baseline(area) : BaselineRun{};
  const BaselineRun crop = run_baseline(cropped);

  std::printf("mosaic: %d beams x %d samples, %.0f deg, %.0f m, %.2f m cells, one thread\n",
              o.beams, o.samples, o.fov_deg, o.range_m, o.cell_m);
  std::printf("  %-56s %8.1f frames/s (%d frames; block median %.1f)\n",
              "FanProjector + TileMosaic::AddRaster", fps, o.frames, Median(block_fps));
  std::printf("  %-56s %8.1f frames/s (%d frames, %lld x %lld cells)\n",
              "baseline: remap + warpAffine + blend, mosaic canvas", full.fps, nb,
              static_cast<long long>(area.width()), static_cast<long long>(area.height()));
  std::printf("  %-56s %8.1f frames/s (%d frames, %lld x %lld cells)\n",
              "baseline: the same, canvas cropped to those frames", crop.fps, nb,
              static_cast<long long>(cropped.width()), static_cast<long long>(cropped.height()));
  std::printf(
      "  ratio: %.1f x (cropped: %.1f x)   peak RSS %.0f MB   tiles %zu (%zu spilled)\n"
      "  correlation: NCC every %d frame(s): %llu correlated, %llu corrected; median %.3f ms "
      "per registration, of a median %.3f ms per frame\n",
      run_full ? fps / full.fps : 0.0, fps / crop.fps, rss, mosaic.tile_count(),
      mosaic.spilled_tile_count(), o.correlate_every, static_cast<unsigned long long>(correlated),
      static_cast<unsigned long long>(corrected), register_ms.empty() ? 0.0 : Median(register_ms),
      Median(ms));
  // The first and last 1,000 frames: means (the contract's keys) and medians (on a shared
  // machine a burst of other work moves a mean, hardly a median).
  const bool ends = o.frames >= 2000;
  const double first_mean = ends ? mean_ms(0, 1000) : 0.0;
  const double last_mean = ends ? mean_ms(o.frames - 1000, o.frames) : 0.0;
  const double first_median = ends ? Median({ms.begin(), ms.begin() + 1000}) : 0.0;
  const double last_median = ends ? Median({ms.end() - 1000, ms.end()}) : 0.0;
  if (ends) {
    std::printf(
        "  ms per frame: first 1,000 %.3f, last 1,000 %.3f (ratio %.2f); medians %.3f, %.3f "
        "(ratio %.2f)\n",
        first_mean, last_mean, last_mean / first_mean, first_median, last_median,
        last_median / first_median);
  }
  nlohmann::json out{
      {"frames", o.frames},
      {"frames_per_s", fps},
      {"block_median_frames_per_s", Median(block_fps)},
      {"median_ms_per_frame", Median(ms)},
      {"baseline",
       {{"name", "cv::remap + cv::warpAffine into a mosaic-sized canvas + cv::accumulate"},
        {"frames", nb},
        {"canvas_cells", area.width() * area.height()},
        {"frames_per_s", full.fps},
        {"block_median_frames_per_s", full.block_median_fps}}},
      {"ratio_to_baseline", run_full ? fps / full.fps : 0.0},
      {"baseline_cropped",
       {{"name", "the same, canvas cropped to the area of the baseline's frames"},
        {"frames", nb},
        {"canvas_cells", cropped.width() * cropped.height()},
        {"frames_per_s", crop.fps},
        {"block_median_frames_per_s", crop.block_median_fps}}},
      {"ratio_to_baseline_cropped", fps / crop.fps},
      {"peak_rss_mb", rss},
      {"correlation", o.correlate_every > 0},
      {"correlate_every", o.correlate_every},
      {"decimation", o.decimation},
      {"frames_correlated", correlated},
      {"frames_corrected", corrected},
      {"median_ms_per_registration", register_ms.empty() ? 0.0 : Median(register_ms)},
      {"tiles", mosaic.tile_count()},
      {"tiles_spilled", mosaic.spilled_tile_count()},
      {"memory_budget_mb", o.memory_budget_mb},
      {"area_m2", static_cast<double>(area.width()) * static_cast<double>(area.height()) *
                      o.cell_m * o.cell_m},
      {"check_vs_reference",
       {{"max_abs_diff", max_diff}, {"mask_disagreement_fraction", mask_disagree}}},
      {"beams", o.beams},
      {"samples", o.samples},
      {"fov_deg", o.fov_deg},
      {"range_m", o.range_m},
      {"cell_m", o.cell_m},
      {"cut", {{"near_m", o.near_m}, {"edge_deg", o.edge_deg}}},
      {"threads", 1}};
  if (ends) {
    out["ms_per_frame_first_1k"] = first_mean;
    out["ms_per_frame_last_1k"] = last_mean;
    out["median_ms_per_frame_first_1k"] = first_median;
    out["median_ms_per_frame_last_1k"] = last_median;
  }
  return out;
}

}  // namespace fls::bench
