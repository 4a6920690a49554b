// WGS84 geodesy for the project's conventions: UTM (transverse Mercator, Krüger series to
// sixth order after Karney 2011, "Transverse Mercator with an accuracy of a few nanometers",
// J. Geod. 85:475-485) and the mission-local metric frame (x east, y north, metres; headings
// clockwise from north). Mosaics are stored in the UTM zone of the mission origin.
//
// Accuracy: the sixth-order series errs by at most ~5 nm within 35 deg of the central
// meridian (GeographicLib's TransverseMercator documentation); in double precision forward
// and inverse agree to ~1e-12 deg (tested < 1e-9 deg) over the accepted domain. All
// functions are pure and thread-safe.
#pragma once

#include <Eigen/Core>

#include "fls/common/status.h"

namespace fls::geo {

// A WGS84 geodetic position. Latitude in [-90, 90], longitude in [-180, 180], degrees.
struct LatLon {
  double lat_deg = 0;
  double lon_deg = 0;
};

// A UTM grid coordinate. `zone` in [1, 60], central meridian 6 * zone - 183 deg. False
// easting 500 000 m; false northing 0 if `north`, else 10 000 000 m.
struct UtmCoord {
  int zone = 0;
  bool north = true;
  double easting_m = 0;
  double northing_m = 0;
};

// The UTM grid's local distortion at a point.
struct GridProperties {
  // Meridian convergence: the bearing of grid north, clockwise from true north. A direction
  // with true bearing h has grid bearing h - convergence_deg.
  double convergence_deg = 0;
  // Point scale factor: grid distance / distance on the ellipsoid (0.9996 on the central
  // meridian, about 1.0010 at a zone edge on the equator).
  double scale = 1;
};

// The UTM domain: standard zones are defined for latitudes in [-80, 84] deg (UPS beyond).
inline constexpr double kUtmMinLatDeg = -80.0;
inline constexpr double kUtmMaxLatDeg = 84.0;
// How far from a zone's central meridian a forced-zone conversion is accepted: the zone's
// own half-width (3 deg) plus three neighbouring zones (18 deg). At the equator this is
// about 2400 km.
inline constexpr double kMaxLonFromCentralMeridianDeg = 21.0;

// The standard UTM zone for `p`, including the Norway (32V) and Svalbard (31X, 33X, 35X,
// 37X) exceptions. Longitude 180 is zone 1. Error if a coordinate is not finite, the
// longitude is outside [-180, 180], or the latitude is outside [-80, 84].
Result<int> UtmZoneFor(const LatLon& p);

// Central meridian of `zone` in degrees. `zone` must be in [1, 60] (asserted).
double CentralMeridianDeg(int zone);

// `p` in its standard zone (UtmZoneFor) and hemisphere (north iff lat >= 0). Errors as for
// UtmZoneFor.
Result<UtmCoord> LatLonToUtm(const LatLon& p);

// `p` in a forced `zone` and hemisphere (e.g. the mission origin's), which may differ from
// its standard ones: a point south of the equator in a northern grid gets a negative
// northing, and latitudes beyond the UTM domain up to the poles are accepted. Error if a
// coordinate is not finite or out of range, `zone` is outside [1, 60], or `p` is more than
// kMaxLonFromCentralMeridianDeg from the zone's central meridian.
Result<UtmCoord> LatLonToUtmInZone(const LatLon& p, int zone, bool north);

// Convergence and scale of `zone`'s grid at `p`; same contract as LatLonToUtmInZone.
Result<GridProperties> GridPropertiesInZone(const LatLon& p, int zone);

// The inverse of LatLonToUtmInZone; longitude returned in [-180, 180). Error if `u.zone` is
// outside [1, 60], a coordinate is not finite, the easting is more than 2500 km from the
// false easting, or the northing is beyond the pole of its hemisphere's grid.
Result<LatLon> UtmToLatLon(const UtmCoord& u);

// The mission-local frame: x east, y north, metres, equal to UTM grid offsets from the
// origin's UTM coordinate, always in the origin's standard zone and hemisphere.
//
// The axes are grid east and grid north, not true east and north: at a point p the true
// meridian is rotated from +y by GridPropertiesAt(p).convergence_deg (up to a few degrees,
// e.g. about 2.3 deg at 3 deg from the central meridian at 50N), so a heading from true
// north h is h - convergence_deg in this frame. Distances carry the UTM scale (0.9996 to
// ~1.001). The frame is a cheap immutable value; copy it freely.
class LocalFrame {
 public:
  // A frame centred on `origin`. Errors as for LatLonToUtm (the origin must have a zone).
  static Result<LocalFrame> Create(const LatLon& origin);

  const LatLon& origin() const { return origin_; }
  // The origin in its standard zone; all points of this frame use origin_utm().zone.
  const UtmCoord& origin_utm() const { return origin_utm_; }

  // `p` in frame metres. Errors as for LatLonToUtmInZone in the origin's zone.
  Result<Eigen::Vector2d> ToLocal(const LatLon& p) const;
  // The inverse of ToLocal. Errors as for UtmToLatLon.
  Result<LatLon> ToLatLon(const Eigen::Vector2d& xy_m) const;

  // A grid coordinate of the origin's zone and hemisphere to frame metres (pure offset; the
  // caller guarantees the zone and hemisphere).
  Eigen::Vector2d UtmToLocal(double easting_m, double northing_m) const;
  // Frame metres to a grid coordinate in the origin's zone and hemisphere.
  UtmCoord LocalToUtm(const Eigen::Vector2d& xy_m) const;

  // Convergence and scale at `p` in the origin's zone. Errors as for ToLocal.
  Result<GridProperties> GridPropertiesAt(const LatLon& p) const;

 private:
  LocalFrame(const LatLon& origin, const UtmCoord& origin_utm)
      : origin_(origin), origin_utm_(origin_utm) {}

  LatLon origin_;
  UtmCoord origin_utm_;
};

}  // namespace fls::geo
