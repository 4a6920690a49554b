// The GIS exports (issue 7, item 2), read back by libtiff/libgeotiff and by GDAL's own tools,
// as a GIS would open them: the CRS, the origin, and the value at a known cell's coordinates.
#include "fls/common/gis_export.h"

#include <gtest/gtest.h>
#include <tiffio.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "fls/testing/test_support.h"

namespace fls {
namespace {

// A 7 x 5 raster with value 10 * row + col, alpha 0 in the last column; its top-left corner at
// (700,000, 4,774,000) in UTM 31N, 0.2 m cells.
struct Sample {
  cv::Mat values = cv::Mat(5, 7, CV_8UC1);
  cv::Mat alpha = cv::Mat(5, 7, CV_8UC1);
  RasterGeoref georef{.top_left_easting_m = 700000.0,
                      .top_left_northing_m = 4774000.0,
                      .cell_m = 0.2,
                      .utm_zone = 31,
                      .utm_north = true};
  Sample() {
    for (int r = 0; r < values.rows; ++r) {
      for (int c = 0; c < values.cols; ++c) {
        values.at<uint8_t>(r, c) = static_cast<uint8_t>(10 * r + c);
        alpha.at<uint8_t>(r, c) = c == values.cols - 1 ? 0 : 255;
      }
    }
  }
};

TEST(GeoTiff, KeepsItsCrsOriginAndEveryCellValue) {
  const std::string dir = test::TempDir("geotiff");
  const Sample s;
  const std::string path = dir + "/m.tif";
  ASSERT_OK(WriteGeoTiff(s.values, s.alpha, s.georef, path));
  auto info = ReadGeoTiffGeoref(path);
  ASSERT_TRUE(info.ok()) << info.status().ToString();
  EXPECT_EQ(info->epsg, 32631);
  EXPECT_EQ(info->width, 7);
  EXPECT_EQ(info->height, 5);
  EXPECT_EQ(info->samples, 2);
  EXPECT_DOUBLE_EQ(info->top_left_easting_m, 700000.0);
  EXPECT_DOUBLE_EQ(info->top_left_northing_m, 4774000.0);
  EXPECT_DOUBLE_EQ(info->cell_m, 0.2);
  // The pixels, through libtiff: (value, alpha) interleaved.
  TIFF* t = TIFFOpen(path.c_str(), "r");
  ASSERT_NE(t, nullptr);
  std::vector<uint8_t> row(static_cast<size_t>(TIFFScanlineSize(t)));
  for (uint32_t r = 0; r < 5; ++r) {
    ASSERT_EQ(TIFFReadScanline(t, row.data(), r, 0), 1);
    for (uint32_t c = 0; c < 7; ++c) {
      EXPECT_EQ(row[2 * c], 10 * r + c) << r << "," << c;
      EXPECT_EQ(row[2 * c + 1], c == 6 ? 0 : 255) << r << "," << c;
    }
  }
  TIFFClose(t);
  // No temporary file is left beside it.
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
}

TEST(GeoTiff, GdalFindsTheCrsTheOriginAndTheValueAtACellsCoordinates) {
  const std::string dir = test::TempDir("geotiff_gdal");
  const Sample s;
  const std::string path = dir + "/m.tif";
  ASSERT_OK(WriteGeoTiff(s.values, s.alpha, s.georef, path));
  std::string out;
  ASSERT_EQ(test::RunCommand("gdalinfo -json " + path, &out), 0)
      << out << "\n(gdalinfo comes with gdal-bin, which scripts/install-deps installs)";
  const auto j = nlohmann::json::parse(out.substr(out.find('{')));
  const auto gt = j.at("geoTransform");
  EXPECT_DOUBLE_EQ(gt[0].get<double>(), 700000.0);
  EXPECT_DOUBLE_EQ(gt[1].get<double>(), 0.2);
  EXPECT_DOUBLE_EQ(gt[3].get<double>(), 4774000.0);
  EXPECT_DOUBLE_EQ(gt[5].get<double>(), -0.2);
  const std::string wkt = j.at("coordinateSystem").at("wkt").get<std::string>();
  EXPECT_NE(wkt.find("UTM zone 31N"), std::string::npos) << wkt;
  EXPECT_NE(wkt.find("32631"), std::string::npos) << wkt;
  EXPECT_EQ(j.at("bands").size(), 2u);
  // Cell (row 3, col 4) spans easting 700,000.8..700,001.0 and northing 4,773,999.2..4,773,999.4:
  // its centre, asked in map coordinates, gives 34 and alpha 255.
  ASSERT_EQ(
      test::RunCommand("gdallocationinfo -valonly -geoloc " + path + " 700000.9 4773999.3", &out),
      0)
      << out;
  std::istringstream values(out);
  int value = -1, alpha = -1;
  values >> value >> alpha;
  EXPECT_EQ(value, 34) << out;
  EXPECT_EQ(alpha, 255) << out;
}

TEST(GeoTiff, RefusesMismatchedRastersAndNamesAnUnwritablePath) {
  const Sample s;
  const cv::Mat small(2, 2, CV_8UC1, cv::Scalar(0));
  EXPECT_EQ(WriteGeoTiff(s.values, small, s.georef, "/tmp/x.tif").code(),
            Status::Code::kInvalidArgument);
  const Status st = WriteGeoTiff(s.values, s.alpha, s.georef, "/nonexistent/dir/m.tif");
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("/nonexistent/dir/m.tif"), std::string::npos) << st.message();
  auto missing = ReadGeoTiffGeoref("/nonexistent/m.tif");
  EXPECT_FALSE(missing.ok());
}

TEST(Kml, TheOverlaysCornersAreTheRastersOuterCorners) {
  const Sample s;
  auto corners = RasterCorners(s.georef, 7, 5);
  ASSERT_TRUE(corners.ok());
  // Back to the grid: lower-left, lower-right, upper-right, upper-left, within a millimetre.
  const double e[4] = {700000.0, 700001.4, 700001.4, 700000.0};
  const double n[4] = {4773999.0, 4773999.0, 4774000.0, 4774000.0};
  for (int i = 0; i < 4; ++i) {
    auto u = geo::LatLonToUtmInZone((*corners)[i], 31, true);
    ASSERT_TRUE(u.ok());
    EXPECT_NEAR(u->easting_m, e[i], 1e-3) << i;
    EXPECT_NEAR(u->northing_m, n[i], 1e-3) << i;
  }
  const std::string kml = KmlGroundOverlay("m", "m.png", *corners);
  EXPECT_NE(kml.find("<GroundOverlay>"), std::string::npos);
  EXPECT_NE(kml.find("<href>m.png</href>"), std::string::npos);
  EXPECT_NE(kml.find("<gx:LatLonQuad><coordinates>"), std::string::npos);
  char first[64];
  std::snprintf(first, sizeof(first), "%.8f,%.8f", (*corners)[0].lon_deg, (*corners)[0].lat_deg);
  EXPECT_NE(kml.find(first), std::string::npos) << kml;
}

TEST(GeoJson, DetectionsArePointsAndTheTrackALineInLonLatOrder) {
  wire::Detection d;
  d.set_id(3);
  d.set_lat_deg(43.1);
  d.set_lon_deg(5.9);
  d.set_score(0.8);
  const auto det = DetectionsGeoJson({d});
  EXPECT_EQ(det["type"], "FeatureCollection");
  ASSERT_EQ(det["features"].size(), 1u);
  EXPECT_EQ(det["features"][0]["geometry"]["type"], "Point");
  EXPECT_DOUBLE_EQ(det["features"][0]["geometry"]["coordinates"][0].get<double>(), 5.9);
  EXPECT_DOUBLE_EQ(det["features"][0]["geometry"]["coordinates"][1].get<double>(), 43.1);
  EXPECT_EQ(det["features"][0]["properties"]["id"], 3);
  std::vector<wire::Pose> poses(3);
  for (int i = 0; i < 3; ++i) {
    poses[static_cast<size_t>(i)].set_lat_deg(43.0 + 0.001 * i);
    poses[static_cast<size_t>(i)].set_lon_deg(5.0);
    poses[static_cast<size_t>(i)].set_timestamp_s(10.0 * i);
  }
  const auto track = TrackGeoJson(1, poses);
  ASSERT_EQ(track["features"].size(), 1u);
  const auto& f = track["features"][0];
  EXPECT_EQ(f["geometry"]["type"], "LineString");
  ASSERT_EQ(f["geometry"]["coordinates"].size(), 3u);
  EXPECT_DOUBLE_EQ(f["geometry"]["coordinates"][2][1].get<double>(), 43.002);
  EXPECT_EQ(f["properties"]["end_s"], 20.0);
  EXPECT_EQ(TrackGeoJson(1, {})["features"].size(), 0u);
  EXPECT_EQ(TrackGeoJson(1, {poses[0]})["features"][0]["geometry"]["type"], "Point");
}

}  // namespace
}  // namespace fls
