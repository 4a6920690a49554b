// fls-linkbudget: sweeps bit rate x loss x publishing policy over a simulated mission; CSV and
// PNG plots of the time from trigger to operator and of the backlog.
#include <iostream>
#include <sstream>

#include "fls/common/cli.h"
#include "fls/linkbudget/sweep.h"

namespace po = boost::program_options;

namespace {

// "80,600,5400" -> {80, 600, 5400}; false on anything else.
template <typename T>
bool ParseList(const std::string& text, std::vector<T>* out) {
  out->clear();
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    std::stringstream one(item);
    T v;
    if (!(one >> v) || !(one >> std::ws).eof()) return false;
    out->push_back(v);
  }
  return !out->empty();
}

}  // namespace

int main(int argc, char** argv) {
  const fls::CliSpec spec{
      "fls-linkbudget",
      "--out DIR [--bitrates LIST] [--losses LIST] [--every LIST] [--deadline-s S] [--frames N]",
      "Link-budget experiments: a simulated mission's vehicle publishes partial mosaics under\n"
      "each publishing policy (a partial every N pings), and its messages cross the reliable\n"
      "transport (selective-repeat ARQ) over a half-duplex acoustic link at each bit rate and\n"
      "i.i.d. packet loss (32 B packets up to 100 bps, 192 B up to 1,000 bps, 2,048 B above;\n"
      "1,000 m). Writes DIR/runs.csv (one row per run), DIR/partials.csv (each partial mosaic's\n"
      "trigger and delivery times), DIR/backlog.csv, and DIR/latency.png and DIR/backlog.png\n"
      "(one panel per bit rate). --deadline-s turns on the vehicle's link budget, which adapts\n"
      "each partial to arrive within that time. Deterministic for a seed."};
  po::options_description options("Options");
  options.add_options()("out", po::value<std::string>(), "output directory (required)")(
      "bitrates", po::value<std::string>()->default_value("80,600,5400"), "bit rates, bps")(
      "losses", po::value<std::string>()->default_value("0,0.1,0.3"),
      "i.i.d. packet loss probabilities")("every", po::value<std::string>()->default_value("20,60"),
                                          "publishing policies: a partial mosaic every N pings")(
      "deadline-s", po::value<double>()->default_value(0.0),
      "> 0: the vehicle's link budget (link_budget.deadline_s) at each bit rate")(
      "send-threshold", po::value<uint32_t>()->default_value(0),
      "atr.send_threshold (0: every partial sent whole)")(
      "scenario", po::value<std::string>()->default_value("lawnmower"),
      "lawnmower|circle|cross|transect")("frames", po::value<uint32_t>()->default_value(2000),
                                         "pings of the mission, at 10 Hz")(
      "seed", po::value<uint64_t>()->default_value(1), "mission and loss seed")(
      "distance-m", po::value<double>()->default_value(1000.0), "vehicle to vessel range")(
      "mosaic-ttl-s", po::value<double>()->default_value(3600.0),
      "a partial mosaic not delivered by then is given up")("json",
                                                            "print the runs as one JSON object");
  po::variables_map vm;
  if (auto code = fls::ParseCommandLine(spec, options, argc, argv, &vm)) return *code;
  fls::linkbudget::SweepOptions o;
  if (!vm.count("out")) return fls::Fail(spec.program, "--out DIR is required", fls::kExitUsage);
  o.out_dir = vm["out"].as<std::string>();
  if (!ParseList(vm["bitrates"].as<std::string>(), &o.bitrates_bps) ||
      !ParseList(vm["losses"].as<std::string>(), &o.losses) ||
      !ParseList(vm["every"].as<std::string>(), &o.every_frames)) {
    return fls::Fail(spec.program,
                     "--bitrates, --losses and --every take comma-separated numbers, e.g. 80,600",
                     fls::kExitUsage);
  }
  o.deadline_s = vm["deadline-s"].as<double>();
  o.send_threshold = vm["send-threshold"].as<uint32_t>();
  o.scenario = vm["scenario"].as<std::string>();
  o.frames = vm["frames"].as<uint32_t>();
  o.seed = vm["seed"].as<uint64_t>();
  o.distance_m = vm["distance-m"].as<double>();
  o.mosaic_ttl_s = vm["mosaic-ttl-s"].as<double>();
  auto result = fls::linkbudget::RunSweep(o);
  if (!result.ok()) {
    const bool usage = result.status().code() == fls::Status::Code::kInvalidArgument;
    return fls::Fail(spec.program, result.status().message(),
                     usage ? fls::kExitUsage : fls::kExitFailure);
  }
  if (vm.count("json")) std::cout << result->dump() << "\n";
  return fls::kExitOk;
}
