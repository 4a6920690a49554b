// fls-bench suites. Each returns its figures as JSON (the contract's keys) and prints a table
// for people; times are medians of repeated runs, with a floor or baseline measured in the
// same run so the figures compare across machines.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "fls/common/status.h"
#include "fls/subsea/atr.h"

namespace fls::bench {

struct SimBenchOptions {
  int frames = 200;  // Per repetition.
  int repetitions = 5;
  int beams = 512;
  int samples = 1024;
};

// The simulator's ping rendering rate (one core), against the floor of writing the same
// number of bytes with a fast random generator.
Result<nlohmann::json> RunSimBench(const SimBenchOptions& options);

struct ResumeBenchOptions {
  uint64_t pings = 6600;  // The mission's pings before the restart.
  double ping_rate_hz = 10.0;
  double snapshot_interval_s = 15.0;  // As snapshot_interval_s.
  int repetitions = 3;                // Resumes from the snapshot; the median is reported.
  std::string work_dir;               // The state directory; default a temporary one, removed.
};

// fls-subsea's resume from its state directory after `pings` (the simulated lawnmower, a
// status every 5 s): from the mission snapshot, against the baseline of the whole mission log
// replayed on the same directory. Keys: resume_wall_s (median), baseline {name,
// resume_wall_s}, ratio_to_baseline, replayed_pings, replayed_steps, snapshot_restore_s,
// snapshots_written, snapshot_bytes, snapshot_max_wall_s, snapshot_total_wall_s, mission_wall_s,
// mission_log_bytes.
Result<nlohmann::json> RunResumeBench(const ResumeBenchOptions& options);

struct MosaicBenchOptions {
  int frames = 3000;          // Frames through FanProjector + TileMosaic (sustained run).
  int baseline_frames = 200;  // The same first frames through the OpenCV path.
  int repetitions = 5;        // Blocks of each run; the block median is reported beside.
  int beams = 512;
  int samples = 1024;
  double fov_deg = 130.0;
  double range_m = 50.0;
  double cell_m = 0.1;
  int pool = 50;        // Distinct frames generated once and cycled.
  double near_m = 0.0;  // Region of interest; 0, 0 is --full-fov.
  double edge_deg = 0.0;
  // Correlation: every this many frames, as the vehicle does, the frame's registration patch is
  // projected at the navigation pose and registered against the mosaic (NCC), and the frame is
  // projected once, at the corrected pose; 0: off.
  int correlate_every = 1;
  int memory_budget_mb = 256;  // The mosaic's tiles in memory; beyond, spilled to a temp dir.
  int decimation = 1;          // As mosaic.registration_decimation.
};

// Mosaicking rate of the fast path against OpenCV's whole-image path (one thread each).
// Keys: frames, frames_per_s, baseline {name, frames_per_s}, ratio_to_baseline, peak_rss_mb,
// ms_per_frame_first_1k and ms_per_frame_last_1k (when frames >= 2000), correlation (false:
// registration is not in this build's path yet).
Result<nlohmann::json> RunMosaicBench(const MosaicBenchOptions& options);

struct RegistrationBenchOptions {
  double length_m = 200.0;  // Transect length.
  double ping_rate_hz = 2.0;
  double cell_m = 0.2;
  uint64_t seed = 1;
  bool nav_filter = true;                 // The vehicle's navigation filter in front of the mosaic.
  uint32_t targets = 6;                   // Mine-like objects along each transect.
  uint32_t clutter = 20;                  // Rocks and debris.
  uint32_t decimation = 1;                // mosaic.registration_decimation.
  double max_shift_residual_cells = 0.0;  // mosaic.max_shift_residual_cells.
  // When set, one JSON line per ping per run (the registration record and the true error) goes to
  // trace_dir/SCENARIO_METHOD.jsonl.
  std::string trace_dir;
};

// The paper's registration experiment on simulated missions (feature_rich, featureless,
// dgps_jumps) for nav_only, ncc, phase and auto: final, RMS and max position error of where
// each ping was mosaicked, against the true pose.
Result<nlohmann::json> RunRegistrationBench(const RegistrationBenchOptions& options);

struct AtrBenchOptions {
  uint64_t seed = 1;  // Missions use seeds seed .. seed + seeds - 1.
  int seeds = 10;
  int frames = 0;  // Per mission; 0: one lap of the circle at 1.5 m/s and 10 Hz.
  double cell_m = 0.1;
  double range_m = 40.0;
  double circle_radius_m = 15.0;
  std::string seabed = "ripples";
  double tolerance_m = 1.5;  // A detection this close to the true target is correct.
  int speed_repetitions = 9;
  std::string picture_path;  // When set: a raw frame and its partial mosaic, detections drawn.
  subsea::DetectorOptions detector;
  subsea::TargetSearchOptions search;
  subsea::ClusterOptions cluster;
};

// The paper's Tables 1 and 2 on simulated circles around a cylinder (six-head BlueView,
// echosounder blobs, changing insonification): target-driven ATR on every raw frame and on
// partial mosaics published every 5, 10 and 20 frames. Keys: raw|mosaic_5|mosaic_10|mosaic_20
// {correct_pct, false_pct, ratio, total_correct, images, ...}, per_seed, speed (detection on a
// 2,000 x 2,000-cell partial mosaic against one cv::integral of it), setup.
Result<nlohmann::json> RunAtrBench(const AtrBenchOptions& options);

struct ReductionBenchOptions {
  uint64_t seed = 1;
  double psnr_floor_db = 30.0;    // What is sent must keep at least this PSNR.
  double detail_floor_db = 36.0;  // A second, stricter operating point, reported beside.
  int max_scale = 2;              // Cell scales searched: 1 (the mosaic's cell) .. this.
  // The large mission's frames: the same survey at a ping rate scaled to fit. 3,000 keeps the
  // suite within three minutes; 8,827 (or 0) is the paper's mission.
  int large_frames = 8827;
  bool skip_large = false;  // Only the small mission (and the speed figure on it).
  int repetitions = 5;      // Runs of the speed figure; the median is reported.
  std::string out_dir;      // When set: the mosaics, what is sent (decoded) and close-ups.
};

// The paper's Table 3 on simulated analogues (a small Reson-like and a large BlueView-like
// mission): raw bytes of the 8-bit polar frames, the mosaic as PNG, JPEG q85 and as sent (the
// codec, cell scale and quality with the fewest bytes at PSNR >= the floor), ratio raw / sent;
// the codec comparison; and the time to compress a 2,000 x 2,000-cell partial on one thread
// against a PNG-fast and a memcpy floor. Keys: reduction {small|large: {frames, area_m2, raw_mb,
// png_kb, jpeg_kb, sent_kb, ratio, psnr_db, ...}}, comparison, speed.
Result<nlohmann::json> RunReductionBench(const ReductionBenchOptions& options);

struct LinkBenchOptions {
  uint64_t seed = 1;             // Of the medium's losses and the payloads.
  int mosaics = 5;               // Mosaics the vehicle sends at once.
  size_t mosaic_bytes = 200000;  // Each.
  size_t command_bytes = 40;     // The vessel's commands while they are in transfer,
  size_t status_bytes = 120;     // and the vehicle's status 5 s after each, outranking them,
  double command_every_s = 30;   // one this often.
  // fls-link-sim's directory; empty: the process runs (throttle, relay ceiling) are skipped.
  std::string bin_dir;
  double throttle_bps = 100000;  // The throttle run's configured rate,
  int throttle_frames = 60;      // over this many 1,024-byte frames.
  int relay_frames = 2000;       // The ceiling run: 60 kB frames through a 100 Gbps channel.
  size_t fec_group = 8;          // The *_fec cases: a repair packet per this many fragments.
};

// The transport (common/link ARQ) over the shared half-duplex medium of fls-link-sim in virtual
// time, cases clean / loss10 / burst30: messages delivered, efficiency, command latency while
// mosaics are in transfer; then fls-link-sim as a process: throttle fidelity and relay ceiling.
Result<nlohmann::json> RunLinkBench(const LinkBenchOptions& options);

struct SoakOptions {
  std::string bin_dir;   // Where the daemons are.
  std::string work_dir;  // Where the two missions run; kept. "": a temporary folder, removed.
  uint64_t seed = 1;
  double warp = 40.0;
  int frames = 500;  // The mission's pings, at ping_rate_hz along a straight transect.
  double ping_rate_hz = 2.0;
  int partial_every = 20;
  double cell_m = 0.5;
  double burst_loss = 0.30;  // Long-run loss of the Gilbert-Elliott bursts (3 packets long).
  double outage_start_s = 110.0;
  double outage_s = 120.0;
  // fls-subsea is killed once the outage is over and a partial mosaic is in transfer, and
  // started again this much later; fls-topside is killed and started again this long after
  // fls-subsea's kill (mission time).
  double subsea_down_s = 5.0;
  double topside_after_s = 40.0;
  int forged = 100;
  int replayed = 100;
};
// issue 8's soak: the same mission twice over fls-link-sim's clean-5400 modem with a sealed
// link, once without faults and once through burst_loss bursty loss, an outage, a SIGKILL and
// restart of fls-subsea while its backlog is in transfer, a SIGKILL and restart of fls-topside,
// and an attacker sending forged commands and replayed packets. Keys (contract): sent,
// delivered, lost, duplicates, expired, forged_tried, forged_accepted, replayed_tried,
// replayed_accepted, subsea_restarts, topside_restarts, mosaic_identical,
// commands_executed_once; and how each was measured (docs/security.md).
Result<nlohmann::json> RunSoakBench(const SoakOptions& options);

struct LoadOptions {
  std::string bin_dir;   // Where the daemons are.
  std::string work_dir;  // Where the fleet runs; kept. "": a temporary folder, removed.
  uint64_t seed = 1;     // Vehicle i flies seed + i.
  int vehicles = 8;
  int clients = 20;  // Console pages; one in ten reads slowly.
  double warp = 20.0;
  int frames = 300;  // Each vehicle's pings along its transect.
  double ping_rate_hz = 2.0;
  int partial_every = 20;
  double cell_m = 0.5;
  std::string modem = "clean-5400";  // fls-link-sim's preset, one per vehicle.
  double loss = 0.05;                // I.i.d. packet loss on each vehicle's link.
  double timeout_s = 600;            // Wall time once the vehicles are up.
  // fls-topside --memory-budget-mb: the fleet's mosaic tiles in memory (2 MB, 4 tiles, per
  // vehicle by default, so that spilling runs under the load too); 0: no limit.
  double memory_budget_mb = 16;
};
// issue 8's load: one fls-topside serving `vehicles` vehicles, each through its own
// fls-link-sim and key, and `clients` console pages that do what the page does (its files, a
// WebSocket, tiles on each new mosaic). Per vehicle, partials sent against received (nothing
// lost, nothing of another vehicle's), each vehicle's console command executed; per page,
// states and tiles; fls-topside's memory over the mission (docs/console.md "Several vehicles").
Result<nlohmann::json> RunLoadBench(const LoadOptions& options);

}  // namespace fls::bench
