#include "fls/common/geo.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <complex>
#include <limits>
#include <numbers>
#include <sstream>
#include <string>

namespace fls::geo {
namespace {

using Complex = std::complex<double>;

// WGS84 and UTM constants.
constexpr double kA_m = 6378137.0;
constexpr double kF = 1.0 / 298.257223563;
constexpr double kE2 = kF * (2.0 - kF);  // First eccentricity squared.
constexpr double kE2m = 1.0 - kE2;
constexpr double kN = kF / (2.0 - kF);  // Third flattening.
constexpr double kK0 = 0.9996;
constexpr double kFalseEasting_m = 500000.0;
constexpr double kFalseNorthingSouth_m = 10000000.0;
constexpr double kMaxEastingOffset_m = 2500000.0;

constexpr double kPi = std::numbers::pi;
constexpr double kDegToRad = kPi / 180.0;
constexpr double kRadToDeg = 180.0 / kPi;

constexpr double kN2 = kN * kN, kN3 = kN2 * kN, kN4 = kN3 * kN, kN5 = kN4 * kN, kN6 = kN5 * kN;

// Rectifying radius over a: A / a (Karney 2011, eq. 14).
constexpr double kB1 = (1.0 + kN2 / 4.0 + kN4 / 64.0 + kN6 / 256.0) / (1.0 + kN);
constexpr double kA1_m = kA_m * kB1;

// Krüger series coefficients (Karney 2011, eqs. 35 and 36), index j = 1..6.
constexpr std::array<double, 7> kAlpha = {
    0.0,
    kN / 2 - 2 * kN2 / 3 + 5 * kN3 / 16 + 41 * kN4 / 180 - 127 * kN5 / 288 + 7891 * kN6 / 37800,
    13 * kN2 / 48 - 3 * kN3 / 5 + 557 * kN4 / 1440 + 281 * kN5 / 630 - 1983433 * kN6 / 1935360,
    61 * kN3 / 240 - 103 * kN4 / 140 + 15061 * kN5 / 26880 + 167603 * kN6 / 181440,
    49561 * kN4 / 161280 - 179 * kN5 / 168 + 6601661 * kN6 / 7257600,
    34729 * kN5 / 80640 - 3418889 * kN6 / 1995840,
    212378941 * kN6 / 319334400,
};
constexpr std::array<double, 7> kBeta = {
    0.0,
    kN / 2 - 2 * kN2 / 3 + 37 * kN3 / 96 - kN4 / 360 - 81 * kN5 / 512 + 96199 * kN6 / 604800,
    kN2 / 48 + kN3 / 15 - 437 * kN4 / 1440 + 46 * kN5 / 105 - 1118711 * kN6 / 3870720,
    17 * kN3 / 480 - 37 * kN4 / 840 - 209 * kN5 / 4480 + 5569 * kN6 / 90720,
    4397 * kN4 / 161280 - 11 * kN5 / 504 - 830251 * kN6 / 7257600,
    4583 * kN5 / 161280 - 108847 * kN6 / 3991680,
    20648693 * kN6 / 638668800,
};

std::string Num(double v) {
  std::ostringstream os;
  os.precision(12);
  os << v;
  return os.str();
}

// `lon_deg - lon0_deg` reduced to [-180, 180).
double LonDiffDeg(double lon0_deg, double lon_deg) {
  double d = std::remainder(lon_deg - lon0_deg, 360.0);  // In [-180, 180].
  return d == 180.0 ? -180.0 : d;
}

// e * atanh(e * x): the ellipsoidal correction to the isometric latitude.
double EAtanhE(double x) {
  const double e = std::sqrt(kE2);
  return e * std::atanh(e * x);
}

// tan(conformal latitude) from tan(geodetic latitude) (Karney 2011, eqs. 7-9).
double TauPrime(double tau) {
  const double tau1 = std::hypot(1.0, tau);
  const double sig = std::sinh(EAtanhE(tau / tau1));
  return std::hypot(1.0, sig) * tau - sig * tau1;
}

// The inverse of TauPrime by Newton's method (Karney 2011, eqs. 19-21); converges in 2-3
// iterations to full double precision.
double TauFromTauPrime(double taup) {
  const double tol = std::sqrt(std::numeric_limits<double>::epsilon()) / 10.0;
  double tau = taup / kE2m;
  const double stol = tol * std::max(1.0, std::abs(taup));
  for (int i = 0; i < 6; ++i) {
    const double taupa = TauPrime(tau);
    const double dtau = (taup - taupa) * (1.0 + kE2m * tau * tau) /
                        (kE2m * std::hypot(1.0, tau) * std::hypot(1.0, taupa));
    tau += dtau;
    if (!(std::abs(dtau) >= stol)) break;
  }
  return tau;
}

// For complex z, returns sum_j c[j] sin(2 j z) and, in *deriv, its derivative
// sum_j 2 j c[j] cos(2 j z), by Clenshaw summation over j = 1..6.
Complex SinSeries(const std::array<double, 7>& c, Complex z, Complex* deriv) {
  const Complex s2 = std::sin(2.0 * z);
  const Complex c2 = std::cos(2.0 * z);
  const Complex two_cos = 2.0 * c2;
  Complex b1 = 0, b2 = 0;  // Clenshaw terms for the sine series.
  Complex d1 = 0, d2 = 0;  // ... and for the derivative's cosine series.
  for (int j = 6; j >= 1; --j) {
    const Complex b0 = c[j] + two_cos * b1 - b2;
    b2 = b1;
    b1 = b0;
    const Complex d0 = 2.0 * j * c[j] + two_cos * d1 - d2;
    d2 = d1;
    d1 = d0;
  }
  *deriv = c2 * d1 - d2;
  return s2 * b1;
}

struct TmForward {
  double x_m;  // Scaled by k0, relative to the central meridian.
  double y_m;  // Scaled by k0, from the equator.
  double convergence_deg;
  double scale;
};

// Transverse Mercator with scale k0 for latitude `lat_deg` in [-90, 90] and longitude
// offset `dlon_deg` in [-90, 90] from the central meridian.
TmForward TransverseMercatorForward(double lat_deg, double dlon_deg) {
  // x is odd in the longitude offset, y odd in latitude; solve for the first quadrant.
  const double lat_sign = std::signbit(lat_deg) ? -1.0 : 1.0;
  const double lon_sign = std::signbit(dlon_deg) ? -1.0 : 1.0;
  const double lat = std::abs(lat_deg) * kDegToRad;
  const double lam = std::abs(dlon_deg) * kDegToRad;
  const double cos_lam = std::cos(lam), sin_lam = std::sin(lam);

  // Gauss-Schreiber (conformal sphere) coordinates xi', eta' and their convergence, scale.
  double xip, etap, gamma, k;
  if (std::abs(lat_deg) < 90.0) {
    const double tau = std::tan(lat);
    const double taup = TauPrime(tau);
    xip = std::atan2(taup, cos_lam);
    etap = std::asinh(sin_lam / std::hypot(taup, cos_lam));
    gamma = std::atan2(sin_lam * taup, cos_lam * std::hypot(1.0, taup));
    k = std::sqrt(kE2m + kE2 * std::cos(lat) * std::cos(lat)) * std::hypot(1.0, tau) /
        std::hypot(taup, cos_lam);
  } else {
    xip = kPi / 2;
    etap = 0;
    gamma = lam;
    k = std::sqrt(kE2m) * std::exp(EAtanhE(1.0));
  }

  // Krüger series: zeta = zeta' + sum alpha_j sin(2 j zeta').
  Complex dzeta;  // d zeta / d zeta'.
  const Complex zetap(xip, etap);
  const Complex zeta = zetap + SinSeries(kAlpha, zetap, &dzeta);
  dzeta += 1.0;
  gamma -= std::arg(dzeta);
  k *= kB1 * std::abs(dzeta);

  return TmForward{.x_m = kA1_m * kK0 * zeta.imag() * lon_sign,
                   .y_m = kA1_m * kK0 * zeta.real() * lat_sign,
                   .convergence_deg = gamma * kRadToDeg * lat_sign * lon_sign,
                   .scale = kK0 * k};
}

// The inverse of TransverseMercatorForward for |y_m| up to the pole: returns latitude and
// longitude offset in degrees.
LatLon TransverseMercatorReverse(double x_m, double y_m) {
  const double y_sign = std::signbit(y_m) ? -1.0 : 1.0;
  const double x_sign = std::signbit(x_m) ? -1.0 : 1.0;
  const Complex zeta(std::abs(y_m) / (kA1_m * kK0), std::abs(x_m) / (kA1_m * kK0));

  // zeta' = zeta - sum beta_j sin(2 j zeta).
  Complex unused;
  const Complex zetap = zeta - SinSeries(kBeta, zeta, &unused);
  const double xip = zetap.real(), etap = zetap.imag();

  const double s = std::sinh(etap);
  const double c = std::max(0.0, std::cos(xip));
  const double r = std::hypot(s, c);
  double lat_deg, lon_deg;
  if (r != 0) {
    lon_deg = std::atan2(s, c) * kRadToDeg;
    const double tau = TauFromTauPrime(std::sin(xip) / r);
    lat_deg = std::atan(tau) * kRadToDeg;
  } else {
    lat_deg = 90.0;
    lon_deg = 0.0;
  }
  return LatLon{.lat_deg = lat_deg * y_sign, .lon_deg = lon_deg * x_sign};
}

Status CheckLatLon(const LatLon& p) {
  if (!std::isfinite(p.lat_deg) || !std::isfinite(p.lon_deg) || std::abs(p.lat_deg) > 90.0 ||
      std::abs(p.lon_deg) > 180.0) {
    return Status::InvalidArgument("position (lat " + Num(p.lat_deg) + " deg, lon " +
                                   Num(p.lon_deg) +
                                   " deg) is not a finite latitude in [-90, 90] and longitude "
                                   "in [-180, 180]");
  }
  return Status::Ok();
}

Status CheckZone(int zone) {
  if (zone < 1 || zone > 60) {
    return Status::InvalidArgument("UTM zone " + std::to_string(zone) + " is outside [1, 60]");
  }
  return Status::Ok();
}

// Validates a forced-zone conversion and returns the longitude offset from the central
// meridian in *dlon_deg.
Status CheckInZone(const LatLon& p, int zone, double* dlon_deg) {
  if (Status s = CheckLatLon(p); !s.ok()) return s;
  if (Status s = CheckZone(zone); !s.ok()) return s;
  *dlon_deg = LonDiffDeg(CentralMeridianDeg(zone), p.lon_deg);
  if (std::abs(*dlon_deg) > kMaxLonFromCentralMeridianDeg) {
    return Status::InvalidArgument(
        "longitude " + Num(p.lon_deg) + " deg is " + Num(std::abs(*dlon_deg)) +
        " deg from the central meridian of UTM zone " + std::to_string(zone) + " (limit " +
        Num(kMaxLonFromCentralMeridianDeg) + " deg); use a frame whose origin is nearer");
  }
  return Status::Ok();
}

}  // namespace

double CentralMeridianDeg(int zone) {
  assert(zone >= 1 && zone <= 60);
  return 6.0 * zone - 183.0;
}

Result<int> UtmZoneFor(const LatLon& p) {
  if (Status s = CheckLatLon(p); !s.ok()) return s;
  if (p.lat_deg < kUtmMinLatDeg || p.lat_deg > kUtmMaxLatDeg) {
    return Status::InvalidArgument("latitude " + Num(p.lat_deg) +
                                   " deg is outside the UTM domain [-80, 84] deg (polar "
                                   "regions use UPS, which is not supported)");
  }
  // Longitude in [-180, 180) so that 180 falls in zone 1.
  const double lon = p.lon_deg >= 180.0 ? p.lon_deg - 360.0 : p.lon_deg;
  const int ilon = static_cast<int>(std::floor(lon));  // In [-180, 179].
  int zone = (ilon + 186) / 6;
  const double lat = p.lat_deg;
  if (lat >= 56.0 && lat < 64.0 && ilon >= 3 && ilon < 12) {
    zone = 32;  // Norway: 32V is widened west to 3E.
  } else if (lat >= 72.0 && ilon >= 0 && ilon < 42) {
    zone = 2 * ((ilon + 183) / 12) + 1;  // Svalbard: 31X, 33X, 35X, 37X.
  }
  return zone;
}

Result<UtmCoord> LatLonToUtm(const LatLon& p) {
  Result<int> zone = UtmZoneFor(p);
  if (!zone.ok()) return zone.status();
  return LatLonToUtmInZone(p, *zone, p.lat_deg >= 0.0);
}

Result<UtmCoord> LatLonToUtmInZone(const LatLon& p, int zone, bool north) {
  double dlon_deg = 0;
  if (Status s = CheckInZone(p, zone, &dlon_deg); !s.ok()) return s;
  const TmForward tm = TransverseMercatorForward(p.lat_deg, dlon_deg);
  return UtmCoord{.zone = zone,
                  .north = north,
                  .easting_m = kFalseEasting_m + tm.x_m,
                  .northing_m = (north ? 0.0 : kFalseNorthingSouth_m) + tm.y_m};
}

Result<GridProperties> GridPropertiesInZone(const LatLon& p, int zone) {
  double dlon_deg = 0;
  if (Status s = CheckInZone(p, zone, &dlon_deg); !s.ok()) return s;
  const TmForward tm = TransverseMercatorForward(p.lat_deg, dlon_deg);
  return GridProperties{.convergence_deg = tm.convergence_deg, .scale = tm.scale};
}

Result<LatLon> UtmToLatLon(const UtmCoord& u) {
  if (Status s = CheckZone(u.zone); !s.ok()) return s;
  const double x_m = u.easting_m - kFalseEasting_m;
  const double y_m = u.northing_m - (u.north ? 0.0 : kFalseNorthingSouth_m);
  const double pole_m = kK0 * kA1_m * kPi / 2;
  if (!std::isfinite(x_m) || !std::isfinite(y_m) || std::abs(x_m) > kMaxEastingOffset_m ||
      std::abs(y_m) > pole_m) {
    return Status::InvalidArgument(
        "UTM coordinate (zone " + std::to_string(u.zone) + (u.north ? "N" : "S") + ", easting " +
        Num(u.easting_m) + " m, northing " + Num(u.northing_m) + " m) is not finite, more than " +
        Num(kMaxEastingOffset_m) + " m from the false easting, or beyond the pole");
  }
  const LatLon offset = TransverseMercatorReverse(x_m, y_m);
  return LatLon{.lat_deg = offset.lat_deg,
                .lon_deg = LonDiffDeg(0.0, CentralMeridianDeg(u.zone) + offset.lon_deg)};
}

Result<LocalFrame> LocalFrame::Create(const LatLon& origin) {
  Result<UtmCoord> utm = LatLonToUtm(origin);
  if (!utm.ok()) return utm.status().WithContext("LocalFrame origin");
  return LocalFrame(origin, *utm);
}

Result<Eigen::Vector2d> LocalFrame::ToLocal(const LatLon& p) const {
  Result<UtmCoord> utm = LatLonToUtmInZone(p, origin_utm_.zone, origin_utm_.north);
  if (!utm.ok()) return utm.status();
  return UtmToLocal(utm->easting_m, utm->northing_m);
}

Result<LatLon> LocalFrame::ToLatLon(const Eigen::Vector2d& xy_m) const {
  return UtmToLatLon(LocalToUtm(xy_m));
}

Eigen::Vector2d LocalFrame::UtmToLocal(double easting_m, double northing_m) const {
  return Eigen::Vector2d(easting_m - origin_utm_.easting_m, northing_m - origin_utm_.northing_m);
}

UtmCoord LocalFrame::LocalToUtm(const Eigen::Vector2d& xy_m) const {
  return UtmCoord{.zone = origin_utm_.zone,
                  .north = origin_utm_.north,
                  .easting_m = origin_utm_.easting_m + xy_m.x(),
                  .northing_m = origin_utm_.northing_m + xy_m.y()};
}

Result<GridProperties> LocalFrame::GridPropertiesAt(const LatLon& p) const {
  return GridPropertiesInZone(p, origin_utm_.zone);
}

}  // namespace fls::geo
