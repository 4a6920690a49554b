// fls-bench SUITE [--json] [options]: the project's benchmarks.
#include <algorithm>
#include <iostream>

#include "fls/bench/suites.h"
#include "fls/common/cli.h"
#include "fls/common/files.h"

namespace po = boost::program_options;

int main(int argc, char** argv) {
  const fls::CliSpec spec{
      "fls-bench", "SUITE [--json] [options]",
      "Benchmarks. Suites in this build:\n"
      "  atr   the paper's Tables 1-2: target-driven ATR on raw frames and on partial mosaics\n"
      "        (every 5, 10, 20 frames) of simulated circles around a cylinder with echosounder\n"
      "        interference (--seeds missions from --seed); detection speed, 2,000 x 2,000 cells\n"
      "  link  the transport over fls-link-sim's half-duplex 5,400 bps medium (1,000 m, 2,048 B\n"
      "        packets) in virtual time: cases clean, loss10 (10 % i.i.d.), burst30 (30 % in\n"
      "        Gilbert-Elliott bursts): efficiency, messages delivered, command latency (p95)\n"
      "        while 5 x 200 KB mosaics are in transfer; then fls-link-sim as a process on\n"
      "        loopback: throttle fidelity (--throttle-bps) and the relay's ceiling. Also loss30\n"
      "        (30 % i.i.d.) and each case again with erasure coding (NAME_fec: a repair packet\n"
      "        per --fec-group mosaic fragments) against ARQ alone\n"
      "  mosaic  projection + NCC registration + tile mosaic of 512 x 1024 pings (130 deg, 50 m,\n"
      "          0.1 m cells, one thread) against OpenCV's whole-image path (warpAffine +\n"
      "          accumulate, no registration), same frames\n"
      "  reduction  the paper's Table 3 on simulated missions (small: 141 Reson-like frames;\n"
      "          large: the paper's 8,827 BlueView-like frames; --large-frames N for fewer):\n"
      "          raw frames, mosaic as PNG, JPEG q85 and as sent (fewest bytes at PSNR >= 30 dB\n"
      "          over codec, cell scale and quality), ratio; 2,000 x 2,000-cell compression speed\n"
      "  registration  simulated transects (feature_rich, featureless, dgps_jumps) mosaicked\n"
      "          with nav_only, ncc, phase and auto: position errors against the truth\n"
      "  resume  fls-subsea's restart after --frames pings (6,600; the simulated lawnmower at\n"
      "        10 Hz) from its state directory: from the mission snapshot (--snapshot-every,\n"
      "        15 s) against the whole mission log replayed; what the snapshots cost the mission\n"
      "  sim   the simulator's rendering rate for 512 beams x 1024 samples on one core,\n"
      "        against the floor of writing the same bytes (median of --repetitions runs)\n"
      "  soak  issue 8: one mission twice through the real daemons over a sealed clean-5400\n"
      "        modem, fault-free and through 30 % bursty loss, a 120 s outage, SIGKILL and\n"
      "        restart of fls-subsea with a partial mosaic in transfer, of fls-topside, and\n"
      "        100 forged + 100 replayed packets: nothing lost or duplicated, the mosaic\n"
      "        pixel-identical, every command executed once, no attack accepted (--warp,\n"
      "        --soak-frames, --keep-dir; docs/security.md).\n"
      "  load  issue 8: one fls-topside serving 8 vehicles, each through its own fls-link-sim\n"
      "        (clean-5400, 5 % loss) and key, and 20 console pages (files, WebSocket, tiles;\n"
      "        one in ten slow): nothing lost, no cross-talk, every command executed, the\n"
      "        station's memory over the mission (--vehicles, --clients, --load-frames,\n"
      "        --warp, --keep-dir; docs/console.md).\n"
      "With --json the last line of stdout is one JSON object."};
  po::options_description options("Options");
  // clang-format off
  options.add_options()
      ("suite", po::value<std::string>(), "the suite to run")
      ("json", "print the figures as one JSON object on the last line")
      ("frames", po::value<int>(), "frames per run (sim: 200, mosaic: 3000)")
      ("repetitions", po::value<int>()->default_value(5), "runs; the median is reported")
      ("beams", po::value<int>()->default_value(512), "beams (sim)")
      ("samples", po::value<int>()->default_value(1024), "range samples (sim)")
      ("no-nav-filter", "registration: mosaic without the navigation filter")
      ("targets", po::value<uint32_t>()->default_value(6), "registration: targets per transect")
      ("clutter", po::value<uint32_t>()->default_value(20), "registration: clutter objects"
       " per transect")
      ("trace-dir", po::value<std::string>(),
       "registration: write SCENARIO_METHOD.jsonl per run there (one line per ping: how it was "
       "placed, why, and its true error) and SCENARIO_compare.jpg/.png (the methods' mosaics "
       "stacked, true targets ringed)")
      ("seed", po::value<uint64_t>()->default_value(1), "registration: the missions' seed; link: "
       "the medium's")
      ("throttle-bps", po::value<double>()->default_value(100000),
       "link: fls-link-sim's configured rate in the throttle run")
      ("no-processes", "link: skip the runs of fls-link-sim as a process")
      ("fec-group", po::value<unsigned>()->default_value(8), "link: the *_fec cases' repair "
       "packet per this many mosaic fragments (1..64)")
      ("seeds", po::value<int>()->default_value(10), "atr: missions, seeds --seed onwards")
      ("picture", po::value<std::string>(), "atr: write a raw frame and its partial mosaic "
       "(10 frames) with the detections drawn to this PNG")
      ("correlate-every", po::value<int>()->default_value(1),
       "mosaic: register every Nth frame against the mosaic (NCC); 0: off")
      ("max-shift-residual-cells", po::value<double>()->default_value(0.0),
       "registration: a correction this close to whole cells moves the frame instead of "
       "re-projecting it (as mosaic.max_shift_residual_cells)")
      ("decimation", po::value<int>()->default_value(1),
       "mosaic, registration: correlate on cells this many times coarser (as "
       "mosaic.registration_decimation)")
      ("large-frames", po::value<int>()->default_value(8827),
       "reduction: frames of the large mission, the same survey at a scaled ping rate (8827 or "
       "0: the paper's, about 2 minutes)")
      ("skip-large", "reduction: only the small mission")
      ("psnr-floor-db", po::value<double>()->default_value(30.0),
       "reduction: the PSNR what is sent must keep")
      ("detail-floor-db", po::value<double>()->default_value(36.0),
       "reduction: a stricter PSNR floor, reported beside")
      ("max-scale", po::value<int>()->default_value(2),
       "reduction: cell scales searched, 1..this")
      ("out-dir", po::value<std::string>(),
       "reduction: write NAME_mosaic.png, NAME_sent_psnrF.png (decoded) and 500 x 500-cell "
       "close-ups there")
      ("warp", po::value<double>(), "soak, load: mission time per wall second (soak 40, load 20)")
      ("soak-frames", po::value<int>()->default_value(500), "soak: pings of the mission (2 Hz)")
      ("vehicles", po::value<int>()->default_value(8), "load: vehicles of the fleet (1..64)")
      ("clients", po::value<int>()->default_value(20), "load: console pages (0..200)")
      ("load-frames", po::value<int>()->default_value(300), "load: each vehicle's pings (2 Hz)")
      ("station-budget-mb", po::value<double>()->default_value(16), "load: fls-topside's --memory-budget-mb (0: no limit)")
      ("keep-dir", po::value<std::string>(), "soak, load, resume: run the missions in this directory and "
       "keep their logs, state and outputs (default: a temporary one, removed)")
      ("snapshot-every", po::value<double>()->default_value(15.0),
       "resume: snapshot_interval_s, seconds of mission time (> 0)")
      ("memory-budget-mb", po::value<int>()->default_value(256),
       "mosaic: tiles kept in memory, the rest spilled to a temp dir; 0: no limit");
  // clang-format on
  po::positional_options_description positional;
  positional.add("suite", 1);
  po::variables_map vm;
  try {
    options.add_options()("help,h", "print this help and exit")("version", "print the version");
    po::store(po::command_line_parser(argc, argv).options(options).positional(positional).run(),
              vm);
    if (vm.count("help")) {
      std::cout << "Usage: " << spec.program << " " << spec.synopsis << "\n\n"
                << spec.summary << "\n\n"
                << options;
      return fls::kExitOk;
    }
    if (vm.count("version")) {
      std::cout << spec.program << " " << fls::VersionString() << "\n";
      return fls::kExitOk;
    }
    po::notify(vm);
  } catch (const po::error& e) {
    return fls::Fail(spec.program, e.what(), fls::kExitUsage);
  }
  if (!vm.count("suite"))
    return fls::Fail(spec.program,
                     "name a SUITE (atr, link, load, mosaic, reduction, registration, resume, sim, soak)",
                     fls::kExitUsage);
  const std::string suite = vm["suite"].as<std::string>();
  if ((vm.count("frames") && vm["frames"].as<int>() < 1) || vm["repetitions"].as<int>() < 1) {
    return fls::Fail(spec.program, "--frames and --repetitions must be >= 1", fls::kExitUsage);
  }
  fls::Result<nlohmann::json> result = fls::Status::InvalidArgument(
      "unknown suite '" + suite +
      "' (this build has: atr, link, load, mosaic, reduction, registration, resume, sim, soak)");
  if (suite == "mosaic") {
    fls::bench::MosaicBenchOptions o;
    if (vm.count("frames")) o.frames = vm["frames"].as<int>();
    o.repetitions = vm["repetitions"].as<int>();
    o.beams = vm["beams"].as<int>();
    o.samples = vm["samples"].as<int>();
    o.correlate_every = vm["correlate-every"].as<int>();
    o.memory_budget_mb = vm["memory-budget-mb"].as<int>();
    o.decimation = vm["decimation"].as<int>();
    if (o.decimation < 1 || o.decimation > 8) {
      return fls::Fail(spec.program, "--decimation must be 1..8", fls::kExitUsage);
    }
    if (o.correlate_every < 0 || o.memory_budget_mb < 0) {
      return fls::Fail(spec.program, "--correlate-every and --memory-budget-mb must be >= 0",
                       fls::kExitUsage);
    }
    result = fls::bench::RunMosaicBench(o);
  } else if (suite == "reduction") {
    fls::bench::ReductionBenchOptions o;
    o.seed = vm["seed"].as<uint64_t>();
    o.repetitions = vm["repetitions"].as<int>();
    o.large_frames = vm["large-frames"].as<int>();
    o.skip_large = vm.count("skip-large") > 0;
    o.psnr_floor_db = vm["psnr-floor-db"].as<double>();
    o.detail_floor_db = vm["detail-floor-db"].as<double>();
    o.max_scale = vm["max-scale"].as<int>();
    if (vm.count("out-dir")) o.out_dir = vm["out-dir"].as<std::string>();
    if (o.large_frames < 0 || o.max_scale < 1 || o.max_scale > 8) {
      return fls::Fail(spec.program, "--large-frames must be >= 0 and --max-scale 1..8",
                       fls::kExitUsage);
    }
    result = fls::bench::RunReductionBench(o);
  } else if (suite == "atr") {
    fls::bench::AtrBenchOptions o;
    o.seed = vm["seed"].as<uint64_t>();
    o.seeds = vm["seeds"].as<int>();
    if (vm.count("frames")) o.frames = vm["frames"].as<int>();
    if (vm.count("picture")) o.picture_path = vm["picture"].as<std::string>();
    o.speed_repetitions = std::max(3, 2 * vm["repetitions"].as<int>() - 1);
    if (o.seeds < 1) return fls::Fail(spec.program, "--seeds must be >= 1", fls::kExitUsage);
    result = fls::bench::RunAtrBench(o);
  } else if (suite == "registration") {
    fls::bench::RegistrationBenchOptions o;
    o.nav_filter = vm.count("no-nav-filter") == 0;
    o.targets = vm["targets"].as<uint32_t>();
    o.clutter = vm["clutter"].as<uint32_t>();
    o.decimation = static_cast<uint32_t>(std::clamp(vm["decimation"].as<int>(), 1, 8));
    o.max_shift_residual_cells = vm["max-shift-residual-cells"].as<double>();
    o.seed = vm["seed"].as<uint64_t>();
    if (vm.count("trace-dir")) o.trace_dir = vm["trace-dir"].as<std::string>();
    result = fls::bench::RunRegistrationBench(o);
  } else if (suite == "link") {
    fls::bench::LinkBenchOptions o;
    o.seed = vm["seed"].as<uint64_t>();
    o.throttle_bps = vm["throttle-bps"].as<double>();
    if (!(o.throttle_bps >= 1000 && o.throttle_bps <= 1e9)) {
      return fls::Fail(spec.program, "--throttle-bps must be in [1000, 1e9]", fls::kExitUsage);
    }
    o.fec_group = vm["fec-group"].as<unsigned>();
    if (o.fec_group < 1 || o.fec_group > 64) {
      return fls::Fail(spec.program, "--fec-group must be in [1, 64]", fls::kExitUsage);
    }
    if (vm.count("no-processes") == 0) o.bin_dir = fls::ExecutableDir();
    result = fls::bench::RunLinkBench(o);
  } else if (suite == "soak") {
    fls::bench::SoakOptions o;
    o.bin_dir = fls::ExecutableDir();
    o.seed = vm["seed"].as<uint64_t>();
    if (vm.count("warp")) o.warp = vm["warp"].as<double>();
    o.frames = vm["soak-frames"].as<int>();
    if (!(o.warp >= 1 && o.warp <= 200)) {
      return fls::Fail(spec.program, "--warp must be in [1, 200]", fls::kExitUsage);
    }
    if (o.frames < 200) {
      return fls::Fail(spec.program, "--soak-frames must be >= 200 (the faults need 150 s)",
                       fls::kExitUsage);
    }
    if (vm.count("keep-dir")) o.work_dir = vm["keep-dir"].as<std::string>();
    result = fls::bench::RunSoakBench(o);
  } else if (suite == "load") {
    fls::bench::LoadOptions o;
    o.bin_dir = fls::ExecutableDir();
    o.seed = vm["seed"].as<uint64_t>();
    if (vm.count("warp")) o.warp = vm["warp"].as<double>();
    o.vehicles = vm["vehicles"].as<int>();
    o.clients = vm["clients"].as<int>();
    o.frames = vm["load-frames"].as<int>();
    o.memory_budget_mb = vm["station-budget-mb"].as<double>();
    if (!(o.warp >= 1 && o.warp <= 200)) {
      return fls::Fail(spec.program, "--warp must be in [1, 200]", fls::kExitUsage);
    }
    if (o.vehicles < 1 || o.vehicles > 64 || o.clients < 0 || o.clients > 200 || o.frames < 40) {
      return fls::Fail(spec.program,
                       "--vehicles must be 1..64, --clients 0..200 and --load-frames >= 40",
                       fls::kExitUsage);
    }
    if (vm.count("keep-dir")) o.work_dir = vm["keep-dir"].as<std::string>();
    result = fls::bench::RunLoadBench(o);
  } else if (suite == "resume") {
    fls::bench::ResumeBenchOptions o;
    if (vm.count("frames")) o.pings = static_cast<uint64_t>(vm["frames"].as<int>());
    o.repetitions = vm["repetitions"].as<int>();
    o.snapshot_interval_s = vm["snapshot-every"].as<double>();
    if (!(o.snapshot_interval_s > 0 && o.snapshot_interval_s <= 86400)) {
      return fls::Fail(spec.program, "--snapshot-every must be in (0, 86400]", fls::kExitUsage);
    }
    if (vm.count("keep-dir")) o.work_dir = vm["keep-dir"].as<std::string>();
    result = fls::bench::RunResumeBench(o);
  } else if (suite == "sim") {
    fls::bench::SimBenchOptions o;
    if (vm.count("frames")) o.frames = vm["frames"].as<int>();
    o.repetitions = vm["repetitions"].as<int>();
    o.beams = vm["beams"].as<int>();
    o.samples = vm["samples"].as<int>();
    result = fls::bench::RunSimBench(o);
  } else {
    return fls::Fail(spec.program, result.status().message(), fls::kExitUsage);
  }
  if (!result.ok()) return fls::Fail(spec.program, result.status().message(), fls::kExitFailure);
  if (vm.count("json")) std::cout << result->dump() << "\n";
  return fls::kExitOk;
}
