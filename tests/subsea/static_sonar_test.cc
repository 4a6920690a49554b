// Ground truth for a static sonar: a simulated Oculus M750d (512 beams on an uneven bearing
// table) fixed in place, recorded to a log and mosaicked from that log as fls-subsea --offline
// does (a Vehicle whose input is the recording). The targets must land where the simulator put
// them, and averaging the pings must beat the speckle down.
//
// Geometry: the log keeps the simulator's navigation (nav_errors off, so it is the true pose: the
// sonar at the local origin, 5 m above a flat seabed, looking east). The mosaic's default
// ground_range projection then maps each slant range r to the ground range sqrt(r^2 - h^2) with
// h from the navigation's altitude, the inverse of what the renderer does, so the expected place
// of a target in the mosaic is simply its true local position. (Without navigation the vehicle
// would place the sonar at the origin heading north and project orthographically, putting a
// target at its slant range instead; SlantRangeAsGroundRangeMisplacesTargets shows that this
// is more than the tolerance off.)
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <vector>

#include "fls/common/geo.h"
#include "fls/common/mosaic_export.h"
#include "fls/common/recording.h"
#include "fls/common/tile_mosaic.h"
#include "fls/sim/simulator.h"
#include "fls/subsea/vehicle.h"
#include "fls/testing/test_support.h"

namespace fls::subsea {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
constexpr double kOriginLatDeg = 43.095;
constexpr double kOriginLonDeg = 5.93;
constexpr uint32_t kPings = 30;
// The claim: a target is mosaicked within this of where it is.
constexpr double kPositionToleranceM = 0.3;
// The claim: averaging kPings pings cuts the speckle's spread to under this fraction of one's.
constexpr double kSpeckleReduction = 0.5;
// Where a target is looked for: this far either side of where it should be (a wrong bearing
// table moves a target by up to ~2 m at these ranges; targets are at least 8 m apart).
constexpr double kSearchHalfM = 3.0;
// A target counts as in view when its whole footprint (radius <= 1 m) is well inside the kept
// fan: this far inside the range limits and the edge cut.
constexpr double kInViewMarginM = 2.0;
constexpr double kInViewMarginDeg = 5.0;

struct Target {
  uint32_t id = 0;
  std::string kind;
  Eigen::Vector2d xy_m{0, 0};  // Local frame: x east, y north.
};

// The scene, recorded once: the log with the sonar's own (uneven) bearing table, and the same
// pings relabelled with an evenly spaced table over the same field of view.
struct Scene {
  std::string error;  // Empty when the scene was made.
  std::string log_path;
  std::string even_log_path;
  std::vector<Target> targets;  // Mine-like objects, from the simulator's truth.
  Eigen::Vector2d sonar_xy_m{0, 0};
  double sonar_heading_deg = 0.0;
  double sonar_height_m = 0.0;
  double range_m = 0.0;
  double fov_deg = 0.0;
  double max_even_shift_deg = 0.0;  // Largest |uneven - even| bearing over the beams.
};

config::SimulatorConfig StaticOculus() {
  config::SimulatorConfig c;
  c.set_scenario("static");
  c.set_sonar("oculus-m750d");
  c.set_frames(kPings);
  c.set_seed(10);
  c.set_range_m(40);
  c.set_tilt_deg(20);  // Lights the seabed from ~10 m out to the far range at 5 m altitude.
  c.set_seabed("flat");
  c.set_targets(14);
  c.set_clutter(0);
  c.set_nav_errors(false);
  return c;
}

config::SubseaConfig MosaicOf(const std::string& log_path) {
  config::SubseaConfig c;
  c.set_origin_lat_deg(kOriginLatDeg);
  c.set_origin_lon_deg(kOriginLonDeg);
  c.set_input(log_path);
  c.mutable_partials()->set_every_frames(kPings);
  return c;
}

Scene MakeScene() {
  Scene s;
  auto fail = [](std::string why) {
    Scene failed;
    failed.error = std::move(why);
    return failed;
  };
  const std::string dir = test::TempDir("static_sonar");
  s.log_path = dir + "/static_oculus.flsrec";
  s.even_log_path = dir + "/static_oculus_even_bearings.flsrec";
  auto sim = sim::Simulator::Create(StaticOculus(), {kOriginLatDeg, kOriginLonDeg});
  if (!sim.ok()) return fail("simulator: " + sim.status().ToString());
  RecordingHeader header;
  header.writer = "static_sonar_test";
  header.sonar_model = "oculus-m750d";
  header.mission_origin = geo::LatLon{kOriginLatDeg, kOriginLonDeg};
  auto log = RecordingWriter::Create(s.log_path, header);
  auto even_log = RecordingWriter::Create(s.even_log_path, header);
  if (!log.ok() || !even_log.ok()) return fail("cannot write the logs in " + dir);
  double pan_deg = 0.0;
  while (std::optional<SonarFrame> f = sim.value()->Next()) {
    pan_deg = f->mount.pan_deg;
    if (Status st = log->Append(*f); !st.ok()) return fail(st.ToString());
    const std::vector<double> uneven = f->bearings_deg;
    const size_t n = uneven.size();
    for (size_t i = 0; i < n; ++i) {
      f->bearings_deg[i] = uneven.front() + (uneven.back() - uneven.front()) * i / (n - 1.0);
      s.max_even_shift_deg =
          std::max(s.max_even_shift_deg, std::abs(f->bearings_deg[i] - uneven[i]));
    }
    if (Status st = even_log->Append(*f); !st.ok()) return fail(st.ToString());
  }
  if (Status st = log->Close(); !st.ok()) return fail(st.ToString());
  if (Status st = even_log->Close(); !st.ok()) return fail(st.ToString());

  const nlohmann::json truth = sim.value()->TruthJson();
  for (const auto& t : truth["targets"]) {
    s.targets.push_back({t["id"].get<uint32_t>(), t["kind"].get<std::string>(),
                         Eigen::Vector2d(t["x_m"].get<double>(), t["y_m"].get<double>())});
  }
  const sim::TruePose& pose = sim.value()->true_pose();
  s.sonar_xy_m = {pose.x_m, pose.y_m};
  s.sonar_heading_deg = pose.heading_deg + pan_deg;
  s.sonar_height_m = truth["sonar_height_m"].get<double>();
  s.range_m = sim.value()->range_m();
  s.fov_deg = sim.value()->model().fov_deg;
  return s;
}

const Scene& TheScene() {
  static const Scene scene = MakeScene();
  return scene;
}

// Ground range (m) and bearing (deg, positive to starboard) of a local point from the sonar.
std::pair<double, double> RangeBearing(const Scene& s, const Eigen::Vector2d& xy_m) {
  const Eigen::Vector2d d = xy_m - s.sonar_xy_m;
  double bearing = std::atan2(d.x(), d.y()) / kDegToRad - s.sonar_heading_deg;
  bearing = std::remainder(bearing, 360.0);
  return {d.norm(), bearing};
}

// Inside the kept fan (after the near cut and the edge cut) with room for the footprint.
bool InView(const Scene& s, const config::SubseaConfig& c, const Eigen::Vector2d& xy_m) {
  const auto [ground_m, bearing_deg] = RangeBearing(s, xy_m);
  const double slant_m = std::hypot(ground_m, s.sonar_height_m);
  return slant_m > c.mosaic().near_cut_m() + kInViewMarginM &&
         slant_m < s.range_m - kInViewMarginM &&
         std::abs(bearing_deg) < s.fov_deg / 2 - c.mosaic().edge_cut_deg() - kInViewMarginDeg;
}

// The round mine-like targets (sphere, truncated cone) in view. Their footprint is a 1 m disc
// whatever the aspect; a cylinder's return depends on it (end-on it is no brighter than sand),
// so cylinders are left out.
std::vector<Target> RoundTargetsInView(const Scene& s, const config::SubseaConfig& c) {
  std::vector<Target> out;
  for (const Target& t : s.targets) {
    if (t.kind != "cylinder" && InView(s, c, t.xy_m)) out.push_back(t);
  }
  return out;
}

std::unique_ptr<Vehicle> Mosaic(const config::SubseaConfig& c, uint32_t pings) {
  EXPECT_OK(ValidateConfig(c));
  auto v = Vehicle::Create(c);
  EXPECT_OK(v);
  if (!v.ok()) return nullptr;
  Vehicle::Outbox out;
  for (uint32_t i = 0; i < pings && v.value()->Ping(i * 0.1, &out); ++i) out.clear();
  return std::move(v.value());
}

CellBox BoxAround(const TileMosaic& m, const geo::LocalFrame& frame, const Eigen::Vector2d& xy_m,
                  double half_m) {
  const geo::UtmCoord lo = frame.LocalToUtm(xy_m - Eigen::Vector2d(half_m, half_m));
  const geo::UtmCoord hi = frame.LocalToUtm(xy_m + Eigen::Vector2d(half_m, half_m));
  return {m.ColOf(lo.easting_m), m.RowOf(hi.northing_m), m.ColOf(hi.easting_m) + 1,
          m.RowOf(lo.northing_m) + 1};
}

// Local position of the centre of cell (col, row).
Eigen::Vector2d CellCentre(const TileMosaic& m, const geo::LocalFrame& frame, double col,
                           double row) {
  return frame.UtmToLocal(m.EastingOf(0) + (col + 0.5) * m.cell_m(),
                          m.NorthingOf(0) - (row + 0.5) * m.cell_m());
}

struct Located {
  bool found = false;
  Eigen::Vector2d xy_m{0, 0};
  double contrast = 0.0;  // Smoothed peak over the background.
  std::string why;
};

// Finds the highlight near `guess`: the brightest spot of the mosaic (0.3 m box-smoothed) within
// kSearchHalfM, then the centroid of the brightness above the background over the cells within
// 1.2 m of it that stand out of the background by more than 3 robust sigmas (the shadow and the
// sand around are left out).
Located LocateHighlight(const TileMosaic& m, const geo::LocalFrame& frame,
                        const Eigen::Vector2d& guess_m) {
  Located r;
  const CellBox box = BoxAround(m, frame, guess_m, kSearchHalfM);
  cv::Mat values, alpha;
  m.Render(box, &values, &alpha);
  // The fan must cover the target's surroundings; the window may reach past the fan's edge.
  cv::Mat near = cv::Mat::zeros(alpha.size(), CV_8UC1);
  const Eigen::Vector2d c = (guess_m - CellCentre(m, frame, box.col0, box.row0)) / m.cell_m();
  cv::circle(near, cv::Point(static_cast<int>(c.x()), static_cast<int>(-c.y())),
             static_cast<int>(1.5 / m.cell_m()), cv::Scalar(255), cv::FILLED);
  if (cv::countNonZero(near & ~alpha) > 0) {
    r.why = "the fan does not cover 1.5 m around the target";
    return r;
  }
  cv::Mat v;
  values.convertTo(v, CV_32F);
  std::vector<float> sorted;
  for (int y = 0; y < v.rows; ++y) {
    for (int x = 0; x < v.cols; ++x) {
      if (alpha.at<uint8_t>(y, x)) sorted.push_back(v.at<float>(y, x));
    }
  }
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const float bg = sorted[sorted.size() / 2];
  for (float& x : sorted) x = std::abs(x - bg);
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const float sigma = 1.4826f * sorted[sorted.size() / 2];
  cv::Mat smooth;
  const int k = std::max(1, static_cast<int>(std::lround(0.3 / m.cell_m())));
  cv::blur(v, smooth, cv::Size(k, k));
  double peak = 0;
  cv::Point at;
  cv::minMaxLoc(smooth, nullptr, &peak, nullptr, &at);
  r.contrast = peak / std::max(1.0f, bg);
  const double radius_cells = 1.2 / m.cell_m();
  double sw = 0, sc = 0, sr = 0;
  for (int y = 0; y < v.rows; ++y) {
    for (int x = 0; x < v.cols; ++x) {
      const float e = v.at<float>(y, x) - bg;
      if (!alpha.at<uint8_t>(y, x) || e <= 3 * sigma ||
          std::hypot(x - at.x, y - at.y) > radius_cells)
        continue;
      sw += e, sc += e * x, sr += e * y;
    }
  }
  if (sw <= 0) {
    r.why = "nothing stands out of the background";
    return r;
  }
  r.found = true;
  r.xy_m = CellCentre(m, frame, static_cast<double>(box.col0) + sc / sw,
                      static_cast<double>(box.row0) + sr / sw);
  return r;
}

struct Placement {
  int checked = 0;
  int missing = 0;             // Targets in view not found.
  double worst_error_m = 0.0;  // Over those found.
  uint32_t worst_id = 0;
  std::string table;  // One line per target, for failure messages.
};

// Locates every round target in view in `v`'s mosaic and compares it with the truth.
Placement PlaceTargets(const Scene& s, const config::SubseaConfig& c, const Vehicle& v) {
  const geo::LocalFrame frame = geo::LocalFrame::Create({kOriginLatDeg, kOriginLonDeg}).value();
  Placement p;
  for (const Target& t : RoundTargetsInView(s, c)) {
    const Located l = LocateHighlight(v.mosaic(), frame, t.xy_m);
    const auto [ground_m, bearing_deg] = RangeBearing(s, t.xy_m);
    char line[200];
    if (!l.found) {
      std::snprintf(line, sizeof(line), "target %u (%s) at %.1f m, %.1f deg: not found: %s\n", t.id,
                    t.kind.c_str(), ground_m, bearing_deg, l.why.c_str());
      ++p.missing;
    } else {
      const double error_m = (l.xy_m - t.xy_m).norm();
      std::snprintf(line, sizeof(line),
                    "target %u (%s) at %.1f m, %.1f deg: found at (%.2f, %.2f), truth (%.2f, "
                    "%.2f): %.3f m off, contrast %.1f\n",
                    t.id, t.kind.c_str(), ground_m, bearing_deg, l.xy_m.x(), l.xy_m.y(), t.xy_m.x(),
                    t.xy_m.y(), error_m, l.contrast);
      if (error_m > p.worst_error_m) p.worst_error_m = error_m, p.worst_id = t.id;
    }
    p.table += line;
    ++p.checked;
  }
  return p;
}

// Writes the mosaic with the truth marked (a ring per target) to $FLS_STATIC_SONAR_PNG if set.
void MaybeWritePng(const Scene& s, const Vehicle& v) {
  const char* path = std::getenv("FLS_STATIC_SONAR_PNG");
  if (path == nullptr) return;
  const TileMosaic& m = v.mosaic();
  const geo::LocalFrame frame = geo::LocalFrame::Create({kOriginLatDeg, kOriginLonDeg}).value();
  const CellBox box = m.Bounds();
  cv::Mat values, alpha;
  m.Render(box, &values, &alpha);
  for (const Target& t : s.targets) {
    const geo::UtmCoord u = frame.LocalToUtm(t.xy_m);
    const cv::Point p(static_cast<int>(m.ColOf(u.easting_m) - box.col0),
                      static_cast<int>(m.RowOf(u.northing_m) - box.row0));
    cv::circle(values, p, static_cast<int>(1.5 / m.cell_m()), cv::Scalar(255), 1);
    cv::circle(alpha, p, static_cast<int>(1.5 / m.cell_m()), cv::Scalar(255), 1);
  }
  EXPECT_OK(WriteRasterPng(values, alpha, m.EastingOf(box.col0), m.NorthingOf(box.row0), m.cell_m(),
                           path));
}

TEST(StaticSonarLog, MosaicsTargetsWithinTolerance) {
  const Scene& s = TheScene();
  ASSERT_TRUE(s.error.empty()) << s.error;
  const config::SubseaConfig c = MosaicOf(s.log_path);
  ASSERT_GE(RoundTargetsInView(s, c).size(), 3u) << "the scene must show at least 3 targets";
  const auto v = Mosaic(c, kPings);
  ASSERT_NE(v, nullptr);
  ASSERT_TRUE(v->has_nav());
  MaybeWritePng(s, *v);
  // Tolerance: the renderer lights the near 40 % of each chord of a target's footprint at full
  // strength and the rest at 0.55 of it (still above the sand's 0.35), so the centroid of the
  // return above the sand lies ~0.12 m sonar-side of a 1 m disc's centre. That leaves ~0.18 m of
  // the 0.3 m for the mosaic's geometry (bearing table, ground range, grid) and the locator's
  // noise on the 30-ping mean. (Measured: 0.11 to 0.21 m, each error mostly towards the sonar.)
  const Placement p = PlaceTargets(s, c, *v);
  std::printf("uneven table, ground range: worst %.3f m (target %u)\n%s", p.worst_error_m,
              p.worst_id, p.table.c_str());
  EXPECT_GE(p.checked, 3);
  EXPECT_EQ(p.missing, 0) << p.table;
  EXPECT_LT(p.worst_error_m, kPositionToleranceM) << p.table;
}

TEST(StaticSonarLog, AnEvenBearingTableAssumptionMisplacesTargets) {
  // The same pings read as if the beams were evenly spaced: the oculus table is up to several
  // degrees away from an even one, metres at these ranges; the check above must see it.
  const Scene& s = TheScene();
  ASSERT_TRUE(s.error.empty()) << s.error;
  EXPECT_GT(s.max_even_shift_deg, 3.0);
  const config::SubseaConfig c = MosaicOf(s.even_log_path);
  const auto v = Mosaic(c, kPings);
  ASSERT_NE(v, nullptr);
  const Placement p = PlaceTargets(s, c, *v);
  std::printf("even table: worst %.3f m (target %u)\n%s", p.worst_error_m, p.worst_id,
              p.table.c_str());
  EXPECT_EQ(p.missing, 0) << p.table;
  EXPECT_GT(p.worst_error_m, kPositionToleranceM) << p.table;
}

TEST(StaticSonarLog, SlantRangeAsGroundRangeMisplacesTargets) {
  // The orthographic approximation puts a target at its slant range: sqrt(g^2 + 5^2) - g is
  // 0.6 m at 20 m, more nearer.
  const Scene& s = TheScene();
  ASSERT_TRUE(s.error.empty()) << s.error;
  config::SubseaConfig c = MosaicOf(s.log_path);
  c.mutable_mosaic()->set_projection("orthographic");
  const auto v = Mosaic(c, kPings);
  ASSERT_NE(v, nullptr);
  const Placement p = PlaceTargets(s, c, *v);
  std::printf("orthographic: worst %.3f m (target %u)\n%s", p.worst_error_m, p.worst_id,
              p.table.c_str());
  EXPECT_EQ(p.missing, 0) << p.table;
  EXPECT_GT(p.worst_error_m, kPositionToleranceM) << p.table;
}

// Coefficient of variation (std / mean) of the mosaic over `box`; every cell must be covered.
double SpreadOver(const TileMosaic& m, const CellBox& box) {
  cv::Mat values, alpha;
  m.Render(box, &values, &alpha);
  EXPECT_EQ(cv::countNonZero(alpha), static_cast<int>(alpha.total()));
  cv::Scalar mean, stddev;
  cv::meanStdDev(values, mean, stddev);
  return mean[0] > 0 ? stddev[0] / mean[0] : 0.0;
}

TEST(StaticSonarLog, AveragingPingsCutsTheSpeckleSpreadToUnderHalf) {
  const Scene& s = TheScene();
  ASSERT_TRUE(s.error.empty()) << s.error;
  const config::SubseaConfig c = MosaicOf(s.log_path);
  // A 2 m square of bare flat sand: in view, at mid range where the seabed is well lit, and
  // clear of every object and of the shadows behind them (which run away from the sonar).
  std::optional<Eigen::Vector2d> patch;
  for (double ground_m : {18.0, 22.0, 15.0, 26.0}) {
    for (double bearing_deg = -45; bearing_deg <= 45 && !patch; bearing_deg += 5) {
      const double a = (s.sonar_heading_deg + bearing_deg) * kDegToRad;
      const Eigen::Vector2d xy =
          s.sonar_xy_m + ground_m * Eigen::Vector2d(std::sin(a), std::cos(a));
      const bool clear = std::all_of(s.targets.begin(), s.targets.end(), [&](const Target& t) {
        const auto [g, b] = RangeBearing(s, t.xy_m);
        const bool shadowing = g < ground_m + 3 && std::abs(b - bearing_deg) * kDegToRad * g < 4;
        return (t.xy_m - xy).norm() > 6 && !shadowing;
      });
      if (clear && InView(s, c, xy)) patch = xy;
    }
    if (patch) break;
  }
  ASSERT_TRUE(patch.has_value()) << "no bare patch of seabed in view";

  auto created = Vehicle::Create(c);
  ASSERT_OK(created);
  Vehicle& v = *created.value();
  const geo::LocalFrame frame = geo::LocalFrame::Create({kOriginLatDeg, kOriginLonDeg}).value();
  const CellBox box = BoxAround(v.mosaic(), frame, *patch, 1.0);
  Vehicle::Outbox out;
  ASSERT_TRUE(v.Ping(0, &out));
  const double one_ping = SpreadOver(v.mosaic(), box);
  uint32_t pings = 1;
  while (pings < kPings && v.Ping(pings * 0.1, &out)) ++pings;
  ASSERT_EQ(pings, kPings);
  const double averaged = SpreadOver(v.mosaic(), box);
  std::printf("speckle at (%.1f, %.1f): std/mean %.3f after 1 ping, %.3f after %u: ratio %.3f\n",
              patch->x(), patch->y(), one_ping, averaged, kPings, averaged / one_ping);
  EXPECT_GT(one_ping, 0.2);  // Speckle is there to begin with.
  EXPECT_LT(averaged, kSpeckleReduction * one_ping)
      << "1 ping: " << one_ping << ", " << kPings << " pings: " << averaged;
}

}  // namespace
}  // namespace fls::subsea
