#include "fls/topside/console.h"

#include <charconv>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "console_assets.h"
#include "fls/common/geo.h"

namespace fls::topside {
namespace {

using nlohmann::json;

std::string KindOf(const wire::Command& c) {
  const auto* field = c.GetDescriptor()->FindFieldByNumber(c.action_case());
  return field ? field->name() : "none";
}

std::string MissionStateName(wire::MissionState s) {
  switch (s) {
    case wire::MISSION_STARTING:
      return "starting";
    case wire::MISSION_SURVEYING:
      return "surveying";
    case wire::MISSION_GOING_BACK:
      return "going_back";
    case wire::MISSION_COMPLETE:
      return "complete";
    default:
      return "unknown";
  }
}

// A short description of a command for the page's list.
std::string Summary(const wire::Command& c) {
  char buf[160];
  switch (c.action_case()) {
    case wire::Command::kGoBack: {
      const auto& g = c.go_back();
      const char* pattern = g.pattern() == wire::GoBack::CIRCLE  ? " circle"
                            : g.pattern() == wire::GoBack::CROSS ? " cross"
                                                                 : "";
      if (g.has_target_id()) {
        std::snprintf(buf, sizeof buf, "target %u,%s %g m", g.target_id(), pattern, g.radius_m());
      } else {
        std::snprintf(buf, sizeof buf, "%.6f, %.6f,%s %g m", g.lat_deg(), g.lon_deg(), pattern,
                      g.radius_m());
      }
      return buf;
    }
    case wire::Command::kSetRange:
      std::snprintf(buf, sizeof buf, "%g m", c.set_range().range_m());
      return buf;
    case wire::Command::kSetTilt:
      std::snprintf(buf, sizeof buf, "%g deg", c.set_tilt().tilt_deg());
      return buf;
    case wire::Command::kRequestDetail: {
      const auto& b = c.request_detail().box();
      std::snprintf(buf, sizeof buf, "%.6f..%.6f N, %.6f..%.6f E", b.min_lat_deg(), b.max_lat_deg(),
                    b.min_lon_deg(), b.max_lon_deg());
      return buf;
    }
    default:
      return "";
  }
}

// A finite number at `key`, or InvalidArgument naming it.
Result<double> Number(const json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end()) return Status::InvalidArgument(std::string("missing \"") + key + "\"");
  if (!it->is_number())
    return Status::InvalidArgument(std::string("\"") + key + "\" must be a number");
  const double v = it->get<double>();
  if (!std::isfinite(v))
    return Status::InvalidArgument(std::string("\"") + key + "\" must be finite");
  return v;
}

Result<std::pair<double, double>> LatLonOf(const json& j, const std::optional<MapFrame>& frame,
                                           const char* x_key, const char* y_key) {
  if (j.contains("lat") || j.contains("lon")) {
    auto lat = Number(j, "lat");
    if (!lat.ok()) return lat.status();
    auto lon = Number(j, "lon");
    if (!lon.ok()) return lon.status();
    if (std::abs(*lat) > 90 || std::abs(*lon) > 180) {
      return Status::InvalidArgument("lat/lon out of range");
    }
    return std::pair{*lat, *lon};
  }
  auto x = Number(j, x_key);
  if (!x.ok()) return x.status();
  auto y = Number(j, y_key);
  if (!y.ok()) return y.status();
  if (!frame) return Status::Unavailable("no map yet: the vehicle has not been heard");
  return frame->ToLatLon(*x, *y);
}

}  // namespace

Result<MapFrame> MapFrame::Around(double lat_deg, double lon_deg, int zone, bool north) {
  auto u = geo::LatLonToUtmInZone({lat_deg, lon_deg}, zone, north);
  if (!u.ok()) return u.status();
  MapFrame f;
  f.zone_ = zone;
  f.north_ = north;
  f.e0_ = std::floor(u->easting_m / 1000.0) * 1000.0;
  f.n0_ = std::floor(u->northing_m / 1000.0) * 1000.0;
  return f;
}

Result<std::pair<double, double>> MapFrame::FromLatLon(double lat_deg, double lon_deg) const {
  auto u = geo::LatLonToUtmInZone({lat_deg, lon_deg}, zone_, north_);
  if (!u.ok()) return u.status();
  return std::pair{u->easting_m - e0_, u->northing_m - n0_};
}

Result<std::pair<double, double>> MapFrame::ToLatLon(double x_m, double y_m) const {
  if (!std::isfinite(x_m) || !std::isfinite(y_m)) {
    return Status::InvalidArgument("map position is not finite");
  }
  auto ll = geo::UtmToLatLon({zone_, north_, e0_ + x_m, n0_ + y_m});
  if (!ll.ok()) return ll.status();
  return std::pair{ll->lat_deg, ll->lon_deg};
}

json MapFrame::Json() const {
  return {{"utm_zone", zone_},
          {"utm_north", north_},
          {"epsg", (north_ ? 32600 : 32700) + zone_},
          {"origin_easting_m", e0_},
          {"origin_northing_m", n0_}};
}

std::optional<MapFrame> MapFrameFor(const Station& station) {
  const auto& first = station.first_pose();
  if (!first) return std::nullopt;
  int zone = 0;
  bool north = first->lat_deg() >= 0;
  if (const auto z = station.mosaic().zone()) {
    zone = z->utm_zone;
    north = z->utm_north;
  } else if (auto standard = geo::UtmZoneFor({first->lat_deg(), first->lon_deg()}); standard.ok()) {
    zone = *standard;
  } else {
    return std::nullopt;
  }
  auto f = MapFrame::Around(first->lat_deg(), first->lon_deg(), zone, north);
  if (!f.ok()) return std::nullopt;
  return *f;
}

json ConsoleState(const Station& station, const std::optional<MapFrame>& frame,
                  const ConsoleLinkStatus& link, double now_s) {
  json j = {{"type", "state"}, {"mission_time_s", now_s}};
  j["map"] = frame ? frame->Json() : json(nullptr);
  auto xy = [&](double lat, double lon) -> json {
    if (!frame) return nullptr;
    auto p = frame->FromLatLon(lat, lon);
    if (!p.ok()) return nullptr;
    return json::array({p->first, p->second});
  };

  const GlobalMosaic& m = station.mosaic();
  j["mosaic"] = nullptr;
  if (!m.empty() && frame && m.zone() && m.zone()->utm_zone == frame->zone()) {
    const TileMosaic& t = *m.mosaic();
    const CellBox b = m.Bounds();
    j["mosaic"] = {{"version", m.version()},
                   {"partials", m.partials()},
                   {"detail_mosaics", station.counters().detail_mosaics_received},
                   {"cell_m", t.cell_m()},
                   {"width_cells", b.width()},
                   {"height_cells", b.height()},
                   {"bounds",
                    {{"x0", t.EastingOf(b.col0) - frame->origin_easting_m()},
                     {"x1", t.EastingOf(b.col1) - frame->origin_easting_m()},
                     {"y0", t.NorthingOf(b.row1) - frame->origin_northing_m()},
                     {"y1", t.NorthingOf(b.row0) - frame->origin_northing_m()}}}};
  }

  j["vehicle"] = nullptr;
  if (const auto& st = station.last_status()) {
    const wire::Pose& p = st->pose();
    j["vehicle"] = {{"lat", p.lat_deg()},
                    {"lon", p.lon_deg()},
                    {"xy", xy(p.lat_deg(), p.lon_deg())},
                    {"heading_deg", p.heading_deg()},
                    {"depth_m", p.depth_m()},
                    {"timestamp_s", p.timestamp_s()},
                    {"speed_mps", st->speed_mps()},
                    {"state", MissionStateName(st->mission_state())},
                    {"range_m", st->sonar_range_m()},
                    {"tilt_deg", st->sonar_tilt_deg()},
                    {"frames_processed", st->frames_processed()},
                    {"partial_mosaics_sent", st->partial_mosaics_sent()},
                    {"queue_backlog_bytes", st->queue_backlog_bytes()},
                    {"queue_backlog_messages", st->queue_backlog_messages()}};
  }

  json track = json::array();
  const auto& poses = station.track();
  if (frame && !poses.empty()) {
    const size_t step = (poses.size() + kConsoleTrackPoints - 1) / kConsoleTrackPoints;
    for (size_t i = 0; i < poses.size(); i += step) {
      if (json p = xy(poses[i].lat_deg(), poses[i].lon_deg()); !p.is_null()) track.push_back(p);
    }
    if ((poses.size() - 1) % step != 0) {
      if (json p = xy(poses.back().lat_deg(), poses.back().lon_deg()); !p.is_null()) {
        track.push_back(p);
      }
    }
  }
  j["track"] = std::move(track);

  json detections = json::array();
  for (const auto& [id, d] : station.detections()) {
    detections.push_back({{"id", id},
                          {"lat", d.lat_deg()},
                          {"lon", d.lon_deg()},
                          {"xy", xy(d.lat_deg(), d.lon_deg())},
                          {"score", d.score()},
                          {"length_m", d.length_m()},
                          {"width_m", d.width_m()},
                          {"orientation_deg", d.orientation_deg()}});
  }
  j["detection_count"] = detections.size();
  j["detections"] = std::move(detections);

  json l = {{"connected", link.connected},
            {"bitrate_bps", link.bitrate_bps ? json(*link.bitrate_bps) : json(nullptr)},
            {"backlog_bytes", link.backlog_bytes},
            {"pending_messages", link.pending_messages},
            {"delay_s", link.rtt_s ? json(*link.rtt_s / 2) : json(nullptr)},
            {"message_age_s",
             station.last_message_age_s() ? json(*station.last_message_age_s()) : json(nullptr)},
            {"last_heard_s", nullptr},
            {"heard_ago_s", nullptr}};
  if (const auto heard = station.last_heard_s()) {
    l["last_heard_s"] = *heard;
    l["heard_ago_s"] = std::max(0.0, now_s - *heard);
  }
  if (const auto& st = station.last_status()) {
    l["vehicle_backlog_bytes"] = st->queue_backlog_bytes();
  }
  j["link"] = std::move(l);

  json commands = json::array();
  for (const auto& [id, c] : station.commands().commands()) {
    commands.push_back({{"id", id},
                        {"kind", KindOf(c.command)},
                        {"summary", Summary(c.command)},
                        {"state", CommandStateName(c.state)},
                        {"reason", c.reason},
                        {"sends", c.sends},
                        {"first_sent_s", c.first_sent_s},
                        {"acked_s", c.acked_s}});
  }
  j["commands"] = std::move(commands);
  return j;
}

Result<wire::Command> CommandFromConsole(const json& request,
                                         const std::optional<MapFrame>& frame) {
  if (!request.is_object()) return Status::InvalidArgument("a command must be a JSON object");
  const auto kind_it = request.find("kind");
  if (kind_it == request.end() || !kind_it->is_string()) {
    return Status::InvalidArgument(
        "missing \"kind\" (go_back, request_detail, set_range, set_tilt)");
  }
  const std::string kind = kind_it->get<std::string>();
  wire::Command c;
  if (kind == "go_back") {
    auto ll = LatLonOf(request, frame, "x", "y");
    if (!ll.ok()) return Status::InvalidArgument("go_back: " + ll.status().message());
    auto r = Number(request, "radius_m");
    if (!r.ok()) return Status::InvalidArgument("go_back: " + r.status().message());
    auto* g = c.mutable_go_back();
    g->set_lat_deg(ll->first);
    g->set_lon_deg(ll->second);
    g->set_radius_m(*r);
    if (const auto p = request.find("pattern"); p != request.end() && !p->is_null()) {
      const std::string name = p->is_string() ? p->get<std::string>() : "";
      if (name == "cross") {
        g->set_pattern(wire::GoBack::CROSS);
      } else if (name == "circle") {
        g->set_pattern(wire::GoBack::CIRCLE);
      } else if (name != "default") {
        return Status::InvalidArgument("go_back: \"pattern\" must be cross, circle or default");
      }
    }
  } else if (kind == "request_detail") {
    double v[4];
    const char* keys[4] = {"x0", "y0", "x1", "y1"};
    for (int i = 0; i < 4; ++i) {
      auto n = Number(request, keys[i]);
      if (!n.ok()) return Status::InvalidArgument("request_detail: " + n.status().message());
      v[i] = *n;
    }
    if (!frame)
      return Status::Unavailable("request_detail: no map yet: the vehicle has not been heard");
    // The box on the map is a rectangle of the UTM grid; its lat/lon box holds all four corners.
    double lat0 = 90, lat1 = -90, lon0 = 180, lon1 = -180;
    for (const auto& [x, y] : {std::pair{v[0], v[1]}, {v[0], v[3]}, {v[2], v[1]}, {v[2], v[3]}}) {
      auto ll = frame->ToLatLon(x, y);
      if (!ll.ok()) return Status::InvalidArgument("request_detail: " + ll.status().message());
      lat0 = std::min(lat0, ll->first);
      lat1 = std::max(lat1, ll->first);
      lon0 = std::min(lon0, ll->second);
      lon1 = std::max(lon1, ll->second);
    }
    // Corners a hair apart on the map can meet in degrees, and the vehicle refuses such a box.
    if (!(std::abs(v[2] - v[0]) > 0 && std::abs(v[3] - v[1]) > 0) ||
        !(lat0 < lat1 && lon0 < lon1)) {
      return Status::InvalidArgument("request_detail: the box has no area");
    }
    auto* d = c.mutable_request_detail();
    d->mutable_box()->set_min_lat_deg(lat0);
    d->mutable_box()->set_max_lat_deg(lat1);
    d->mutable_box()->set_min_lon_deg(lon0);
    d->mutable_box()->set_max_lon_deg(lon1);
    if (request.contains("cell_m")) {
      auto cell = Number(request, "cell_m");
      if (!cell.ok() || !(*cell >= 0)) {
        return Status::InvalidArgument("request_detail: \"cell_m\" must be a number >= 0");
      }
      d->set_cell_m(*cell);
    }
    if (request.contains("quality")) {
      auto q = Number(request, "quality");
      if (!q.ok() || !(*q >= 0 && *q <= 100)) {
        return Status::InvalidArgument("request_detail: \"quality\" must be 0..100");
      }
      d->set_quality(static_cast<uint32_t>(*q));
    }
  } else if (kind == "set_range") {
    auto r = Number(request, "range_m");
    if (!r.ok()) return Status::InvalidArgument("set_range: " + r.status().message());
    c.mutable_set_range()->set_range_m(*r);
  } else if (kind == "set_tilt") {
    auto t = Number(request, "tilt_deg");
    if (!t.ok()) return Status::InvalidArgument("set_tilt: " + t.status().message());
    c.mutable_set_tilt()->set_tilt_deg(*t);
  } else {
    return Status::InvalidArgument("unknown kind \"" + kind +
                                   "\" (go_back, request_detail, set_range, set_tilt)");
  }
  return c;
}

std::optional<std::string> QueryParam(std::string_view target, std::string_view key) {
  const size_t q = target.find('?');
  if (q == std::string_view::npos) return std::nullopt;
  std::string_view query = target.substr(q + 1);
  while (!query.empty()) {
    const size_t amp = query.find('&');
    const std::string_view pair = query.substr(0, amp);
    const size_t eq = pair.find('=');
    if (pair.substr(0, eq) == key) {
      return std::string(eq == std::string_view::npos ? std::string_view() : pair.substr(eq + 1));
    }
    if (amp == std::string_view::npos) break;
    query = query.substr(amp + 1);
  }
  return std::nullopt;
}

std::optional<TileKey> ParseTileTarget(std::string_view target) {
  if (const size_t q = target.find('?'); q != std::string_view::npos) target = target.substr(0, q);
  constexpr std::string_view kPrefix = "/tiles/";
  constexpr std::string_view kSuffix = ".png";
  if (!target.starts_with(kPrefix) || !target.ends_with(kSuffix)) return std::nullopt;
  target = target.substr(kPrefix.size(), target.size() - kPrefix.size() - kSuffix.size());
  int64_t v[3];
  for (int i = 0; i < 3; ++i) {
    const size_t slash = target.find('/');
    const std::string_view part = i < 2 ? target.substr(0, slash) : target;
    if (part.empty() || (i < 2 && slash == std::string_view::npos)) return std::nullopt;
    const auto [end, ec] = std::from_chars(part.data(), part.data() + part.size(), v[i]);
    if (ec != std::errc() || end != part.data() + part.size()) return std::nullopt;
    if (i < 2) target = target.substr(slash + 1);
  }
  if (v[0] < kMinTileZoom || v[0] > kMaxTileZoom) return std::nullopt;
  // Beyond +-2^40 pixels the tile is off any earthly map.
  constexpr int64_t kMaxIndex = int64_t{1} << 32;
  // Compared without std::abs, whose value for the most negative int64 is undefined.
  for (const int64_t index : {v[1], v[2]}) {
    if (index < -kMaxIndex || index > kMaxIndex) return std::nullopt;
  }
  return TileKey{static_cast<int>(v[0]), v[1], v[2]};
}

cv::Mat RenderTile(const GlobalMosaic& mosaic, const std::optional<MapFrame>& frame, TileKey key) {
  cv::Mat out(kTileSize, kTileSize, CV_8UC4, cv::Scalar(0, 0, 0, 0));
  if (!frame || mosaic.empty() || !mosaic.zone() || mosaic.zone()->utm_zone != frame->zone()) {
    return out;
  }
  const TileMosaic& t = *mosaic.mosaic();
  const double cell = t.cell_m();
  const double px_m = std::ldexp(1.0, -key.z);  // Metres per tile pixel.
  // The tile's extent in UTM metres.
  const double e_left = frame->origin_easting_m() + static_cast<double>(key.x) * kTileSize * px_m;
  const double n_top = frame->origin_northing_m() - static_cast<double>(key.y) * kTileSize * px_m;
  const double e_right = e_left + kTileSize * px_m;
  const double n_bottom = n_top - kTileSize * px_m;
  CellBox want{t.ColOf(e_left) - 1, t.RowOf(n_top) - 1, t.ColOf(e_right) + 2,
               t.RowOf(n_bottom) + 2};
  const CellBox box = want.Intersect(mosaic.Bounds());
  if (box.empty()) return out;
  cv::Mat values, alpha;
  mosaic.Render(box, &values, &alpha);
  cv::Mat tile_v, tile_a;
  const double a = px_m / cell;  // Cells per tile pixel.
  if (a <= 1.5) {
    // Zoomed in: bilinear between cell centres (alpha nearest). Tile pixel (i, j) centre ->
    // cell coordinates in `values` (cell centres at integers).
    const double u0 = (e_left + 0.5 * px_m) / cell - static_cast<double>(box.col0) - 0.5;
    const double v0 = (-n_top + 0.5 * px_m) / cell - static_cast<double>(box.row0) - 0.5;
    const cv::Matx23d m(a, 0, u0, 0, a, v0);
    cv::warpAffine(values, tile_v, m, out.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                   cv::BORDER_CONSTANT);
    cv::warpAffine(alpha, tile_a, m, out.size(), cv::INTER_NEAREST | cv::WARP_INVERSE_MAP,
                   cv::BORDER_CONSTANT);
  } else {
    // Zoomed out: each tile pixel is the mean of the covered cells it holds (integral images),
    // so nothing aliases or vanishes; its alpha grows with the share of it that is covered.
    cv::Mat covered, weighted, sum_v, sum_a;
    alpha.convertTo(covered, CV_32F, 1.0 / 255.0);
    values.convertTo(weighted, CV_32F);
    weighted = weighted.mul(covered);
    cv::integral(weighted, sum_v, CV_64F);
    cv::integral(covered, sum_a, CV_64F);
    auto edge = [&](double metres_from_box, int64_t limit) {
      return static_cast<int>(std::clamp<int64_t>(
          static_cast<int64_t>(std::floor(metres_from_box / cell + 1e-9)), 0, limit));
    };
    const double box_e = t.EastingOf(box.col0), box_n = t.NorthingOf(box.row0);
    int c_edges[kTileSize + 1], r_edges[kTileSize + 1];
    for (int i = 0; i <= kTileSize; ++i) {
      c_edges[i] = edge(e_left + i * px_m - box_e, box.width());
      r_edges[i] = edge(box_n - (n_top - i * px_m), box.height());
    }
    tile_v = cv::Mat::zeros(out.size(), CV_8UC1);
    tile_a = cv::Mat::zeros(out.size(), CV_8UC1);
    const double pixel_cells = a * a;
    for (int j = 0; j < kTileSize; ++j) {
      const int r0 = r_edges[j], r1 = r_edges[j + 1];
      if (r1 <= r0) continue;
      for (int i = 0; i < kTileSize; ++i) {
        const int c0 = c_edges[i], c1 = c_edges[i + 1];
        if (c1 <= c0) continue;
        const double w = sum_a.at<double>(r1, c1) - sum_a.at<double>(r0, c1) -
                         sum_a.at<double>(r1, c0) + sum_a.at<double>(r0, c0);
        if (w <= 1e-9) continue;
        const double v = sum_v.at<double>(r1, c1) - sum_v.at<double>(r0, c1) -
                         sum_v.at<double>(r1, c0) + sum_v.at<double>(r0, c0);
        tile_v.at<uint8_t>(j, i) = cv::saturate_cast<uint8_t>(v / w);
        tile_a.at<uint8_t>(j, i) =
            cv::saturate_cast<uint8_t>(255.0 * std::min(1.0, 2.0 * w / pixel_cells));
      }
    }
  }
  // Sonar palette: grey values on a faint copper tint, the way acoustic images are shown.
  cv::Mat b = tile_v * 0.80, g = tile_v * 0.92;
  cv::Mat channels[4] = {b, g, tile_v, tile_a};
  cv::merge(channels, 4, out);
  return out;
}

std::optional<ConsoleAsset> FindConsoleAsset(std::string_view path) {
  if (path == "/") path = "/index.html";
  for (size_t i = 0; i < internal::kConsoleAssetCount; ++i) {
    const internal::EmbeddedFile& f = internal::kConsoleAssets[i];
    if (f.url == path) return ConsoleAsset{f.content_type, f.bytes};
  }
  return std::nullopt;
}

}  // namespace fls::topside
