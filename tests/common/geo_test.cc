#include "fls/common/geo.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

namespace fls::geo {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kDegToRad = std::numbers::pi / 180.0;

// Tolerances.
constexpr double kExact_m = 1e-9;                // Values that are exact by construction.
constexpr double kSeries_m = 1e-6;               // GeographicLib's series values, given to 1 um.
constexpr double kSeriesAngle_deg = 1e-11;       // ... and their convergence, given to 1e-12.
constexpr double kSeriesScale = 1e-11;           // ... and their scale, given to 1e-12.
constexpr double kCentimetreRounding_m = 0.005;  // Source printed to the centimetre.
constexpr double kRoundTrip_deg = 1e-9;          // ~0.1 mm; observed error is ~1e-12 deg.
constexpr double kLocal_m = 1e-6;                // Frame offsets (brief asks for 1 mm).

double Dms(double d, double m, double s) { return d + m / 60.0 + s / 3600.0; }

UtmCoord Utm(const LatLon& p) {
  Result<UtmCoord> u = LatLonToUtm(p);
  EXPECT_TRUE(u.ok()) << u.status().ToString();
  return u.ok() ? *u : UtmCoord{};
}

UtmCoord UtmInZone(const LatLon& p, int zone, bool north) {
  Result<UtmCoord> u = LatLonToUtmInZone(p, zone, north);
  EXPECT_TRUE(u.ok()) << u.status().ToString();
  return u.ok() ? *u : UtmCoord{};
}

LatLon Geo(const UtmCoord& u) {
  Result<LatLon> p = UtmToLatLon(u);
  EXPECT_TRUE(p.ok()) << p.status().ToString();
  return p.ok() ? *p : LatLon{kNaN, kNaN};
}

int Zone(double lat_deg, double lon_deg) {
  Result<int> z = UtmZoneFor({lat_deg, lon_deg});
  EXPECT_TRUE(z.ok()) << z.status().ToString();
  return z.ok() ? *z : -1;
}

// Expects a non-OK status whose message mentions `needle`.
template <typename T>
void ExpectErrorMentioning(const Result<T>& r, const std::string& needle) {
  ASSERT_FALSE(r.ok()) << "expected an error mentioning '" << needle << "'";
  EXPECT_EQ(r.status().code(), Status::Code::kInvalidArgument);
  EXPECT_NE(r.status().message().find(needle), std::string::npos) << r.status().message();
}

// ---------------------------------------------------------------------------------------
// False origin.

TEST(Utm, CentralMeridianOnEquatorIsFalseEasting) {
  const UtmCoord u = Utm({0.0, 9.0});  // Zone 32, central meridian 9E.
  EXPECT_EQ(u.zone, 32);
  EXPECT_TRUE(u.north);
  EXPECT_NEAR(u.easting_m, 500000.0, kExact_m);
  EXPECT_NEAR(u.northing_m, 0.0, kExact_m);

  const UtmCoord s = UtmInZone({0.0, 9.0}, 32, /*north=*/false);
  EXPECT_NEAR(s.easting_m, 500000.0, kExact_m);
  EXPECT_NEAR(s.northing_m, 10000000.0, kExact_m);
}

TEST(Utm, CentralMeridianHasFalseEastingAtAnyLatitude) {
  for (double lat : {-79.5, -45.0, -0.1, 12.5, 60.0, 83.9}) {
    const UtmCoord u = Utm({lat, -75.0});  // Zone 18, central meridian 75W.
    EXPECT_EQ(u.zone, 18);
    EXPECT_EQ(u.north, lat >= 0);
    EXPECT_NEAR(u.easting_m, 500000.0, kExact_m) << "lat " << lat;
  }
}

TEST(Utm, EquatorHasFalseNorthingAtAnyLongitude) {
  for (double lon : {-2.9, -1.0, 0.5, 2.99}) {
    EXPECT_NEAR(UtmInZone({0.0, 3.0 + lon}, 31, true).northing_m, 0.0, kExact_m);
    EXPECT_NEAR(UtmInZone({0.0, 3.0 + lon}, 31, false).northing_m, 10000000.0, kExact_m);
  }
}

// ---------------------------------------------------------------------------------------
// Published reference values.

// GeographicLib's own regression values for its 6th-order series on WGS84 with k0 = 0.9996
// (geographiclib/geographiclib-octave, inst/geographiclib_test.m, function tranmerc0, which
// checks tranmerc_fwd(0, 0, lat, lon) against x*k0, y*k0, gamma, k*k0 to 0.5e-6 m and
// 0.5e-12). Points with lon = 10 and 20 deg from the central meridian at 85N, in a forced
// zone (zone 31, central meridian 3E).
TEST(Utm, MatchesGeographicLibSeriesAtHighLatitude) {
  struct Case {
    double dlon_deg, x_m, y_m, gamma_deg, k;
  };
  for (const Case& c : {Case{10, 96820.412637, 9448171.516284, 9.962710901776, 0.999714504947},
                        Case{20, 190740.935334, 9473242.646190, 19.929896900550, 1.000044424775}}) {
    const LatLon p{85.0, 3.0 + c.dlon_deg};
    const UtmCoord u = UtmInZone(p, 31, true);
    EXPECT_NEAR(u.easting_m - 500000.0, c.x_m, kSeries_m) << "dlon " << c.dlon_deg;
    EXPECT_NEAR(u.northing_m, c.y_m, kSeries_m) << "dlon " << c.dlon_deg;
    Result<GridProperties> g = GridPropertiesInZone(p, 31);
    ASSERT_TRUE(g.ok()) << g.status().ToString();
    EXPECT_NEAR(g->convergence_deg, c.gamma_deg, kSeriesAngle_deg);
    EXPECT_NEAR(g->scale, c.k, kSeriesScale);

    // Mirror images: x is odd in longitude offset, y odd in latitude.
    const UtmCoord w = UtmInZone({-85.0, 3.0 - c.dlon_deg}, 31, true);
    EXPECT_NEAR(w.easting_m - 500000.0, -c.x_m, kSeries_m);
    EXPECT_NEAR(w.northing_m, -c.y_m, kSeries_m);
  }
}

// Same source (tranmerc0): at the pole y = k0 * quarter meridian = 9997964.943021 m, the
// convergence equals the longitude offset and the scale is k0.
TEST(Utm, PoleIsScaledQuarterMeridian) {
  for (double dlon : {10.0, 20.0}) {
    const LatLon pole{90.0, 3.0 + dlon};
    const UtmCoord u = UtmInZone(pole, 31, true);
    EXPECT_NEAR(u.easting_m, 500000.0, kSeries_m);
    EXPECT_NEAR(u.northing_m, 9997964.943021, kSeries_m);
    Result<GridProperties> g = GridPropertiesInZone(pole, 31);
    ASSERT_TRUE(g.ok());
    EXPECT_NEAR(g->convergence_deg, dlon, kSeriesAngle_deg);
    EXPECT_NEAR(g->scale, 0.9996, kSeriesScale);
  }
  const LatLon south_pole = Geo(UtmCoord{31, true, 500000.0, -9997964.943021});
  EXPECT_NEAR(south_pole.lat_deg, -90.0, 1e-6);
}

// GeoConvert(1) man page (GeographicLib), DESCRIPTION: the example point 33.3 44.4 (Baghdad)
// is also given as the UTM input "38n 444140.54 3684706.36", printed to the centimetre.
TEST(Utm, MatchesGeoConvertBaghdadExample) {
  const UtmCoord u = Utm({33.3, 44.4});
  EXPECT_EQ(u.zone, 38);
  EXPECT_TRUE(u.north);
  EXPECT_NEAR(u.easting_m, 444140.54, kCentimetreRounding_m);
  EXPECT_NEAR(u.northing_m, 3684706.36, kCentimetreRounding_m);
}

// GeoConvert(1) man page, EXAMPLES: "38SMB4488 | GeoConvert -d -p 1 => 33d20'03.25"N
// 044d24'13.06"E" with "38SMB4488 | GeoConvert -u => 38N 444500 3688500" (the square's
// centre); and GeographicLib tools/tests.cmake, test GeoConvert1: "GeoConvert -d 38smb"
// (the centre of 100 km square 38SMB, i.e. 38N 450000 3650000) prints 32d59'14.1"N
// 044d27'53.4"E. Tolerances are half the last printed digit.
TEST(Utm, InverseMatchesGeoConvertExamples) {
  const LatLon a = Geo(UtmCoord{38, true, 444500.0, 3688500.0});
  EXPECT_NEAR(a.lat_deg, Dms(33, 20, 3.25), 0.005 / 3600);
  EXPECT_NEAR(a.lon_deg, Dms(44, 24, 13.06), 0.005 / 3600);

  const LatLon b = Geo(UtmCoord{38, true, 450000.0, 3650000.0});
  EXPECT_NEAR(b.lat_deg, Dms(32, 59, 14.1), 0.05 / 3600);
  EXPECT_NEAR(b.lon_deg, Dms(44, 27, 53.4), 0.05 / 3600);
}

// GeoConvert(1) man page, ZONE: 79.9S 6.1E is MGRS 32CMS4324728161 in its standard zone 32
// and 31CEM6066227959 in the neighbouring zone 31 (MGRS truncates to the metre). Decoding
// the 100 km square letters (AA scheme: zone 32 columns J..R, rows offset by F; zone 31
// columns A..H, rows from A) gives 32S 443247 1128161 and 31S 560662 1127959, so the
// coordinates must lie in [value, value + 1 m).
TEST(Utm, SouthernHemisphereMatchesGeoConvertMgrsExample) {
  const LatLon p{-79.9, 6.1};
  const UtmCoord u = Utm(p);
  EXPECT_EQ(u.zone, 32);
  EXPECT_FALSE(u.north);
  EXPECT_EQ(std::floor(u.easting_m), 443247.0) << u.easting_m;
  EXPECT_EQ(std::floor(u.northing_m), 1128161.0) << u.northing_m;

  const UtmCoord v = UtmInZone(p, 31, false);
  EXPECT_EQ(std::floor(v.easting_m), 560662.0) << v.easting_m;
  EXPECT_EQ(std::floor(v.northing_m), 1127959.0) << v.northing_m;
}

// GeoConvert -u -s -p 9 (and -c) output as recorded in clickr/SwiftyGeographicLib,
// Tests/UTMTests/UTMTests.swift (second-hand: a transcript of GeographicLib's tool, not its
// own test data). Checked to the micrometre, since the algorithm is the same.
TEST(Utm, MatchesRecordedGeoConvertFullPrecisionOutput) {
  struct Case {
    LatLon p;
    int zone;
    bool north;
    double e_m, n_m, gamma_deg, k;
  };
  for (const Case& c : {Case{{-31.93980, 115.96650},
                             50,
                             false,
                             402314.322464520,
                             6465770.872261507,
                             0.5467937033262,
                             0.999717683177112},
                        Case{{47.6514, 106.8216},
                             48,
                             true,
                             636793.955125689,
                             5279163.338930206,
                             1.3464793685012,
                             0.999829953765984}}) {
    const UtmCoord u = Utm(c.p);
    EXPECT_EQ(u.zone, c.zone);
    EXPECT_EQ(u.north, c.north);
    EXPECT_NEAR(u.easting_m, c.e_m, kSeries_m);
    EXPECT_NEAR(u.northing_m, c.n_m, kSeries_m);
    Result<GridProperties> g = GridPropertiesInZone(c.p, c.zone);
    ASSERT_TRUE(g.ok());
    EXPECT_NEAR(g->convergence_deg, c.gamma_deg, kSeriesAngle_deg);
    EXPECT_NEAR(g->scale, c.k, kSeriesScale);
  }
  // Same source: "echo 38n 444140.54 3684706.36 | GeoConvert -p 9" prints
  // 33.30000003988349 44.39999994689769.
  const LatLon b = Geo(UtmCoord{38, true, 444140.54, 3684706.36});
  EXPECT_NEAR(b.lat_deg, 33.30000003988349, 1e-11);
  EXPECT_NEAR(b.lon_deg, 44.39999994689769, 1e-11);
}

// ---------------------------------------------------------------------------------------
// Round trips.

TEST(Utm, RoundTripInOwnZoneIsBelowNanodegree) {
  double worst_deg = 0;
  for (double lat = -80.0; lat <= 84.0; lat += 2.0) {
    for (double lon = 0.0; lon <= 6.0; lon += 0.25) {  // Across zone 31 (and 32 at 6E).
      const LatLon p{lat, lon};
      const LatLon q = Geo(Utm(p));
      worst_deg =
          std::max({worst_deg, std::abs(q.lat_deg - p.lat_deg), std::abs(q.lon_deg - p.lon_deg)});
    }
  }
  EXPECT_LT(worst_deg, kRoundTrip_deg);
}

TEST(Utm, RoundTripThreeZonesOutIsBelowNanodegree) {
  double worst_deg = 0;
  for (double lat = -89.0; lat <= 89.0; lat += 4.0) {
    for (double dlon = -21.0; dlon <= 21.0; dlon += 1.5) {
      const LatLon p{lat, -177.0 + dlon};  // Zone 1: also crosses the antimeridian.
      const double lon_in = p.lon_deg < -180.0 ? p.lon_deg + 360.0 : p.lon_deg;
      const LatLon q = Geo(UtmInZone({p.lat_deg, lon_in}, 1, lat >= 0));
      worst_deg = std::max({worst_deg, std::abs(q.lat_deg - p.lat_deg),
                            std::abs(std::remainder(q.lon_deg - lon_in, 360.0))});
    }
  }
  EXPECT_LT(worst_deg, kRoundTrip_deg);
}

// ---------------------------------------------------------------------------------------
// Zones.

TEST(UtmZone, StandardZonesAreSixDegreesFrom180W) {
  EXPECT_EQ(Zone(0, -180.0), 1);
  EXPECT_EQ(Zone(0, -174.01), 1);
  EXPECT_EQ(Zone(0, -174.0), 2);
  EXPECT_EQ(Zone(0, -0.0001), 30);
  EXPECT_EQ(Zone(0, 0.0), 31);
  EXPECT_EQ(Zone(0, 179.99), 60);
  EXPECT_EQ(Zone(0, 180.0), 1);  // 180E is 180W.
  EXPECT_EQ(Zone(-80.0, 6.1), 32);
  EXPECT_EQ(Zone(84.0, -75.0), 18);
  EXPECT_DOUBLE_EQ(CentralMeridianDeg(1), -177.0);
  EXPECT_DOUBLE_EQ(CentralMeridianDeg(31), 3.0);
  EXPECT_DOUBLE_EQ(CentralMeridianDeg(60), 177.0);
}

TEST(UtmZone, NorwayWidensZone32V) {
  EXPECT_EQ(Zone(60.0, 2.99), 31);
  EXPECT_EQ(Zone(60.0, 3.0), 32);
  EXPECT_EQ(Zone(56.0, 5.0), 32);
  EXPECT_EQ(Zone(63.99, 11.99), 32);
  EXPECT_EQ(Zone(55.99, 5.0), 31);  // Band U: standard.
  EXPECT_EQ(Zone(64.0, 5.0), 31);   // Band W: standard.
  EXPECT_EQ(Zone(60.0, 12.0), 33);
}

TEST(UtmZone, SvalbardUsesOddZones31To37) {
  EXPECT_EQ(Zone(78.0, -0.01), 30);
  EXPECT_EQ(Zone(78.0, 0.0), 31);
  EXPECT_EQ(Zone(78.0, 8.99), 31);
  EXPECT_EQ(Zone(78.0, 9.0), 33);
  EXPECT_EQ(Zone(78.0, 20.99), 33);
  EXPECT_EQ(Zone(78.0, 21.0), 35);
  EXPECT_EQ(Zone(72.0, 32.99), 35);
  EXPECT_EQ(Zone(84.0, 33.0), 37);
  EXPECT_EQ(Zone(78.0, 41.99), 37);
  EXPECT_EQ(Zone(78.0, 42.0), 38);
  EXPECT_EQ(Zone(71.99, 8.99), 32);  // Band W: standard.
}

// ---------------------------------------------------------------------------------------
// Errors.

TEST(UtmErrors, LatitudeOutsideUtmDomainIsRejected) {
  ExpectErrorMentioning(UtmZoneFor({89.0, 10.0}), "89");
  ExpectErrorMentioning(LatLonToUtm({89.0, 10.0}), "89");
  ExpectErrorMentioning(LatLonToUtm({84.5, 10.0}), "84.5");
  ExpectErrorMentioning(LatLonToUtm({-80.5, 10.0}), "-80.5");
  ExpectErrorMentioning(LatLonToUtmInZone({90.5, 3.0}, 31, true), "90.5");
}

TEST(UtmErrors, NonFiniteOrOutOfRangeCoordinatesAreRejected) {
  ExpectErrorMentioning(UtmZoneFor({kNaN, 10.0}), "nan");
  ExpectErrorMentioning(LatLonToUtm({10.0, kNaN}), "nan");
  ExpectErrorMentioning(LatLonToUtm({10.0, std::numeric_limits<double>::infinity()}), "inf");
  ExpectErrorMentioning(LatLonToUtm({10.0, 200.0}), "200");
  ExpectErrorMentioning(UtmToLatLon(UtmCoord{31, true, kNaN, 0.0}), "nan");
  ExpectErrorMentioning(UtmToLatLon(UtmCoord{31, true, 5.0e6, 0.0}), "5000000");
  ExpectErrorMentioning(UtmToLatLon(UtmCoord{31, true, 500000.0, 1.1e7}), "11000000");
}

TEST(UtmErrors, InvalidZoneIsRejected) {
  ExpectErrorMentioning(LatLonToUtmInZone({10.0, 3.0}, 0, true), "zone 0");
  ExpectErrorMentioning(LatLonToUtmInZone({10.0, 3.0}, 61, true), "zone 61");
  ExpectErrorMentioning(UtmToLatLon(UtmCoord{0, true, 500000.0, 0.0}), "zone 0");
  ExpectErrorMentioning(UtmToLatLon(UtmCoord{61, true, 500000.0, 0.0}), "zone 61");
  ExpectErrorMentioning(GridPropertiesInZone({10.0, 3.0}, 61), "zone 61");
}

TEST(UtmErrors, ForcedZoneTooFarFromCentralMeridianIsRejected) {
  EXPECT_TRUE(LatLonToUtmInZone({50.0, 24.0}, 31, true).ok());  // 21 deg: accepted.
  ExpectErrorMentioning(LatLonToUtmInZone({50.0, 24.5}, 31, true), "24.5");
  ExpectErrorMentioning(LatLonToUtmInZone({50.0, -170.0}, 31, true), "-170");
}

// ---------------------------------------------------------------------------------------
// Mission-local frame.

LocalFrame MakeFrame(const LatLon& origin) {
  Result<LocalFrame> f = LocalFrame::Create(origin);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return *f;
}

Eigen::Vector2d Local(const LocalFrame& f, const LatLon& p) {
  Result<Eigen::Vector2d> xy = f.ToLocal(p);
  EXPECT_TRUE(xy.ok()) << xy.status().ToString();
  return xy.ok() ? *xy : Eigen::Vector2d(kNaN, kNaN);
}

TEST(LocalFrame, OriginMapsToZero) {
  const LatLon origin{43.1, 5.9};  // Off Toulon, zone 31.
  const LocalFrame f = MakeFrame(origin);
  EXPECT_EQ(f.origin_utm().zone, 31);
  EXPECT_DOUBLE_EQ(f.origin().lat_deg, origin.lat_deg);
  const Eigen::Vector2d xy = Local(f, origin);
  EXPECT_NEAR(xy.x(), 0.0, kExact_m);
  EXPECT_NEAR(xy.y(), 0.0, kExact_m);
  EXPECT_NEAR(f.UtmToLocal(f.origin_utm().easting_m, f.origin_utm().northing_m).norm(), 0.0,
              kExact_m);
}

TEST(LocalFrame, PointThousandMetresGridEastMapsToX1000) {
  const LocalFrame f = MakeFrame({-33.9, 18.4});  // Table Bay, southern hemisphere.
  UtmCoord east = f.origin_utm();
  east.easting_m += 1000.0;
  const Eigen::Vector2d xy = Local(f, Geo(east));
  EXPECT_NEAR(xy.x(), 1000.0, kLocal_m);
  EXPECT_NEAR(xy.y(), 0.0, kLocal_m);

  const UtmCoord back = f.LocalToUtm(Eigen::Vector2d(1000.0, 0.0));
  EXPECT_EQ(back.zone, f.origin_utm().zone);
  EXPECT_EQ(back.north, f.origin_utm().north);
  EXPECT_NEAR(back.easting_m, east.easting_m, kExact_m);
  EXPECT_NEAR(back.northing_m, east.northing_m, kExact_m);
}

TEST(LocalFrame, ToLatLonInvertsToLocal) {
  const LocalFrame f = MakeFrame({59.9, 10.7});  // Oslofjord: zone 32 (Norway exception).
  for (double dx = -50e3; dx <= 50e3; dx += 12.5e3) {
    for (double dy = -50e3; dy <= 50e3; dy += 12.5e3) {
      Result<LatLon> p = f.ToLatLon(Eigen::Vector2d(dx, dy));
      ASSERT_TRUE(p.ok()) << p.status().ToString();
      const Eigen::Vector2d xy = Local(f, *p);
      EXPECT_NEAR(xy.x(), dx, kLocal_m);
      EXPECT_NEAR(xy.y(), dy, kLocal_m);
    }
  }
}

// A frame keeps its origin's zone across a zone boundary; grid distance is the ellipsoidal
// distance times the point scale. Along a parallel over ~700 m the arc length is
// N cos(lat) dlon with N the prime-vertical radius of curvature.
TEST(LocalFrame, PointsAcrossZoneBoundaryStayInOriginZone) {
  const LatLon origin{50.0, 5.995};  // Zone 31, 2.995 deg east of its central meridian.
  const LatLon across{50.0, 6.005};  // Zone 32 by itself.
  const LocalFrame f = MakeFrame(origin);
  ASSERT_EQ(f.origin_utm().zone, 31);
  const Eigen::Vector2d xy = Local(f, across);

  const double a_m = 6378137.0, e2 = (2 - 1 / 298.257223563) / 298.257223563;
  const double s = std::sin(50.0 * kDegToRad);
  const double arc_m =
      a_m / std::sqrt(1 - e2 * s * s) * std::cos(50.0 * kDegToRad) * (0.01 * kDegToRad);
  Result<GridProperties> g = f.GridPropertiesAt({50.0, 6.0});
  ASSERT_TRUE(g.ok());
  EXPECT_NEAR(xy.norm(), arc_m * g->scale, 1e-3);
  EXPECT_GT(xy.x(), 700.0);
}

// True north at p points along grid bearing -convergence in the frame.
TEST(LocalFrame, TrueNorthIsRotatedByGridConvergence) {
  const LocalFrame f = MakeFrame({50.0, 3.5});  // Zone 31.
  const LatLon p{50.2, 5.8};                    // 2.8 deg east of the central meridian.
  const double dlat = 1e-5;
  const Eigen::Vector2d d =
      Local(f, {p.lat_deg + dlat, p.lon_deg}) - Local(f, {p.lat_deg - dlat, p.lon_deg});
  const double grid_bearing_of_true_north_deg = std::atan2(d.x(), d.y()) / kDegToRad;
  Result<GridProperties> g = f.GridPropertiesAt(p);
  ASSERT_TRUE(g.ok());
  EXPECT_GT(g->convergence_deg, 2.0);  // ~ dlon * sin(lat) east of the central meridian.
  EXPECT_NEAR(grid_bearing_of_true_north_deg, -g->convergence_deg, 1e-5);
}

TEST(LocalFrame, OriginOutsideUtmDomainIsRejectedWithContext) {
  Result<LocalFrame> f = LocalFrame::Create({85.0, 0.0});
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.status().message().find("LocalFrame origin"), std::string::npos);
  EXPECT_NE(f.status().message().find("85"), std::string::npos);
}

TEST(LocalFrame, PointTooFarFromOriginZoneIsRejected) {
  const LocalFrame f = MakeFrame({0.0, 3.0});
  ExpectErrorMentioning(f.ToLocal({0.0, 30.0}), "30");
  ExpectErrorMentioning(f.ToLatLon(Eigen::Vector2d(3.0e6, 0.0)), "3500000");
}

}  // namespace
}  // namespace fls::geo
