#include "fls/sim/seabed.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <random>

namespace fls::sim {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

// Smooth noise in [0, 1] at feature size `scale_m`: a coarse random grid resized up bicubically.
cv::Mat SmoothNoise(cv::Size size, double cell_m, double scale_m, std::mt19937_64& rng) {
  const int cw = std::max(2, static_cast<int>(size.width * cell_m / scale_m) + 2);
  const int ch = std::max(2, static_cast<int>(size.height * cell_m / scale_m) + 2);
  cv::Mat coarse(ch, cw, CV_32FC1);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  for (int r = 0; r < ch; ++r) {
    for (int c = 0; c < cw; ++c) coarse.at<float>(r, c) = u(rng);
  }
  cv::Mat fine;
  cv::resize(coarse, fine, size, 0, 0, cv::INTER_CUBIC);
  return fine;
}

}  // namespace

Result<SeabedType> ParseSeabedType(const std::string& name) {
  if (name == "ripples") return SeabedType::kRipples;
  if (name == "rock") return SeabedType::kRock;
  if (name == "seagrass") return SeabedType::kSeagrass;
  if (name == "flat") return SeabedType::kFlat;
  return Status::InvalidArgument("unknown seabed '" + name +
                                 "'; known: ripples, rock, seagrass, flat");
}

const char* SeabedTypeName(SeabedType type) {
  switch (type) {
    case SeabedType::kRipples:
      return "ripples";
    case SeabedType::kRock:
      return "rock";
    case SeabedType::kSeagrass:
      return "seagrass";
    case SeabedType::kFlat:
      return "flat";
  }
  return "unknown";
}

const char* ObjectKindName(ObjectKind kind) {
  switch (kind) {
    case ObjectKind::kCylinder:
      return "cylinder";
    case ObjectKind::kTruncatedCone:
      return "truncated_cone";
    case ObjectKind::kSphere:
      return "sphere";
    case ObjectKind::kRock:
      return "rock";
  }
  return "unknown";
}

SeabedMap SeabedMap::Generate(SeabedType type, double x0_m, double y0_m, double x1_m, double y1_m,
                              double cell_m, uint64_t seed) {
  std::mt19937_64 rng(seed ^ 0x5EABEDull);
  const int cols = std::max(2, static_cast<int>(std::ceil((x1_m - x0_m) / cell_m)));
  const int rows = std::max(2, static_cast<int>(std::ceil((y1_m - y0_m) / cell_m)));
  const cv::Size size(cols, rows);
  // Reflectivity in 0..1 as floats, then quantised.
  cv::Mat refl(size, CV_32FC1, cv::Scalar(0.35f));
  const cv::Mat texture =
      SmoothNoise(size, cell_m, 1.5, rng) * 0.5 + SmoothNoise(size, cell_m, 6.0, rng) * 0.5;
  switch (type) {
    case SeabedType::kFlat:
      // Featureless sand: a faint large-scale variation only.
      refl += (SmoothNoise(size, cell_m, 25.0, rng) - 0.5) * 0.04;
      break;
    case SeabedType::kRipples: {
      // Sand ripples of ~1.2 m wavelength whose crests wander, over a textured floor.
      const cv::Mat phase = SmoothNoise(size, cell_m, 12.0, rng) * 6.0;
      std::uniform_real_distribution<double> dir(0, std::numbers::pi);
      const double a = dir(rng);
      const double kx = std::cos(a) * 2 * std::numbers::pi / 1.2;
      const double ky = std::sin(a) * 2 * std::numbers::pi / 1.2;
      for (int r = 0; r < rows; ++r) {
        float* p = refl.ptr<float>(r);
        const float* ph = phase.ptr<float>(r);
        const float* t = texture.ptr<float>(r);
        const double y = y1_m - (r + 0.5) * cell_m;
        for (int c = 0; c < cols; ++c) {
          const double x = x0_m + (c + 0.5) * cell_m;
          const double s = std::sin(kx * x + ky * y + ph[c]);
          p[c] = static_cast<float>(0.24 + 0.14 * (0.5 + 0.5 * s) + 0.22 * t[c]);
        }
      }
      break;
    }
    case SeabedType::kRock: {
      // Outcrops: bright, rough patches where a large-scale field is high.
      const cv::Mat field = SmoothNoise(size, cell_m, 15.0, rng);
      const cv::Mat rough = SmoothNoise(size, cell_m, 0.6, rng);
      for (int r = 0; r < rows; ++r) {
        float* p = refl.ptr<float>(r);
        const float* f = field.ptr<float>(r);
        const float* g = rough.ptr<float>(r);
        const float* t = texture.ptr<float>(r);
        for (int c = 0; c < cols; ++c) {
          const float rock = std::clamp((f[c] - 0.6f) * 8.0f, 0.0f, 1.0f);
          p[c] = 0.28f + 0.15f * t[c] + rock * (0.25f + 0.35f * g[c]);
        }
      }
      break;
    }
    case SeabedType::kSeagrass: {
      // Patches of seagrass: darker, mottled, over sand.
      const cv::Mat field = SmoothNoise(size, cell_m, 10.0, rng);
      const cv::Mat blades = SmoothNoise(size, cell_m, 0.3, rng);
      for (int r = 0; r < rows; ++r) {
        float* p = refl.ptr<float>(r);
        const float* f = field.ptr<float>(r);
        const float* b = blades.ptr<float>(r);
        const float* t = texture.ptr<float>(r);
        for (int c = 0; c < cols; ++c) {
          const float grass = std::clamp((f[c] - 0.5f) * 6.0f, 0.0f, 1.0f);
          p[c] = (0.30f + 0.15f * t[c]) * (1.0f - 0.55f * grass) + grass * 0.12f * b[c];
        }
      }
      break;
    }
  }
  SeabedMap map;
  refl.convertTo(map.raster_, CV_8UC1, 255.0);
  map.data_ = map.raster_.ptr<uint8_t>(0);
  map.cols_ = cols;
  map.rows_ = rows;
  map.x0_m_ = x0_m;
  map.y1_m_ = y1_m;
  map.inv_cell_ = 1.0 / cell_m;
  return map;
}

bool RayFootprint(const SeabedObject& o, double ox, double oy, double ux, double uy,
                  double* enter_m, double* leave_m) {
  // Work in the object's frame: a along its long axis, b across it.
  const double t = o.orientation_deg * kDegToRad;
  const double ax = std::sin(t), ay = std::cos(t);  // Long axis (east, north).
  const double bx = ay, by = -ax;
  const double dx = ox - o.x_m, dy = oy - o.y_m;
  const double pa = dx * ax + dy * ay, pb = dx * bx + dy * by;  // Origin in object frame.
  const double va = ux * ax + uy * ay, vb = ux * bx + uy * by;  // Direction in object frame.
  double t0, t1;
  if (o.kind == ObjectKind::kCylinder) {
    // Slab intersection with the rectangle |a| <= L/2, |b| <= W/2.
    t0 = -1e30;
    t1 = 1e30;
    for (auto [p, v, h] : {std::tuple{pa, va, o.length_m / 2}, std::tuple{pb, vb, o.width_m / 2}}) {
      if (std::abs(v) < 1e-12) {
        if (std::abs(p) > h) return false;
        continue;
      }
      double s0 = (-h - p) / v, s1 = (h - p) / v;
      if (s0 > s1) std::swap(s0, s1);
      t0 = std::max(t0, s0);
      t1 = std::min(t1, s1);
    }
    if (t0 > t1) return false;
  } else {
    // Ellipse with semi-axes L/2 (along) and W/2 (across); circles have L == W.
    const double ra = o.length_m / 2, rb = o.width_m / 2;
    const double qa = pa / ra, qb = pb / rb, wa = va / ra, wb = vb / rb;
    const double A = wa * wa + wb * wb, B = 2 * (qa * wa + qb * wb), C = qa * qa + qb * qb - 1;
    const double disc = B * B - 4 * A * C;
    if (disc < 0 || A <= 0) return false;
    const double sq = std::sqrt(disc);
    t0 = (-B - sq) / (2 * A);
    t1 = (-B + sq) / (2 * A);
  }
  if (t1 < 0) return false;
  *enter_m = std::max(0.0, t0);
  *leave_m = t1;
  return true;
}

}  // namespace fls::sim
