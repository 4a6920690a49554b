#include "fls/common/gis_export.h"

#include <geotiff.h>
#include <geotiffio.h>
#include <geovalues.h>
#include <tiffio.h>
#include <xtiffio.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <system_error>

namespace fls {
namespace {

// libtiff reports through global handlers; keep its last message for our error.
thread_local std::string tiff_error;

void TiffErrorHandler(const char* module, const char* fmt, va_list ap) {
  char buf[512];
  std::vsnprintf(buf, sizeof(buf), fmt, ap);
  tiff_error = std::string(module ? module : "libtiff") + ": " + buf;
}

struct TiffCloser {
  void operator()(TIFF* t) const { XTIFFClose(t); }
};
using TiffPtr = std::unique_ptr<TIFF, TiffCloser>;

struct GtifFreer {
  void operator()(GTIF* g) const { GTIFFree(g); }
};

std::string Fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

}  // namespace

int UtmEpsg(int zone, bool north) { return (north ? 32600 : 32700) + zone; }

Status WriteGeoTiff(const cv::Mat& values, const cv::Mat& alpha, const RasterGeoref& g,
                    const std::string& path) {
  if (values.empty() || values.type() != CV_8UC1 || alpha.size() != values.size() ||
      alpha.type() != CV_8UC1) {
    return Status::InvalidArgument(path + ": a GeoTIFF needs 8-bit values and alpha of one size");
  }
  if (g.utm_zone < 1 || g.utm_zone > 60 || !(g.cell_m > 0)) {
    return Status::InvalidArgument(path + ": bad georeference (zone " + std::to_string(g.utm_zone) +
                                   ", cell " + std::to_string(g.cell_m) + " m)");
  }
  TIFFSetErrorHandler(TiffErrorHandler);
  TIFFSetWarningHandler(nullptr);
  tiff_error.clear();
  const std::string tmp = path + ".tmp";
  {
    TiffPtr tif(XTIFFOpen(tmp.c_str(), "w"));
    if (!tif) return Status::IoError(path + ": cannot create (" + tiff_error + ")");
    TIFF* t = tif.get();
    const uint16_t extra[] = {EXTRASAMPLE_UNASSALPHA};
    TIFFSetField(t, TIFFTAG_IMAGEWIDTH, static_cast<uint32_t>(values.cols));
    TIFFSetField(t, TIFFTAG_IMAGELENGTH, static_cast<uint32_t>(values.rows));
    TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, 8);
    TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, 2);
    TIFFSetField(t, TIFFTAG_EXTRASAMPLES, 1, extra);
    TIFFSetField(t, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
    TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
    TIFFSetField(t, TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_UINT);
    TIFFSetField(t, TIFFTAG_COMPRESSION, COMPRESSION_ADOBE_DEFLATE);
    TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, TIFFDefaultStripSize(t, 0));
    TIFFSetField(t, TIFFTAG_SOFTWARE, "fls-topside");
    const double scale[3] = {g.cell_m, g.cell_m, 0.0};
    TIFFSetField(t, TIFFTAG_GEOPIXELSCALE, 3, scale);
    // Pixel is area: raster (0, 0) is the outer top-left corner of the top-left cell.
    const double tie[6] = {0.0, 0.0, 0.0, g.top_left_easting_m, g.top_left_northing_m, 0.0};
    TIFFSetField(t, TIFFTAG_GEOTIEPOINTS, 6, tie);
    std::unique_ptr<GTIF, GtifFreer> gtif(GTIFNew(t));
    if (!gtif) return Status::IoError(path + ": cannot write GeoTIFF keys");
    const std::string citation =
        "WGS 84 / UTM zone " + std::to_string(g.utm_zone) + (g.utm_north ? "N" : "S");
    GTIFKeySet(gtif.get(), GTModelTypeGeoKey, TYPE_SHORT, 1, ModelTypeProjected);
    GTIFKeySet(gtif.get(), GTRasterTypeGeoKey, TYPE_SHORT, 1, RasterPixelIsArea);
    GTIFKeySet(gtif.get(), GTCitationGeoKey, TYPE_ASCII, 0, citation.c_str());
    GTIFKeySet(gtif.get(), ProjectedCSTypeGeoKey, TYPE_SHORT, 1, UtmEpsg(g.utm_zone, g.utm_north));
    GTIFKeySet(gtif.get(), ProjLinearUnitsGeoKey, TYPE_SHORT, 1, Linear_Meter);
    GTIFWriteKeys(gtif.get());
    std::vector<uint8_t> row(static_cast<size_t>(values.cols) * 2);
    for (int r = 0; r < values.rows; ++r) {
      const uint8_t* v = values.ptr<uint8_t>(r);
      const uint8_t* a = alpha.ptr<uint8_t>(r);
      for (int c = 0; c < values.cols; ++c) {
        row[2 * static_cast<size_t>(c)] = v[c];
        row[2 * static_cast<size_t>(c) + 1] = a[c];
      }
      if (TIFFWriteScanline(t, row.data(), static_cast<uint32_t>(r), 0) < 0) {
        std::error_code ec;
        std::filesystem::remove(tmp, ec);
        return Status::IoError(path + ": writing row " + std::to_string(r) + " failed (" +
                               tiff_error + ")");
      }
    }
  }
  if (!tiff_error.empty()) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    return Status::IoError(path + ": " + tiff_error);
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return Status::IoError(path + ": cannot rename from " + tmp + ": " + ec.message());
  return Status::Ok();
}

Result<GeoTiffInfo> ReadGeoTiffGeoref(const std::string& path) {
  TIFFSetErrorHandler(TiffErrorHandler);
  TIFFSetWarningHandler(nullptr);
  tiff_error.clear();
  TiffPtr tif(XTIFFOpen(path.c_str(), "r"));
  if (!tif) return Status::IoError(path + ": cannot open as TIFF (" + tiff_error + ")");
  GeoTiffInfo info;
  uint32_t w = 0, h = 0;
  uint16_t spp = 0;
  TIFFGetField(tif.get(), TIFFTAG_IMAGEWIDTH, &w);
  TIFFGetField(tif.get(), TIFFTAG_IMAGELENGTH, &h);
  TIFFGetFieldDefaulted(tif.get(), TIFFTAG_SAMPLESPERPIXEL, &spp);
  info.width = static_cast<int>(w);
  info.height = static_cast<int>(h);
  info.samples = spp;
  uint16_t n = 0;
  double* scale = nullptr;
  double* tie = nullptr;
  if (!TIFFGetField(tif.get(), TIFFTAG_GEOPIXELSCALE, &n, &scale) || n < 2) {
    return Status::Corruption(path + ": no ModelPixelScale tag");
  }
  info.cell_m = scale[0];
  if (!TIFFGetField(tif.get(), TIFFTAG_GEOTIEPOINTS, &n, &tie) || n < 6) {
    return Status::Corruption(path + ": no ModelTiepoint tag");
  }
  info.top_left_easting_m = tie[3] - tie[0] * info.cell_m;
  info.top_left_northing_m = tie[4] + tie[1] * info.cell_m;
  std::unique_ptr<GTIF, GtifFreer> gtif(GTIFNew(tif.get()));
  if (!gtif) return Status::Corruption(path + ": no GeoTIFF keys");
  unsigned short epsg = 0;
  if (GTIFKeyGet(gtif.get(), ProjectedCSTypeGeoKey, &epsg, 0, 1) != 1) {
    return Status::Corruption(path + ": no ProjectedCSTypeGeoKey");
  }
  info.epsg = epsg;
  return info;
}

Result<std::array<geo::LatLon, 4>> RasterCorners(const RasterGeoref& g, int width, int height) {
  const double e0 = g.top_left_easting_m, n0 = g.top_left_northing_m;
  const double e1 = e0 + width * g.cell_m, n1 = n0 - height * g.cell_m;
  const std::array<std::pair<double, double>, 4> en = {std::pair{e0, n1}, std::pair{e1, n1},
                                                       std::pair{e1, n0}, std::pair{e0, n0}};
  std::array<geo::LatLon, 4> out;
  for (size_t i = 0; i < 4; ++i) {
    auto ll = geo::UtmToLatLon(geo::UtmCoord{.zone = g.utm_zone,
                                             .north = g.utm_north,
                                             .easting_m = en[i].first,
                                             .northing_m = en[i].second});
    if (!ll.ok()) return ll.status();
    out[i] = *ll;
  }
  return out;
}

std::string KmlGroundOverlay(const std::string& name, const std::string& image_href,
                             const std::array<geo::LatLon, 4>& c) {
  double north = -90, south = 90, east = -180, west = 180;
  for (const geo::LatLon& p : c) {
    north = std::max(north, p.lat_deg);
    south = std::min(south, p.lat_deg);
    east = std::max(east, p.lon_deg);
    west = std::min(west, p.lon_deg);
  }
  std::ostringstream k;
  k << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
    << "<kml xmlns=\"http://www.opengis.net/kml/2.2\" "
       "xmlns:gx=\"http://www.google.com/kml/ext/2.2\">\n"
    << "  <Document>\n"
    << "    <name>" << name << "</name>\n"
    << "    <GroundOverlay>\n"
    << "      <name>" << name << "</name>\n"
    << "      <Icon><href>" << image_href << "</href></Icon>\n"
    << "      <LatLonBox><north>" << Fixed(north, 8) << "</north><south>" << Fixed(south, 8)
    << "</south><east>" << Fixed(east, 8) << "</east><west>" << Fixed(west, 8)
    << "</west></LatLonBox>\n"
    << "      <gx:LatLonQuad><coordinates>";
  for (size_t i = 0; i < 4; ++i) {
    k << (i ? " " : "") << Fixed(c[i].lon_deg, 8) << "," << Fixed(c[i].lat_deg, 8);
  }
  k << "</coordinates></gx:LatLonQuad>\n"
    << "    </GroundOverlay>\n"
    << "  </Document>\n"
    << "</kml>\n";
  return k.str();
}

nlohmann::json DetectionsGeoJson(const std::vector<wire::Detection>& detections) {
  nlohmann::json features = nlohmann::json::array();
  for (const wire::Detection& d : detections) {
    features.push_back(
        {{"type", "Feature"},
         {"geometry", {{"type", "Point"}, {"coordinates", {d.lon_deg(), d.lat_deg()}}}},
         {"properties",
          {{"id", d.id()},
           {"score", d.score()},
           {"length_m", d.length_m()},
           {"width_m", d.width_m()},
           {"orientation_deg", d.orientation_deg()},
           {"mean_echo", d.mean_echo()},
           {"x_m", d.x_m()},
           {"y_m", d.y_m()}}}});
  }
  return {{"type", "FeatureCollection"}, {"features", std::move(features)}};
}

nlohmann::json TrackGeoJson(uint32_t vehicle_id, const std::vector<wire::Pose>& poses) {
  nlohmann::json features = nlohmann::json::array();
  if (!poses.empty()) {
    nlohmann::json coords = nlohmann::json::array();
    nlohmann::json times = nlohmann::json::array();
    for (const wire::Pose& p : poses) {
      coords.push_back({p.lon_deg(), p.lat_deg()});
      times.push_back(p.timestamp_s());
    }
    nlohmann::json geometry = poses.size() == 1
                                  ? nlohmann::json{{"type", "Point"}, {"coordinates", coords[0]}}
                                  : nlohmann::json{{"type", "LineString"}, {"coordinates", coords}};
    features.push_back({{"type", "Feature"},
                        {"geometry", std::move(geometry)},
                        {"properties",
                         {{"vehicle_id", vehicle_id},
                          {"points", poses.size()},
                          {"start_s", poses.front().timestamp_s()},
                          {"end_s", poses.back().timestamp_s()},
                          {"times_s", std::move(times)}}}});
  }
  return {{"type", "FeatureCollection"}, {"features", std::move(features)}};
}

}  // namespace fls
