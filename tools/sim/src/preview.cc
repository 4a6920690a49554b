#include "fls/simtool/preview.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <string>

namespace fls::simtool {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr int kPanelHeight = 640;

cv::Mat To8Bit(const cv::Mat& image) {
  if (image.depth() == CV_8U) return image;
  cv::Mat out;
  image.convertTo(out, CV_8U, 1.0 / 256.0);
  return out;
}

}  // namespace

cv::Mat RenderPreview(const SonarFrame& frame, const sim::Simulator& sim) {
  const cv::Mat polar8 = To8Bit(frame.image);
  const double range_max = frame.range_max_m();
  const double half_fov =
      std::max(std::abs(frame.bearings_deg.front()), std::abs(frame.bearings_deg.back()));

  // Left: the polar image, range growing upwards, one column per beam scaled to the panel.
  cv::Mat flipped;
  cv::flip(polar8, flipped, 0);
  const int polar_w = std::clamp(frame.beams(), 256, 640);
  cv::Mat polar;
  cv::resize(flipped, polar, cv::Size(polar_w, kPanelHeight), 0, 0, cv::INTER_AREA);

  // Right: the fan, sonar at the bottom centre, its axis up.
  const double px_per_m = (kPanelHeight - 20) / range_max;
  const int fan_w =
      static_cast<int>(2 * range_max * std::sin(half_fov * kDegToRad) * px_per_m) + 20;
  cv::Mat fan(kPanelHeight, fan_w, CV_8UC1, cv::Scalar(0));
  const double cx = fan_w / 2.0, cy = kPanelHeight - 10;
  const auto& b = frame.bearings_deg;
  for (int y = 0; y < kPanelHeight; ++y) {
    for (int x = 0; x < fan_w; ++x) {
      const double fwd = (cy - y) / px_per_m, stb = (x - cx) / px_per_m;
      const double r = std::hypot(fwd, stb);
      if (r >= range_max || fwd <= 0) continue;
      const double bearing = std::atan2(stb, fwd) / kDegToRad;
      if (bearing < b.front() || bearing > b.back()) continue;
      const auto it = std::upper_bound(b.begin(), b.end(), bearing);
      const int beam = std::clamp(static_cast<int>(it - b.begin()) - 1, 0, frame.beams() - 1);
      const int sample =
          std::clamp(static_cast<int>((r - frame.range_start_m) / frame.range_resolution_m), 0,
                     frame.samples() - 1);
      fan.at<uint8_t>(y, x) = polar8.at<uint8_t>(sample, beam);
    }
  }

  cv::Mat left, right;
  cv::cvtColor(polar, left, cv::COLOR_GRAY2BGR);
  cv::cvtColor(fan, right, cv::COLOR_GRAY2BGR);
  // Mark the true objects in view, from the true pose of this ping.
  const sim::TruePose& pose = sim.true_pose();
  for (const sim::SeabedObject& o : sim.objects()) {
    const double dx = o.x_m - pose.x_m, dy = o.y_m - pose.y_m;
    const double h = (pose.heading_deg + frame.mount.pan_deg) * kDegToRad;
    const double fwd = dx * std::sin(h) + dy * std::cos(h);
    const double stb = dx * std::cos(h) - dy * std::sin(h);
    const double ground = std::hypot(fwd, stb);
    const double bearing = std::atan2(stb, fwd) / kDegToRad;
    if (ground > range_max || bearing < b.front() || bearing > b.back()) continue;
    const cv::Scalar colour = o.mine_like ? cv::Scalar(40, 40, 255) : cv::Scalar(0, 220, 255);
    const std::string label = (o.mine_like ? "T" : "c") + std::to_string(o.id);
    // Fan (drawn in slant range, as the sonar sees it): at its slant range along its bearing.
    const double slant_m = std::hypot(ground, sim.true_pose().altitude_m);
    const double k = ground > 0 ? slant_m / ground : 1.0;
    const cv::Point pf(static_cast<int>(cx + k * stb * px_per_m),
                       static_cast<int>(cy - k * fwd * px_per_m));
    cv::circle(right, pf, 14, colour, 2, cv::LINE_AA);
    cv::putText(right, label, pf + cv::Point(16, -8), cv::FONT_HERSHEY_SIMPLEX, 0.5, colour, 1,
                cv::LINE_AA);
    // Polar: at its slant range and beam.
    const double slant = slant_m;
    const auto it = std::upper_bound(b.begin(), b.end(), bearing);
    const double beam = static_cast<double>(it - b.begin());
    const cv::Point pp(static_cast<int>(beam / frame.beams() * polar_w),
                       static_cast<int>(kPanelHeight * (1.0 - slant / range_max)));
    cv::circle(left, pp, 12, colour, 2, cv::LINE_AA);
    cv::putText(left, label, pp + cv::Point(14, -8), cv::FONT_HERSHEY_SIMPLEX, 0.5, colour, 1,
                cv::LINE_AA);
  }
  const cv::Scalar text(230, 230, 230);
  cv::putText(left,
              "polar: " + std::to_string(frame.beams()) + " beams x " +
                  std::to_string(frame.samples()) + " samples",
              {8, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, text, 1, cv::LINE_AA);
  char caption[160];
  std::snprintf(caption, sizeof(caption), "fan: %s, ping %llu, range %.0f m, tilt %.0f deg",
                frame.sonar_model.c_str(), static_cast<unsigned long long>(frame.ping_id),
                range_max, frame.settings.tilt_deg);
  cv::putText(right, caption, {8, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, text, 1, cv::LINE_AA);
  cv::Mat out;
  cv::Mat gap(kPanelHeight, 8, CV_8UC3, cv::Scalar(60, 60, 60));
  cv::hconcat(std::vector<cv::Mat>{left, gap, right}, out);
  return out;
}

}  // namespace fls::simtool
