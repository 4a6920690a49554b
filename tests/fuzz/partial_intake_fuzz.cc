// The station's intake of what arrives over the link (topside/station.h): each chunk of the
// input (fuzz_support.h) is an Envelope given to Station::HandleMessage, as TopsideApp gives it
// every message the link delivers: parsing, the kind, partial mosaics checked against the
// bounds of fls/common/limits.h and the operating area, decoded and pasted into the global
// mosaic; statuses, summaries and acks recorded. A fresh station per input (no files), so that
// every run can be reproduced from its input alone. Checks: nothing crashes or throws; every
// partial is counted once as received, duplicate, bad or refused; the global mosaic stays
// within the operating area (its radius and a partial's side around the first partial); the
// mosaic's export would fit the export bound once decimated; a small render and the statistics
// work.
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>

#include "fls/common/envelope.h"
#include "fls/common/limits.h"
#include "fls/common/mosaic_export.h"
#include "fls/topside/station.h"
#include "fuzz_support.h"

namespace fls::topside {
namespace {

constexpr double kRadiusM = 2000.0;

config::TopsideConfig Config() {
  config::TopsideConfig c;
  c.set_out_dir("unused");  // No export and no log: nothing is written.
  c.set_operating_area_radius_m(kRadiusM);
  const Status valid = ValidateConfig(c);
  FLS_FUZZ_CHECK(valid.ok(), valid.message());
  return c;
}

uint64_t PartialsCounted(const StationCounters& n) {
  return n.partial_mosaics_received + n.partial_mosaics_duplicate + n.partial_mosaics_bad +
         n.partial_mosaics_refused;
}

}  // namespace
}  // namespace fls::topside

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fls;
  using namespace fls::topside;
  static const bool kQuiet = [] {
    spdlog::set_level(spdlog::level::off);
    return true;
  }();
  (void)kQuiet;
  auto created = Station::Create(Config());
  FLS_FUZZ_CHECK(created.ok(), created.status().message());
  Station& st = *created.value();
  uint64_t partials = 0;
  double now_s = 0.0;
  for (std::span<const uint8_t> chunk : fuzz::SplitChunks({data, size})) {
    auto env = ParseEnvelope(chunk);
    const bool is_partial =
        env.ok() && env->kind() == wire::KIND_PARTIAL_MOSAIC && env->destination_id() == kVesselId;
    Station::Outbox out;
    const Status s = st.HandleMessage(chunk, now_s, &out);
    FLS_FUZZ_CHECK(s.ok(), "no log, so nothing can fail to be kept: " + s.message());
    now_s += 1.0;
    // Each partial is counted once at most (a refused one once per id).
    if (is_partial) ++partials;
    FLS_FUZZ_CHECK(PartialsCounted(st.counters()) <= partials, "more partials counted than came");
    if (const TileMosaic* m = st.mosaic().mosaic(); m && !st.mosaic().empty()) {
      const CellBox b = st.mosaic().Bounds();
      const double reach_m = 2 * kRadiusM + 2 * limits::kMaxPartialSideM;
      FLS_FUZZ_CHECK(b.width() * m->cell_m() <= reach_m && b.height() * m->cell_m() <= reach_m,
                     "the global mosaic left the operating area");
      const int factor = ExportFactor(b, limits::kMaxExportCells);
      FLS_FUZZ_CHECK(static_cast<double>(CeilDiv(b.width(), factor)) *
                             static_cast<double>(CeilDiv(b.height(), factor)) <=
                         static_cast<double>(limits::kMaxExportCells),
                     "an export would exceed its bound");
      cv::Mat values, alpha;
      st.mosaic().Render({b.col0, b.row0, b.col0 + std::min<int64_t>(b.width(), 64),
                          b.row0 + std::min<int64_t>(b.height(), 64)},
                         &values, &alpha);
    }
  }
  const nlohmann::json stats = st.StatsJson();
  FLS_FUZZ_CHECK(stats.contains("partial_mosaics_refused"), "stats");
  return 0;
}
