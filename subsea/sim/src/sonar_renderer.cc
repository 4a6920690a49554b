#include "fls/sim/sonar_renderer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>

namespace fls::sim {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr int kTableBits = 16;
constexpr uint32_t kTableMask = (1u << kTableBits) - 1;
constexpr double kBlindZoneM = 0.3;

uint64_t SplitMix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// A tiny, fast generator for the per-sample table indices.
struct XorShift32 {
  uint32_t s;
  uint32_t Next() {
    s ^= s << 13;
    s ^= s >> 17;
    s ^= s << 5;
    return s;
  }
};

struct Span {
  double enter_m, leave_m, shadow_end_m;
  float strength;
};

}  // namespace

SonarRenderer::SonarRenderer(const SonarModel& model, int beams, int samples, int bits,
                             uint64_t seed, InterferenceConfig interference, double variability)
    : model_(model),
      beams_(beams),
      samples_(samples),
      bits_(bits),
      seed_(seed),
      interference_(std::move(interference)),
      variability_(variability),
      bearings_deg_(model.Bearings(beams)) {
  if (interference_.echosounder_bearings_deg.empty()) {
    interference_.echosounder_bearings_deg = model_.HeadCentresDeg();
  }
  if (interference_.dvl_bearings_deg.empty()) {
    const double h = model_.fov_deg / 2;
    interference_.dvl_bearings_deg = {-0.6 * h, 0.05 * h, 0.7 * h};
  }
  // The seam between heads: a thin darker line (paper, section 3.2).
  seam_gain_.assign(beams_, 1.0f);
  for (double seam : model_.SeamsDeg()) {
    for (int b = 0; b < beams_; ++b) {
      const double d = std::abs(bearings_deg_[b] - seam);
      if (d < 1.0) seam_gain_[b] = static_cast<float>(0.35 + 0.65 * d);
    }
  }
  std::mt19937_64 rng(SplitMix(seed ^ 0x5BECC1Eull));
  std::uniform_real_distribution<double> u(1e-12, 1.0);
  speckle_.resize(1u << kTableBits);
  noise_.resize(1u << kTableBits);
  const double nu = model_.speckle_shape;
  std::gamma_distribution<double> texture(nu > 0 ? nu : 1.0, nu > 0 ? 1.0 / nu : 1.0);
  for (size_t i = 0; i < speckle_.size(); ++i) {
    const double rayleigh = std::sqrt(-2.0 * std::log(u(rng))) / 1.2533141373155;  // Mean 1.
    const double k = nu > 0 ? std::sqrt(texture(rng)) /
                                  (std::tgamma(nu + 0.5) / (std::tgamma(nu) * std::sqrt(nu)))
                            : 1.0;
    speckle_[i] = static_cast<float>(rayleigh * k);
    noise_[i] = static_cast<float>(std::sqrt(-2.0 * std::log(u(rng))) / 1.2533141373155);
  }
}

void SonarRenderer::Render(const SeabedMap& seabed, const std::vector<SeabedObject>& objects,
                           const PingGeometry& g, uint64_t ping, cv::Mat* image) const {
  std::mt19937_64 rng(SplitMix(seed_ ^ SplitMix(ping + 1)));
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  // Per-ping insonification: waves pitch and roll the head, and the gain wanders (Fig. 1).
  const double pitch_deg = 2.0 * variability_ * normal(rng);
  const double roll = 0.35 * variability_ * normal(rng);
  const double ping_gain = std::exp(0.2 * variability_ * normal(rng));

  const double res = g.range_m / samples_;
  const double h = std::max(0.2, g.height_m);
  const double tilt = g.tilt_deg + pitch_deg;
  const double vbw = model_.vertical_beamwidth_deg;
  // Per sample: ground range and the range-dependent gain (beam pattern x grazing).
  std::vector<float> ground(samples_), profile(samples_);
  for (int s = 0; s < samples_; ++s) {
    const double r = (s + 0.5) * res;
    if (r < kBlindZoneM) {
      ground[s] = -1;
      profile[s] = 0;
      continue;
    }
    if (r <= h) {
      ground[s] = -1;  // Water column: nothing but noise and a little volume reverberation.
      profile[s] = 0.04f;
      continue;
    }
    ground[s] = static_cast<float>(std::sqrt(r * r - h * h));
    const double graze_deg = std::asin(h / r) / kDegToRad;
    const double off = (graze_deg - tilt) / vbw;
    const double beam = std::exp(-4.0 * std::log(2.0) * off * off);
    const double lambert =
        std::sqrt(std::sin(graze_deg * kDegToRad) / std::sin(tilt * kDegToRad + 1e-3));
    profile[s] =
        static_cast<float>(model_.gain * ping_gain * beam * std::min(1.6, 0.25 + 0.75 * lambert));
  }

  const int type = bits_ == 16 ? CV_16UC1 : CV_8UC1;
  image->create(samples_, beams_, type);
  const double full_scale = 255.0 * (bits_ == 16 ? 256.0 : 1.0);
  const float noise_floor = static_cast<float>(model_.noise_floor);
  std::vector<Span> spans;
  std::vector<float> column(samples_);
  for (int b = 0; b < beams_; ++b) {
    const double bearing = bearings_deg_[b];
    const double a = (g.heading_deg + bearing) * kDegToRad;
    const double ux = std::sin(a), uy = std::cos(a);
    const float beam_gain =
        seam_gain_[b] *
        static_cast<float>(std::clamp(1.0 + roll * bearing / (model_.fov_deg / 2), 0.3, 1.7));
    // The objects this beam crosses, with their shadows.
    spans.clear();
    for (const SeabedObject& o : objects) {
      const double dx = o.x_m - g.x_m, dy = o.y_m - g.y_m;
      const double reach = o.length_m + o.width_m;
      if (dx * dx + dy * dy > (g.range_m + reach) * (g.range_m + reach)) continue;
      double enter, leave;
      if (!RayFootprint(o, g.x_m, g.y_m, ux, uy, &enter, &leave)) continue;
      const double shadow_end =
          o.height_m < h ? leave * h / (h - o.height_m) : std::numeric_limits<double>::infinity();
      double aspect = 1.0;
      if (o.kind == ObjectKind::kCylinder) {
        // Broadside (ray across the long axis) gives the strongest return.
        const double t = o.orientation_deg * kDegToRad;
        const double along = std::abs(ux * std::sin(t) + uy * std::cos(t));
        aspect = 0.3 + 0.7 * std::pow(1.0 - along * along, 2.0);
      } else if (o.kind == ObjectKind::kRock) {
        aspect = 0.75;
      }
      spans.push_back({enter, leave, shadow_end, static_cast<float>(o.reflectivity * aspect)});
    }
    XorShift32 x32{static_cast<uint32_t>(SplitMix(seed_ * 31 + ping * 7919 + b) | 1u)};
    for (int s = 0; s < samples_; ++s) {
      const float gr = ground[s];
      float v;
      if (gr < 0) {
        v = 0.35f * profile[s];
      } else {
        const double px = g.x_m + gr * ux, py = g.y_m + gr * uy;
        v = profile[s] * (seabed.At(px, py) * (1.0f / 255.0f));
        for (const Span& sp : spans) {
          if (gr < sp.enter_m || gr > sp.shadow_end_m) continue;
          if (gr <= sp.leave_m) {
            // The face towards the sonar is brightest.
            const double depth = (gr - sp.enter_m) / std::max(0.05, sp.leave_m - sp.enter_m);
            v = profile[s] * sp.strength * static_cast<float>(depth < 0.4 ? 1.0 : 0.55);
          } else {
            v = 0.0f;  // Acoustic shadow.
          }
          break;
        }
      }
      const uint32_t rnd = x32.Next();
      column[s] = beam_gain * v * 200.0f * speckle_[rnd & kTableMask] +
                  noise_floor * noise_[(rnd >> kTableBits) & kTableMask];
    }
    // Interference from other acoustic devices on the vehicle.
    if (interference_.echosounder) {
      for (double eb : interference_.echosounder_bearings_deg) {
        if (std::abs(bearing - eb) > 1.5) continue;
        // The blob's range on this ping, the same for every beam of it.
        std::mt19937_64 blob_rng(
            SplitMix(seed_ ^ SplitMix(ping * 131 + static_cast<uint64_t>(eb * 100 + 100000))));
        std::uniform_real_distribution<double> bu(0.0, 1.0);
        if (bu(blob_rng) > interference_.echosounder_probability) continue;
        const double r0 = (0.25 + 0.6 * bu(blob_rng)) * g.range_m;
        const double across = 1.0 - std::abs(bearing - eb) / 1.5;
        for (int s = 0; s < samples_; ++s) {
          const double r = (s + 0.5) * res;
          const double d = std::abs(r - r0) / 0.5;
          if (d > 1.0) continue;
          const float blob = static_cast<float>(250.0 * across * (1.0 - d * d)) *
                             (0.8f + 0.4f * speckle_[x32.Next() & kTableMask] / 2.0f);
          column[s] = std::max(column[s], blob);
        }
      }
    }
    if (interference_.dvl) {
      for (double db : interference_.dvl_bearings_deg) {
        if (std::abs(bearing - db) > 0.8) continue;
        std::mt19937_64 streak_rng(
            SplitMix(seed_ ^ SplitMix(ping * 977 + static_cast<uint64_t>(db * 100 + 100000))));
        std::uniform_real_distribution<double> su(0.0, 1.0);
        const double r0 = (0.1 + 0.5 * su(streak_rng)) * g.range_m;
        const double r1 = r0 + (0.15 + 0.15 * su(streak_rng)) * g.range_m;
        for (int s = 0; s < samples_; ++s) {
          const double r = (s + 0.5) * res;
          if (r < r0 || r > r1) continue;
          column[s] = std::max(column[s], 160.0f * speckle_[x32.Next() & kTableMask]);
        }
      }
    }
    const float scale = static_cast<float>(full_scale / 255.0);
    if (bits_ == 16) {
      for (int s = 0; s < samples_; ++s) {
        image->at<uint16_t>(s, b) =
            static_cast<uint16_t>(std::clamp(column[s] * scale, 0.0f, 65535.0f));
      }
    } else {
      for (int s = 0; s < samples_; ++s) {
        image->at<uint8_t>(s, b) = static_cast<uint8_t>(std::clamp(column[s], 0.0f, 255.0f));
      }
    }
  }
}

}  // namespace fls::sim
