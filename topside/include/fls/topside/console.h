// The operator console's logic without sockets: the map's frame, the state the page shows,
// the map tiles of the global mosaic, and commands from the page checked and turned into
// wire::Commands. ConsoleServer (console_server.h) carries these over HTTP and WebSocket; tests
// call them directly. The page itself and Leaflet are compiled into fls-topside
// (ConsoleAsset), so the console works at sea with no internet.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fls/common/status.h"
#include "fls/proto/wire.pb.h"
#include "fls/topside/global_mosaic.h"
#include "fls/topside/station.h"

namespace fls::topside {

// The map's coordinates: metres east (x) and north (y) of a UTM origin, in the global mosaic's
// UTM zone. The page draws them with Leaflet's CRS.Simple as [y, x]; the zone's grid is
// north-up, so the mosaic's cells are square on the map, and every coordinate the page shows
// or sends goes through ToLatLon / FromLatLon here.
class MapFrame {
 public:
  // A frame in `zone` whose origin is `p` rounded down to a kilometre of the zone's grid.
  static Result<MapFrame> Around(double lat_deg, double lon_deg, int zone, bool north);

  int zone() const { return zone_; }
  bool north() const { return north_; }
  double origin_easting_m() const { return e0_; }
  double origin_northing_m() const { return n0_; }
  // Map x, y of a point; error when it is not a finite latitude and longitude, or too far from
  // the zone (UTM's own limits).
  Result<std::pair<double, double>> FromLatLon(double lat_deg, double lon_deg) const;
  Result<std::pair<double, double>> ToLatLon(double x_m, double y_m) const;
  nlohmann::json Json() const;

 private:
  int zone_ = 0;
  bool north_ = true;
  double e0_ = 0.0, n0_ = 0.0;
};

// The frame for the station's map: in the global mosaic's zone, around the first position
// heard (a partial's or a status's pose); none before anything was heard.
std::optional<MapFrame> MapFrameFor(const Station& station);

// Link figures the station alone does not know (from its LinkClient).
struct ConsoleLinkStatus {
  bool connected = false;
  std::optional<double> bitrate_bps;  // The modem's, from its hello.
  uint64_t backlog_bytes = 0;         // This end's messages not yet confirmed.
  uint64_t pending_messages = 0;
  std::optional<double> rtt_s;  // The ARQ's smoothed round trip.
};

// At most this many track points go to the page (evenly thinned, the newest always kept).
constexpr size_t kConsoleTrackPoints = 2000;

// The console's state message: {"type": "state", "mission_time_s", "map", "mosaic",
// "vehicle", "track", "detections", "detection_count", "link", "commands"} (keys in
// docs/console.md). Positions are map x, y and lat, lon.
nlohmann::json ConsoleState(const Station& station, const std::optional<MapFrame>& frame,
                            const ConsoleLinkStatus& link, double now_s);

// A command from the page: {"kind": "go_back", "x", "y", "radius_m"[, "pattern": "cross" |
// "circle" | "default"]},
// {"kind": "request_detail", "x0", "y0", "x1", "y1"[, "cell_m", "quality"]},
// {"kind": "set_range", "range_m"}, {"kind": "set_tilt", "tilt_deg"}; positions in map
// coordinates, or "lat"/"lon" for go_back. InvalidArgument names the missing or bad field. The
// vehicle checks what only it knows (the sonar's limits, the mosaic it holds) and answers.
Result<wire::Command> CommandFromConsole(const nlohmann::json& request,
                                         const std::optional<MapFrame>& frame);

// One map tile: GET /tiles/{z}/{x}/{y}.png, z in [kMinTileZoom, kMaxTileZoom]; at zoom z a
// tile is 256 pixels of 2^-z metres each; x grows east and y south from the map origin.
constexpr int kTileSize = 256;
constexpr int kMinTileZoom = -6;
constexpr int kMaxTileZoom = 4;
struct TileKey {
  int z = 0;
  int64_t x = 0;
  int64_t y = 0;
};
// The value of `key` in a request target's query string ("/x?vehicle=a&v=3": "a" for
// "vehicle"), taken as it is (no percent-decoding: vehicle names need none); nullopt when
// absent.
std::optional<std::string> QueryParam(std::string_view target, std::string_view key);

// Parses a request target "/tiles/Z/X/Y.png" (a query string is ignored); nullopt otherwise.
std::optional<TileKey> ParseTileTarget(std::string_view target);
// The tile's pixels from the global mosaic: BGRA, alpha 0 where no sonar data fell; bilinear
// when zoomed in, area-averaged when zoomed out. An empty tile when no frame or no mosaic.
cv::Mat RenderTile(const GlobalMosaic& mosaic, const std::optional<MapFrame>& frame, TileKey key);

// A file of the page compiled in: "/" is index.html; nullopt for anything else.
struct ConsoleAsset {
  std::string_view content_type;
  std::span<const unsigned char> bytes;
};
std::optional<ConsoleAsset> FindConsoleAsset(std::string_view path);

}  // namespace fls::topside
