#include "fls/subsea/offline.h"

#include <signal.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "fls/common/envelope.h"
#include "fls/common/files.h"
#include "fls/common/mosaic_export.h"
#include "fls/common/partial_codec.h"
#include "fls/subsea/vehicle.h"

namespace fls::subsea {
namespace {

constexpr uint64_t kMaxPartialCells = 64'000'000;

// SIGINT or SIGTERM during a run: the loop stops after the ping in hand, so the mosaic so far
// is written and the tile spill folder removed (a default handler would leave it behind).
volatile std::sig_atomic_t g_stop_signal = 0;
extern "C" void OnStopSignal(int signo) { g_stop_signal = signo; }

// Installs OnStopSignal for SIGINT and SIGTERM while in scope.
class StopSignals {
 public:
  StopSignals() {
    g_stop_signal = 0;
    struct sigaction sa {};
    sa.sa_handler = OnStopSignal;
    sigemptyset(&sa.sa_mask);
    ::sigaction(SIGINT, &sa, &old_int_);
    ::sigaction(SIGTERM, &sa, &old_term_);
  }
  ~StopSignals() {
    ::sigaction(SIGINT, &old_int_, nullptr);
    ::sigaction(SIGTERM, &old_term_, nullptr);
  }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

 private:
  struct sigaction old_int_ {};
  struct sigaction old_term_ {};
};

void DrawProgress(double fraction, uint64_t frames, uint64_t partials) {
  constexpr int kWidth = 40;
  const int filled = fraction < 0 ? 0 : static_cast<int>(fraction * kWidth + 0.5);
  std::string bar(static_cast<size_t>(filled), '#');
  bar.resize(kWidth, fraction < 0 ? '?' : '.');
  std::fprintf(stderr, "\r[%s] %5.1f%%  %llu frames, %llu partial mosaics", bar.c_str(),
               fraction < 0 ? 0.0 : 100.0 * fraction, static_cast<unsigned long long>(frames),
               static_cast<unsigned long long>(partials));
  std::fflush(stderr);
}

}  // namespace

Result<OfflineResult> RunOffline(const config::SubseaConfig& config, const std::string& out_dir,
                                 bool progress) {
  namespace fs = std::filesystem;
  const fs::path out_path = out_dir;
  if (Status s = EnsureDirectory((out_path / "partials").string()); !s.ok()) return s;
  // Post-mission analysis keeps every partial: the send trigger is for the link.
  config::SubseaConfig offline = config;
  offline.mutable_atr()->set_send_threshold(0);
  auto created = Vehicle::Create(offline);
  if (!created.ok()) return created.status();
  Vehicle& v = *created.value();
  auto frame = geo::LocalFrame::Create({config.origin_lat_deg(), config.origin_lon_deg()});
  if (!frame.ok()) return frame.status();
  const geo::UtmCoord origin = frame->origin_utm();

  OfflineResult result;
  result.has_nav = v.has_nav();
  // Without navigation the world files are in the local frame: metres from the origin.
  const double e0 = result.has_nav ? 0.0 : origin.easting_m;
  const double n0 = result.has_nav ? 0.0 : origin.northing_m;
  const auto start = std::chrono::steady_clock::now();
  nlohmann::json detections = nlohmann::json::array();  // The ATR's, over every partial.
  // Writes the partial mosaics among `out` as they would arrive: decoded, coverage as alpha.
  auto write_partials = [&](const Vehicle::Outbox& out) -> Status {
    for (const auto& bytes : out) {
      auto env = ParseEnvelope(bytes);
      if (!env.ok() || env->kind() != wire::KIND_PARTIAL_MOSAIC) continue;
      wire::PartialMosaic pm;
      if (Status s = ParsePayload(*env, &pm); !s.ok()) return s;
      for (const wire::Detection& d : pm.detections()) {
        nlohmann::json j = DetectionJson(d);
        j["partial_id"] = pm.id();
        detections.push_back(std::move(j));
      }
      auto raster = DecodePartialImage(pm, kMaxPartialCells);
      if (!raster.ok()) return raster.status();
      char name[64];
      std::snprintf(name, sizeof(name), "partial_%04llu.png",
                    static_cast<unsigned long long>(pm.id()));
      const auto& g = pm.georef();
      if (Status s = WriteRasterPng(raster->values, raster->mask, g.top_left_easting_m() - e0,
                                    g.top_left_northing_m() - n0, g.cell_m(),
                                    (out_path / "partials" / name).string());
          !s.ok()) {
        return s;
      }
      ++result.partials;
    }
    return Status::Ok();
  };
  Vehicle::Outbox out;
  double t = 0.0;
  auto last_draw = start;
  bool more = true;
  const std::string record_path = (out_path / "registration.jsonl").string();
  std::ofstream records(record_path);
  if (!records) return Status::IoError("cannot write " + record_path);
  uint64_t recorded = 0;
  StopSignals stop_signals;
  while (more && g_stop_signal == 0) {
    more = v.Ping(t, &out);  // The call that finds the end publishes the last partial.
    if (v.counters().frames_processed > recorded) {
      recorded = v.counters().frames_processed;
      records << RegistrationRecordJson(v.last_registration()).dump() << '\n';
    }
    t += v.ping_interval_s();
    if (Status s = write_partials(out); !s.ok()) return s;
    out.clear();
    if (progress && std::chrono::steady_clock::now() - last_draw > std::chrono::milliseconds(100)) {
      DrawProgress(v.source_progress(), v.counters().frames_processed, result.partials);
      last_draw = std::chrono::steady_clock::now();
    }
  }
  result.frames = v.counters().frames_processed;
  const int stopped_by = g_stop_signal;
  if (progress) {
    DrawProgress(1.0, result.frames, result.partials);
    std::fputc('\n', stderr);
  }
  const TileMosaic& m = v.mosaic();
  if (Status s = WriteMosaicPng(m, m.Bounds(), (out_path / "mosaic.png").string(), e0, n0);
      !s.ok()) {
    return s;
  }
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (Status s = WriteJsonFile((out_path / "detections.json").string(), detections); !s.ok())
    return s;
  result.summary = {{"frames", result.frames},
                    {"frames_refused", v.counters().frames_refused},
                    {"frames_clipped", v.counters().frames_clipped},
                    {"partial_mosaics", result.partials},
                    {"detections", detections.size()},
                    {"cell_m", m.cell_m()},
                    {"width_cells", m.Bounds().width()},
                    {"height_cells", m.Bounds().height()},
                    {"has_nav", result.has_nav},
                    {"world_file_frame", result.has_nav ? "utm" : "local"},
                    {"utm_zone", origin.zone},
                    {"utm_north", origin.north},
                    {"wall_s", wall_s},
                    {"frames_per_s", wall_s > 0 ? result.frames / wall_s : 0.0},
                    {"stopped_by_signal", stopped_by},
                    {"source_error", v.source_status().ok() ? "" : v.source_status().message()}};
  if (Status s = WriteJsonFile((out_path / "offline.json").string(), result.summary); !s.ok())
    return s;
  if (!v.source_status().ok()) return v.source_status();
  if (stopped_by != 0) {
    return Status::Unavailable("stopped by signal " + std::to_string(stopped_by) + " after " +
                               std::to_string(result.frames) + " frames; " + out_dir +
                               " holds the mosaic of those");
  }
  return result;
}

}  // namespace fls::subsea
