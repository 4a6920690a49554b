// fls-bench registration: simulated missions with ground truth, mosaicked with each
// registration method; position errors of where each ping was placed against the true pose.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "fls/bench/suites.h"
#include "fls/common/files.h"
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
  sim->set_targets(o.targets);
  sim->set_clutter(o.clutter);
  if (sc.ins_drift_mps > 0) {
    sim->set_ins_drift_mps(sc.ins_drift_mps);
    sim->set_usbl_interval_s(0);
  }
  if (sc.dgps_jump_m > 0) sim->set_dgps_jump_m(sc.dgps_jump_m);
  sim->set_random_jumps_per_hour(sc.random_jumps_per_hour);
  c.mutable_mosaic()->set_cell_m(o.cell_m);
  c.mutable_mosaic()->set_near_cut_m(8.0);
  c.mutable_mosaic()->set_registration(method);
  c.mutable_mosaic()->set_registration_decimation(o.decimation);
  c.mutable_mosaic()->set_max_shift_residual_cells(o.max_shift_residual_cells);
  if (!o.nav_filter) c.mutable_nav_filter()->set_enabled(false);
  c.mutable_partials()->set_every_frames(1000000);
  return c;
}

// The methods' mosaics of one scenario stacked top to bottom over a common box, each labelled,
// with a ring at every true target position: where the mosaic disagrees with the truth shows.
Status WriteComparison(const std::string& path, const std::vector<std::string>& names,
                       const std::vector<const TileMosaic*>& mosaics, const CellBox& box,
                       const std::vector<Eigen::Vector2d>& targets_utm) {
  if (mosaics.empty() || box.empty()) return Status::Ok();
  const double cell = mosaics[0]->cell_m();
  std::vector<cv::Mat> panels;
  for (size_t i = 0; i < mosaics.size(); ++i) {
    cv::Mat values, alpha, panel;
    mosaics[i]->Render(box, &values, &alpha);
    cv::cvtColor(values, panel, cv::COLOR_GRAY2BGR);
    for (const Eigen::Vector2d& t : targets_utm) {
      const cv::Point c(static_cast<int>(mosaics[i]->ColOf(t.x()) - box.col0),
                        static_cast<int>(mosaics[i]->RowOf(t.y()) - box.row0));
      cv::circle(panel, c, static_cast<int>(std::lround(1.5 / cell)), cv::Scalar(0, 200, 255), 1,
                 cv::LINE_AA);
    }
    cv::putText(panel, names[i], cv::Point(8, 24), cv::FONT_HERSHEY_SIMPLEX, 0.7,
                cv::Scalar(80, 255, 80), 2, cv::LINE_AA);
    panels.push_back(panel);
  }
  cv::Mat all;
  cv::vconcat(panels, all);
  // JPEG for documents, PNG to look at without loss.
  for (const std::string& p : {path + ".jpg", path + ".png"}) {
    if (!cv::imwrite(p, all, {cv::IMWRITE_JPEG_QUALITY, 80})) {
      return Status::IoError("cannot write " + p);
    }
  }
  return Status::Ok();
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
  if (!o.trace_dir.empty()) {
    if (Status s = EnsureDirectory(o.trace_dir); !s.ok()) return s;
  }
  std::printf("registration: %.0f m transects at %.1f Hz, %.2f m cells, seed %llu\n", o.length_m,
              o.ping_rate_hz, o.cell_m, static_cast<unsigned long long>(o.seed));
  std::printf("  %-14s %-9s %9s %9s %9s %8s %7s\n", "scenario", "method", "final_m", "rms_m",
              "max_m", "reg_pct", "wall_s");
  for (const Scenario& sc : scenarios) {
    std::vector<std::unique_ptr<subsea::Vehicle>> kept;  // For the comparison picture.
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
          line["nav_x_m"] = v.position().x();
          line["nav_y_m"] = v.position().y();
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
      if (!o.trace_dir.empty()) kept.push_back(std::move(created.value()));
    }
    if (!kept.empty()) {
      const config::SubseaConfig c = MissionConfig(sc, "nav_only", o);
      auto frame = geo::LocalFrame::Create({c.origin_lat_deg(), c.origin_lon_deg()});
      if (!frame.ok()) return frame.status();
      std::vector<Eigen::Vector2d> targets;
      const nlohmann::json truth = kept[0]->simulator()->TruthJson();
      for (const auto& t : truth["targets"]) {
        const geo::UtmCoord u = frame->LocalToUtm({t["x_m"].get<double>(), t["y_m"].get<double>()});
        targets.emplace_back(u.easting_m, u.northing_m);
      }
      CellBox box = kept[0]->mosaic().Bounds();
      std::vector<std::string> names;
      std::vector<const TileMosaic*> mosaics;
      for (size_t i = 0; i < kept.size(); ++i) {
        names.push_back(std::string(sc.name) + ": " + methods[i]);
        mosaics.push_back(&kept[i]->mosaic());
      }
      // The end of the transect, where navigation has drifted most, close up.
      const CellBox end{box.col1 - box.width() / 4, box.row0, box.col1, box.row1};
      if (Status s = WriteComparison(o.trace_dir + "/" + sc.name + "_compare_end", names, mosaics,
                                     end, targets);
          !s.ok()) {
        return s;
      }
      if (Status s = WriteComparison(o.trace_dir + "/" + sc.name + "_compare", names, mosaics, box,
                                     targets);
          !s.ok()) {
        return s;
      }
    }
  }
  return out;
}

}  // namespace fls::bench
