#include <algorithm>
#include <chrono>
#include <cstdio>
#include <opencv2/core.hpp>
#include <vector>

#include "fls/bench/suites.h"
#include "fls/sim/simulator.h"

namespace fls::bench {
namespace {

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

Result<nlohmann::json> RunSimBench(const SimBenchOptions& o) {
  config::SimulatorConfig c;
  c.set_scenario("lawnmower");
  c.set_sonar("blueview-p900-130");
  c.set_beams(o.beams);
  c.set_samples(o.samples);
  c.set_range_m(50);
  c.set_frames(static_cast<uint32_t>(o.frames * o.repetitions + 1));
  c.set_echosounder(true);
  auto created = sim::Simulator::Create(c, {43.095, 5.93});
  if (!created.ok()) return created.status();
  sim::Simulator& s = *created.value();
  s.Next();  // Warm up.

  using Clock = std::chrono::steady_clock;
  std::vector<double> sim_fps, floor_fps;
  cv::Mat scratch(o.samples, o.beams, CV_8UC1);
  uint64_t checksum = 0;
  for (int rep = 0; rep < o.repetitions; ++rep) {
    const auto t0 = Clock::now();
    for (int i = 0; i < o.frames; ++i) {
      auto f = s.Next();
      if (!f) return Status::Unavailable("simulator ran out of frames");
      checksum += f->image.at<uint8_t>(i % o.samples, i % o.beams);
    }
    const double dt = std::chrono::duration<double>(Clock::now() - t0).count();
    sim_fps.push_back(o.frames / dt);
    // Floor: fill the same bytes from a fast generator, one value per sample.
    const auto t1 = Clock::now();
    uint32_t x = 2463534242u + rep;
    for (int i = 0; i < o.frames; ++i) {
      uint8_t* p = scratch.ptr<uint8_t>(0);
      for (size_t k = 0; k < scratch.total(); ++k) {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        p[k] = static_cast<uint8_t>(x);
      }
      checksum += p[i % scratch.total()];
    }
    floor_fps.push_back(o.frames / std::chrono::duration<double>(Clock::now() - t1).count());
  }
  const double fps = Median(sim_fps), floor = Median(floor_fps);
  std::printf("sim: %d x %d, %d frames x %d runs\n", o.beams, o.samples, o.frames, o.repetitions);
  std::printf("  %-40s %10.1f frames/s (median)\n", "simulator (blueview, echosounder on)", fps);
  std::printf("  %-40s %10.1f frames/s (median)\n", "floor: write the bytes from xorshift", floor);
  std::printf("  ratio simulator / floor: %.3f   (checksum %llu)\n", fps / floor,
              static_cast<unsigned long long>(checksum % 1000));
  return nlohmann::json{
      {"beams", o.beams},
      {"samples", o.samples},
      {"frames", o.frames * o.repetitions},
      {"frames_per_s", fps},
      {"floor", {{"name", "xorshift fill of the same bytes"}, {"frames_per_s", floor}}},
      {"ratio_to_floor", fps / floor},
      {"runs_frames_per_s", sim_fps}};
}

}  // namespace fls::bench
