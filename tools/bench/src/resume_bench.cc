// fls-bench resume: how long fls-subsea takes to resume a long mission from its state
// directory, with the mission snapshot against the whole log replayed (the baseline, measured
// in the same run on the same state directory), and what the snapshots cost the live mission.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <vector>

#include "fls/bench/suites.h"
#include "fls/common/files.h"
#include "fls/common/log.h"
#include "fls/subsea/resumable_vehicle.h"

namespace fls::bench {
namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

struct Opened {
  double wall_s = 0.0;
  subsea::ResumeReport report;
  uint64_t pings = 0;
};

Result<Opened> OpenOnce(const config::SubseaConfig& c) {
  const auto t0 = Clock::now();
  auto v = subsea::ResumableVehicle::Open(c, {});
  if (!v.ok()) return v.status();
  Opened o;
  o.wall_s = Since(t0);
  o.report = (*v)->resume_report();
  o.pings = (*v)->pings();
  return o;
}

}  // namespace

Result<nlohmann::json> RunResumeBench(const ResumeBenchOptions& o) {
  const std::string dir = o.work_dir.empty()
                              ? (std::filesystem::temp_directory_path() /
                                 ("fls_resume_bench_" + std::to_string(::getpid())))
                                    .string()
                              : o.work_dir + "/resume_state";
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  if (Status s = EnsureDirectory(dir); !s.ok()) return s;
  config::SubseaConfig c;
  c.mutable_sim()->set_scenario("lawnmower");
  c.mutable_sim()->set_frames(static_cast<uint32_t>(o.pings + 100));
  c.mutable_sim()->set_ping_rate_hz(o.ping_rate_hz);
  c.mutable_sim()->set_lanes(6);
  c.mutable_sim()->set_lane_length_m(120);
  c.set_state_dir(dir);
  c.set_snapshot_interval_s(o.snapshot_interval_s);
  if (Status s = subsea::ValidateConfig(c); !s.ok()) return s;

  // The vehicle's own log lines would drown the figures.
  const auto level = spdlog::default_logger()->level();
  spdlog::default_logger()->set_level(spdlog::level::warn);
  struct RestoreLevel {
    spdlog::level::level_enum level;
    ~RestoreLevel() { spdlog::default_logger()->set_level(level); }
  } restore_level{level};
  // The mission, as SubseaApp runs it: each step's messages handed, a status every 5 s.
  const auto t0 = Clock::now();
  subsea::SnapshotStats snapshots;
  {
    auto opened = subsea::ResumableVehicle::Open(c, {});
    if (!opened.ok()) return opened.status();
    subsea::ResumableVehicle& v = **opened;
    subsea::ResumableVehicle::Outbox out;
    double next_status_s = 5.0;
    while (v.pings() < o.pings) {
      if (v.next_ping_s() >= next_status_s) {
        if (Status s = v.MakeStatus(next_status_s, 0, 0, &out); !s.ok()) return s;
        out.clear();
        next_status_s += 5.0;
      }
      auto pinged = v.Ping(std::nullopt, &out);
      if (!pinged.ok()) return pinged.status();
      out.clear();
      if (Status s = v.Handed(); !s.ok()) return s;
      if (!*pinged) break;
    }
    snapshots = v.snapshot_stats();
  }
  const double mission_wall_s = Since(t0);
  const uint64_t log_bytes = std::filesystem::file_size(dir + "/mission.log", ec);

  std::vector<double> resume_s;
  Opened from_snapshot;
  for (int r = 0; r < o.repetitions; ++r) {
    auto opened = OpenOnce(c);
    if (!opened.ok()) return opened.status();
    resume_s.push_back(opened->wall_s);
    from_snapshot = *opened;
  }
  // The baseline: the same state directory without its snapshot, the whole log replayed.
  const std::string snap = dir + "/mission.snapshot";
  std::filesystem::rename(snap, snap + ".aside", ec);
  auto whole = OpenOnce(c);
  std::filesystem::rename(snap + ".aside", snap, ec);
  if (!whole.ok()) return whole.status();
  if (whole->pings != from_snapshot.pings) {
    return Status::Corruption("the two resumes reached different pings: " +
                            std::to_string(whole->pings) + " and " +
                            std::to_string(from_snapshot.pings));
  }
  if (o.work_dir.empty()) std::filesystem::remove_all(dir, ec);

  const double median = Median(resume_s);
  std::printf("resume: %llu pings at %.0f Hz, snapshot every %.0f s of mission time\n",
              static_cast<unsigned long long>(o.pings), o.ping_rate_hz, o.snapshot_interval_s);
  std::printf("  %-44s %9.2f s (median of %d)\n", "resume from the snapshot", median,
              o.repetitions);
  std::printf("  %-44s %9.2f s\n", "baseline: the whole log replayed", whole->wall_s);
  std::printf("  %-44s %9.1f x\n", "ratio baseline / snapshot", whole->wall_s / median);
  std::printf("  %-44s %9llu pings, %llu steps\n", "replayed after the snapshot",
              static_cast<unsigned long long>(from_snapshot.report.pings),
              static_cast<unsigned long long>(from_snapshot.report.steps));
  std::printf("  %-44s %9.2f s\n", "of which reading and restoring the snapshot",
              from_snapshot.report.snapshot_wall_s);
  std::printf("  %-44s %9llu, %.1f MB the last, %.2f s the longest\n", "snapshots written",
              static_cast<unsigned long long>(snapshots.written), snapshots.last_bytes / 1e6,
              snapshots.max_wall_s);
  std::printf("  %-44s %9.1f s (%.1f %% of it making and writing snapshots)\n", "the mission",
              mission_wall_s, 100.0 * snapshots.total_wall_s / mission_wall_s);
  return nlohmann::json{
      {"pings", o.pings},
      {"ping_rate_hz", o.ping_rate_hz},
      {"snapshot_interval_s", o.snapshot_interval_s},
      {"resume_wall_s", median},
      {"resume_runs_s", resume_s},
      {"baseline", {{"name", "the whole mission log replayed"}, {"resume_wall_s", whole->wall_s}}},
      {"ratio_to_baseline", whole->wall_s / median},
      {"replayed_pings", from_snapshot.report.pings},
      {"replayed_steps", from_snapshot.report.steps},
      {"snapshot_restore_s", from_snapshot.report.snapshot_wall_s},
      {"snapshots_written", snapshots.written},
      {"snapshot_bytes", snapshots.last_bytes},
      {"snapshot_max_wall_s", snapshots.max_wall_s},
      {"snapshot_total_wall_s", snapshots.total_wall_s},
      {"mission_wall_s", mission_wall_s},
      {"mission_log_bytes", log_bytes}};
}

}  // namespace fls::bench
