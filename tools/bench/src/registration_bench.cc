// fls-bench registration: simulated missions with ground truth, mosaicked with each
// registration method; position errors of where each ping was placed against the true pose.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <vector>

#include "fls/bench/suites.h"
#include "fls/subsea/vehicle.h"

namespace fls::bench {
namespace {

struct Scenario {
  const char* name;
  const char* seabed;
  const char* vehicle;
  double ins_drift_mps;
  double dgps_jump_m;
  double random_jumps_per_hour;
};

config::SubseaConfig MissionConfig(const Scenario& sc, const std::string& method,
                                   const RegistrationBenchOptions& o) {
  config::SubseaConfig c;
  auto* sim = c.mutable_sim();
  sim->set_scenario("transect");
  sim->set_lane_length_m(o.length_m);
  sim->set_speed_mps(1.5);
  sim->set_ping_rate_hz(o.ping_rate_hz);
  sim->set_frames(static_cast<uint32_t>(o.length_m / 1.5 * o.ping_rate_hz));
  sim->set_beams(256);
  sim->set_samples(512);
  sim->set_range_m(30);
  sim->set_seabed(sc.seabed);
  sim->set_vehicle(sc.vehicle);
  sim->set_seed(o.seed);
  sim->set_targets(6);
  sim->set_clutter(20);
  if (sc.ins_drift_mps > 0) {
    sim->set_ins_drift_mps(sc.ins_drift_mps);
    sim->set_usbl_interval_s(0);
  }
  if (sc.dgps_jump_m > 0) sim->set_dgps_jump_m(sc.dgps_jump_m);
  sim->set_random_jumps_per_hour(sc.random_jumps_per_hour);
  c.mutable_mosaic()->set_cell_m(o.cell_m);
  c.mutable_mosaic()->set_near_cut_m(8.0);
  c.mutable_mosaic()->set_registration(method);
  if (!o.nav_filter) c.mutable_nav_filter()->set_enabled(false);
  c.mutable_partials()->set_every_frames(1000000);
  return c;
}

}  // namespace

Result<nlohmann::json> RunRegistrationBench(const RegistrationBenchOptions& o) {
  const Scenario scenarios[] = {
      {"feature_rich", "ripples", "rov", 0.01 * 1.5, 0.0, 0.0},  // INS drifting 1 % of distance.
      {"featureless", "flat", "asv", 0.0, 0.0, 0.0},
      {"dgps_jumps", "ripples", "asv", 0.0, 6.0, 120.0},
  };
  const char* methods[] = {"nav_only", "ncc", "phase", "auto"};
  nlohmann::json out = {{"scenarios", nlohmann::json::object()}};
  std::printf("registration: %.0f m transects at %.1f Hz, %.2f m cells, seed %llu\n", o.length_m,
              o.ping_rate_hz, o.cell_m, static_cast<unsigned long long>(o.seed));
  std::printf("  %-14s %-9s %9s %9s %9s %8s %7s\n", "scenario", "method", "final_m", "rms_m",
              "max_m", "reg_pct", "wall_s");
  for (const Scenario& sc : scenarios) {
    for (const char* method : methods) {
      const auto t0 = std::chrono::steady_clock::now();
      auto created = subsea::Vehicle::Create(MissionConfig(sc, method, o));
      if (!created.ok()) return created.status();
      subsea::Vehicle& v = *created.value();
      subsea::Vehicle::Outbox outbox;
      std::ofstream trace;
      if (!o.trace_dir.empty()) {
        const std::string path = o.trace_dir + "/" + sc.name + "_" + method + ".jsonl";
        trace.open(path);
        if (!trace) return Status::IoError("cannot write " + path);
      }
      double sum2 = 0, max_e = 0, final_e = 0;
      uint64_t n = 0;
      for (double t = 0; v.Ping(t, &outbox); t += v.ping_interval_s()) {
        outbox.clear();
        const auto& truth = v.simulator()->true_pose();
        const double e = (v.corrected_position() - Eigen::Vector2d(truth.x_m, truth.y_m)).norm();
        sum2 += e * e;
        max_e = std::max(max_e, e);
        final_e = e;
        ++n;
        if (trace.is_open()) {
          nlohmann::json line = subsea::RegistrationRecordJson(v.last_registration());
          line["true_error_m"] = e;
          line["true_x_m"] = truth.x_m;
          line["true_y_m"] = truth.y_m;
          trace << line.dump() << "\n";
        }
      }
      const double wall_s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const double rms = n ? std::sqrt(sum2 / n) : 0.0;
      const double reg_pct = n ? 100.0 * v.counters().registered / n : 0.0;
      out["scenarios"][sc.name][method] = {{"final_m", final_e},
                                           {"rms_m", rms},
                                           {"max_m", max_e},
                                           {"registered_pct", reg_pct},
                                           {"frames", n}};
      std::printf("  %-14s %-9s %9.2f %9.2f %9.2f %7.0f%% %7.1f\n", sc.name, method, final_e, rms,
                  max_e, reg_pct, wall_s);
    }
  }
  return out;
}

}  // namespace fls::bench
