// Exports of a georeferenced mosaic and its detections for GIS and Google Earth (issue 7,
// item 2): a GeoTIFF with its CRS inside (libgeotiff), a KML GroundOverlay, and GeoJSON of the
// detections and of the vehicle's track. Rasters are north-up on the UTM grid of one zone, WGS84.
#pragma once

#include <array>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "fls/common/geo.h"
#include "fls/common/status.h"
#include "fls/proto/wire.pb.h"

namespace fls {

// Where a north-up raster lies: the top-left corner of its top-left cell, on the grid of a UTM
// zone of WGS84.
struct RasterGeoref {
  double top_left_easting_m = 0.0;
  double top_left_northing_m = 0.0;
  double cell_m = 1.0;
  int utm_zone = 31;
  bool utm_north = true;
};

// EPSG code of WGS84 / UTM zone (326zz north, 327zz south).
int UtmEpsg(int zone, bool north);

// Writes `values` (CV_8UC1) with `alpha` (CV_8UC1, 0 where no data) as a two-sample 8-bit
// GeoTIFF (grey + unassociated alpha, deflate), with the model tie point, pixel scale and the
// EPSG code of the zone (pixel is area), atomically (a temporary file renamed). Errors name
// the path.
Status WriteGeoTiff(const cv::Mat& values, const cv::Mat& alpha, const RasterGeoref& georef,
                    const std::string& path);

// What ReadGeoTiffGeoref found in a GeoTIFF: its size, EPSG code and georeference.
struct GeoTiffInfo {
  int width = 0;
  int height = 0;
  int samples = 0;
  int epsg = 0;
  double top_left_easting_m = 0.0;
  double top_left_northing_m = 0.0;
  double cell_m = 0.0;
};
// Reads back a GeoTIFF's georeference (for checks); Corruption naming the path if it has none.
Result<GeoTiffInfo> ReadGeoTiffGeoref(const std::string& path);

// The latitude/longitude of the raster's four outer corners: lower-left, lower-right,
// upper-right, upper-left (KML's gx:LatLonQuad order).
Result<std::array<geo::LatLon, 4>> RasterCorners(const RasterGeoref& georef, int width, int height);

// A KML document with one GroundOverlay of `image_href` (relative to the KML) on `corners`: an
// exact gx:LatLonQuad, and the LatLonBox around it for viewers without the extension.
std::string KmlGroundOverlay(const std::string& name, const std::string& image_href,
                             const std::array<geo::LatLon, 4>& corners);

// A FeatureCollection of Point features ([lon, lat]) for the detections, with their id, score,
// length_m, width_m, orientation_deg, mean_echo, x_m, y_m as properties.
nlohmann::json DetectionsGeoJson(const std::vector<wire::Detection>& detections);

// A FeatureCollection with the track as one LineString ([lon, lat] points in time order) whose
// properties are vehicle_id, points, start_s, end_s and times_s (each point's mission time).
// Fewer than two poses give a Point (one) or no feature (none).
nlohmann::json TrackGeoJson(uint32_t vehicle_id, const std::vector<wire::Pose>& poses);

}  // namespace fls
