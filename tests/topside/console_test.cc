#include "fls/topside/console.h"

#include <gtest/gtest.h>

#include <atomic>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <thread>

#include "fls/common/envelope.h"
#include "fls/common/geo.h"
#include "fls/common/image_codec.h"
#include "fls/testing/test_support.h"
#include "fls/topside/console_server.h"

namespace fls::topside {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using nlohmann::json;

wire::PartialMosaic Partial(uint64_t id, int64_t col0, int64_t row0, int w, int h, uint8_t value,
                            double cell_m = 0.2) {
  return test::ConstantPartial(id, col0, row0, w, h, value, cell_m);
}

// The frame whose origin is UTM 31N (740000, 4760000).
MapFrame Frame() {
  auto ll = geo::UtmToLatLon({31, true, 740500.0, 4760500.0});
  EXPECT_OK(ll);
  auto f = MapFrame::Around(ll->lat_deg, ll->lon_deg, 31, true);
  EXPECT_OK(f);
  return *f;
}

TEST(MapFrame, RoundsItsOriginToAKilometreAndRoundTripsLatLonToTheMillimetre) {
  const MapFrame f = Frame();
  EXPECT_EQ(f.origin_easting_m(), 740000.0);
  EXPECT_EQ(f.origin_northing_m(), 4760000.0);
  auto ll = f.ToLatLon(123.4, -56.7);
  ASSERT_OK(ll);
  auto xy = f.FromLatLon(ll->first, ll->second);
  ASSERT_OK(xy);
  EXPECT_NEAR(xy->first, 123.4, 1e-3);
  EXPECT_NEAR(xy->second, -56.7, 1e-3);
  EXPECT_EQ(f.Json()["epsg"], 32631);
}

TEST(ConsoleTiles, ParsesTileTargetsAndRefusesAnythingElse) {
  auto t = ParseTileTarget("/tiles/2/-3/17.png?v=12");
  ASSERT_TRUE(t.has_value());
  EXPECT_EQ(t->z, 2);
  EXPECT_EQ(t->x, -3);
  EXPECT_EQ(t->y, 17);
  for (const char* bad : {"/tiles/2/3.png", "/tiles/9/0/0.png", "/tiles/-7/0/0.png",
                          "/tiles/a/0/0.png", "/tiles/1/0/0.jpg", "/tiles/1/0/0/0.png",
                          "/tiles/1//0.png", "/tiles/1/99999999999999/0.png", "/tile/1/0/0.png"}) {
    EXPECT_FALSE(ParseTileTarget(bad).has_value()) << bad;
  }
}

// Seen while writing the console_input fuzz target (its corpus keeps the input,
// regression-tile-int64-min): the index limit took std::abs of the most negative int64, which
// is undefined (optimisers happen to turn it into the right test).
TEST(ConsoleTiles, RefusesTheMostNegativeIndexAndAcceptsTheLimits) {
  EXPECT_FALSE(ParseTileTarget("/tiles/0/-9223372036854775808/0.png").has_value());
  EXPECT_FALSE(ParseTileTarget("/tiles/0/0/-9223372036854775808.png").has_value());
  EXPECT_FALSE(ParseTileTarget("/tiles/0/-4294967297/0.png").has_value());
  const auto t = ParseTileTarget("/tiles/0/-4294967296/4294967296.png");
  ASSERT_TRUE(t.has_value());
  EXPECT_EQ(t->x, -4294967296);
  EXPECT_EQ(t->y, 4294967296);
}

TEST(ConsoleTiles, ATileShowsTheMosaicCellsWhereTheyAreOnTheMap) {
  // 30 x 20 cells of 0.2 m (6 x 4 m) whose top-left corner is the map origin: map x 0..6 m,
  // y -4..0 m.
  GlobalMosaic g(0);
  ASSERT_OK(g.Add(Partial(1, 3700000, -23800000, 30, 20, 200)));
  const MapFrame f = Frame();
  // Zoom 2: 0.25 m per pixel, tile (0, 0) starts at the origin and runs east and south.
  const cv::Mat t = RenderTile(g, f, {2, 0, 0});
  ASSERT_EQ(t.type(), CV_8UC4);
  ASSERT_EQ(t.size(), cv::Size(256, 256));
  auto alpha = [&](int col, int row) { return t.at<cv::Vec4b>(row, col)[3]; };
  EXPECT_EQ(alpha(12, 8), 255);
  EXPECT_EQ(t.at<cv::Vec4b>(8, 12)[2], 200);  // Red carries the value.
  // Edges within a pixel of 6 m (24 px) and 4 m (16 px).
  EXPECT_EQ(alpha(22, 8), 255);
  EXPECT_EQ(alpha(25, 8), 0);
  EXPECT_EQ(alpha(12, 14), 255);
  EXPECT_EQ(alpha(12, 17), 0);
  // The tile to the west and the one to the north hold nothing.
  EXPECT_EQ(cv::countNonZero(RenderTile(g, f, {2, -1, 0}).reshape(1) != 0), 0);
  EXPECT_EQ(cv::countNonZero(RenderTile(g, f, {2, 0, -1}).reshape(1) != 0), 0);
  // Zoomed out (16 m per pixel), the square is averaged into the pixel at the origin and does
  // not vanish or spread.
  const cv::Mat far = RenderTile(g, f, {-4, 0, 0});
  EXPECT_GT(far.at<cv::Vec4b>(0, 0)[3], 0);
  EXPECT_EQ(far.at<cv::Vec4b>(0, 0)[2], 200);
  EXPECT_EQ(cv::countNonZero(far.reshape(1) != 0), 4);  // One pixel, four channels.
  // No map frame yet: an empty tile, not an error.
  EXPECT_EQ(cv::countNonZero(RenderTile(g, std::nullopt, {2, 0, 0}).reshape(1) != 0), 0);
}

TEST(ConsoleCommands, TurnsMapClicksIntoCommandsAtTheRightLatLon) {
  const MapFrame f = Frame();
  auto c =
      CommandFromConsole({{"kind", "go_back"}, {"x", 10.0}, {"y", -20.0}, {"radius_m", 15}}, f);
  ASSERT_OK(c);
  ASSERT_TRUE(c->has_go_back());
  auto expected = geo::UtmToLatLon({31, true, 740010.0, 4759980.0});
  ASSERT_OK(expected);
  EXPECT_NEAR(c->go_back().lat_deg(), expected->lat_deg, 1e-8);
  EXPECT_NEAR(c->go_back().lon_deg(), expected->lon_deg, 1e-8);
  EXPECT_EQ(c->go_back().radius_m(), 15);
  EXPECT_EQ(c->go_back().pattern(), wire::GoBack::PATTERN_DEFAULT);
  auto circle = CommandFromConsole(
      {{"kind", "go_back"}, {"x", 1}, {"y", 1}, {"radius_m", 15}, {"pattern", "circle"}}, f);
  ASSERT_OK(circle);
  EXPECT_EQ(circle->go_back().pattern(), wire::GoBack::CIRCLE);

  auto by_ll = CommandFromConsole(
      {{"kind", "go_back"}, {"lat", 43.1}, {"lon", 5.93}, {"radius_m", 5}}, std::nullopt);
  ASSERT_OK(by_ll);
  EXPECT_EQ(by_ll->go_back().lat_deg(), 43.1);

  auto box = CommandFromConsole(
      {{"kind", "request_detail"}, {"x0", 0}, {"y0", -10}, {"x1", 20}, {"y1", 0}, {"cell_m", 0.1}},
      f);
  ASSERT_OK(box);
  const auto& b = box->request_detail().box();
  // The lat/lon box holds the four corners of the map rectangle.
  for (const auto& [x, y] : {std::pair{0.0, -10.0}, {0.0, 0.0}, {20.0, -10.0}, {20.0, 0.0}}) {
    auto ll = f.ToLatLon(x, y);
    ASSERT_OK(ll);
    EXPECT_GE(ll->first, b.min_lat_deg() - 1e-12);
    EXPECT_LE(ll->first, b.max_lat_deg() + 1e-12);
    EXPECT_GE(ll->second, b.min_lon_deg() - 1e-12);
    EXPECT_LE(ll->second, b.max_lon_deg() + 1e-12);
  }
  EXPECT_EQ(box->request_detail().cell_m(), 0.1);

  auto range = CommandFromConsole({{"kind", "set_range"}, {"range_m", 30}}, f);
  ASSERT_OK(range);
  EXPECT_EQ(range->set_range().range_m(), 30);
  auto tilt = CommandFromConsole({{"kind", "set_tilt"}, {"tilt_deg", 12}}, f);
  ASSERT_OK(tilt);
  EXPECT_EQ(tilt->set_tilt().tilt_deg(), 12);
}

TEST(ConsoleCommands, RefusesBadRequestsNamingTheField) {
  const MapFrame f = Frame();
  const std::vector<std::pair<json, std::string>> cases = {
      {json::array(), "JSON object"},
      {{{"x", 1}}, "\"kind\""},
      {{{"kind", "self_destruct"}}, "unknown kind \"self_destruct\""},
      {{{"kind", "go_back"}, {"x", 1}, {"radius_m", 5}}, "missing \"y\""},
      {{{"kind", "go_back"}, {"x", "1"}, {"y", 1}, {"radius_m", 5}}, "\"x\" must be a number"},
      {{{"kind", "go_back"}, {"x", 1}, {"y", 1}}, "missing \"radius_m\""},
      {{{"kind", "go_back"}, {"lat", 95}, {"lon", 1}, {"radius_m", 5}}, "out of range"},
      {{{"kind", "set_range"}}, "missing \"range_m\""},
      {{{"kind", "go_back"}, {"x", 1}, {"y", 1}, {"radius_m", 5}, {"pattern", "zigzag"}},
       "\"pattern\" must be cross, circle or default"},
      {{{"kind", "set_tilt"}, {"tilt_deg", nullptr}}, "\"tilt_deg\" must be a number"},
      {{{"kind", "request_detail"}, {"x0", 0}, {"y0", 0}, {"x1", 0}, {"y1", 5}}, "no area"},
      // Caught by the console_input fuzz target's invariants (its corpus keeps the input,
      // regression-detail-no-area): corners apart on the map but not in degrees, a box the
      // vehicle would refuse.
      {{{"kind", "request_detail"}, {"x0", 0}, {"y0", 0}, {"x1", 1e-300}, {"y1", 1e-300}},
       "no area"},
      {{{"kind", "request_detail"}, {"x0", 0}, {"y0", 0}, {"x1", 5}, {"y1", 5}, {"quality", 101}},
       "quality"},
  };
  for (const auto& [request, want] : cases) {
    auto c = CommandFromConsole(request, f);
    ASSERT_FALSE(c.ok()) << request.dump();
    EXPECT_NE(c.status().message().find(want), std::string::npos)
        << request.dump() << " -> " << c.status().message();
  }
  auto no_map =
      CommandFromConsole({{"kind", "go_back"}, {"x", 1}, {"y", 1}, {"radius_m", 5}}, std::nullopt);
  ASSERT_FALSE(no_map.ok());
  EXPECT_NE(no_map.status().message().find("no map yet"), std::string::npos);
}

TEST(ConsoleState, ShowsTheVehicleDetectionsMosaicCommandsAndLinkInMapCoordinates) {
  config::TopsideConfig config;
  config.set_out_dir(test::TempDir("console_state"));
  config.add_command("set_range { range_m: 30 }");
  auto created = Station::Create(config);
  ASSERT_OK(created);
  Station& st = *created.value();
  auto ll = geo::UtmToLatLon({31, true, 740003.0, 4759998.0});
  ASSERT_OK(ll);
  wire::PartialMosaic p = Partial(1, 3700000, -23800000, 30, 20, 120);
  p.mutable_vehicle_pose()->set_lat_deg(ll->lat_deg);
  p.mutable_vehicle_pose()->set_lon_deg(ll->lon_deg);
  wire::Detection* d = p.add_detections();
  d->set_id(7);
  d->set_lat_deg(ll->lat_deg);
  d->set_lon_deg(ll->lon_deg);
  d->set_score(0.8);
  Station::Outbox out;
  st.HandleMessage(MakeEnvelope(1, kVesselId, 1, wire::KIND_PARTIAL_MOSAIC, 5.0, p), 9.0, &out);
  const auto frame = MapFrameFor(st);
  ASSERT_TRUE(frame.has_value());
  EXPECT_EQ(frame->origin_easting_m(), 740000.0);
  EXPECT_EQ(frame->origin_northing_m(), 4759000.0);  // Of the first pose, 2 m south of 4760000.
  const json s = ConsoleState(st, frame,
                              {.connected = true,
                               .bitrate_bps = 5400.0,
                               .backlog_bytes = 10,
                               .pending_messages = 1,
                               .rtt_s = 3.0},
                              12.0);
  EXPECT_EQ(s["type"], "state");
  EXPECT_EQ(s["detection_count"], 1);
  EXPECT_NEAR(s["detections"][0]["xy"][0].get<double>(), 3.0, 1e-3);
  EXPECT_NEAR(s["detections"][0]["xy"][1].get<double>(), 998.0, 1e-3);
  EXPECT_EQ(s["mosaic"]["partials"], 1);
  EXPECT_NEAR(s["mosaic"]["bounds"]["x1"].get<double>(), 6.0, 1e-9);
  EXPECT_NEAR(s["mosaic"]["bounds"]["y0"].get<double>(), 996.0, 1e-9);
  EXPECT_EQ(s["link"]["bitrate_bps"], 5400.0);
  EXPECT_EQ(s["link"]["delay_s"], 1.5);
  EXPECT_EQ(s["link"]["heard_ago_s"], 3.0);
  EXPECT_EQ(s["link"]["message_age_s"], 4.0);
  ASSERT_EQ(s["commands"].size(), 1u);
  EXPECT_EQ(s["commands"][0]["kind"], "set_range");
  EXPECT_EQ(s["commands"][0]["state"], "sent");  // Sent once the vehicle was heard.
  EXPECT_EQ(s["track"].size(), 1u);
}

TEST(ConsoleCommands, AStationKeepsConsoleCommandsAcrossARestart) {
  const std::string dir = test::TempDir("console_commands");
  config::TopsideConfig config;
  config.set_out_dir(dir);
  config.add_command("set_tilt { tilt_deg: 10 }");  // Id 1, from the config.
  {
    auto st = Station::Create(config);
    ASSERT_OK(st);
    ASSERT_OK((*st)->OpenCommandLog(dir + "/console.commands"));
    wire::Command c;
    c.mutable_set_range()->set_range_m(40);
    auto id = (*st)->AddCommand(c);
    ASSERT_OK(id);
    EXPECT_EQ(*id, 2u);
  }
  auto st = Station::Create(config);
  ASSERT_OK(st);
  ASSERT_OK((*st)->OpenCommandLog(dir + "/console.commands"));
  ASSERT_EQ((*st)->commands().commands().size(), 2u);
  EXPECT_EQ((*st)->commands().commands().at(2).command.set_range().range_m(), 40);
  wire::Command empty;
  EXPECT_FALSE((*st)->AddCommand(empty).ok());
  EXPECT_EQ((*st)->commands().commands().size(), 2u);
}

// The server on its own thread, a real socket on loopback, Beast clients in the test.
class ConsoleServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_.emplace(
        io_,
        ConsoleServer::Handlers{
            [this](const std::string& vehicle) {
              return json{{"type", "state"}, {"n", ++states_}, {"vehicle", vehicle}, {"pad", pad_}};
            },
            [this](const std::string& vehicle, const json& c) -> Result<uint64_t> {
              if (c.value("kind", "") != "set_range") {
                return Status::InvalidArgument("not a set_range");
              }
              commands_by_vehicle_[vehicle].push_back(c.value("range_m", 0.0));
              return ++commands_;
            },
            [](const std::string& vehicle, TileKey k) {
              // A tile that says whose it is: its first byte the vehicle's name's.
              std::vector<unsigned char> t(3, static_cast<unsigned char>(k.z));
              if (!vehicle.empty()) t[0] = static_cast<unsigned char>(vehicle[0]);
              return t;
            },
            vehicles_},
        ConsoleServerOptions{kSecret, max_http_, max_websockets_});
    ASSERT_OK(server_->Listen("127.0.0.1", 0));
    port_ = server_->port();
    host_ = "127.0.0.1:" + std::to_string(port_);
    thread_ = std::thread([this] {
      auto guard = asio::make_work_guard(io_);
      io_.run();
    });
  }
  void TearDown() override {
    asio::post(io_, [this] { server_->Stop(); });
    io_.stop();
    thread_.join();
  }
  // A request as a script sends it: the console's Host, the secret as a bearer token, a
  // body as JSON.
  http::request<http::string_body> Authorized(http::verb verb, const std::string& target,
                                              const std::string& body = "") const {
    http::request<http::string_body> req{verb, target, 11};
    req.set(http::field::host, host_);
    req.set(http::field::authorization, "Bearer " + std::string(kSecret));
    if (verb == http::verb::post) req.set(http::field::content_type, "application/json");
    req.body() = body;
    req.prepare_payload();
    return req;
  }
  http::response<http::string_body> Send(http::request<http::string_body> req) {
    asio::io_context io;
    beast::tcp_stream stream(io);
    stream.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port_));
    req.prepare_payload();
    http::write(stream, req);
    beast::flat_buffer buffer;
    http::response<http::string_body> res;
    http::read(stream, buffer, res);
    return res;
  }
  http::response<http::string_body> Request(http::verb verb, const std::string& target,
                                            const std::string& body = "") {
    return Send(Authorized(verb, target, body));
  }
  // Opens a page's WebSocket with the secret (as a script; a browser sends its cookie).
  void Handshake(websocket::stream<tcp::socket>& ws, const std::string& target = "/ws") {
    ws.next_layer().connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port_));
    ws.set_option(websocket::stream_base::decorator([](websocket::request_type& req) {
      req.set(http::field::authorization, "Bearer " + std::string(kSecret));
    }));
    ws.handshake(host_, target);
  }
  // Runs `f` on the server's thread and waits for it.
  template <typename F>
  void OnServer(F f) {
    std::promise<void> done;
    asio::post(io_, [&] {
      f();
      done.set_value();
    });
    done.get_future().wait();
  }

  asio::io_context io_;
  std::optional<ConsoleServer> server_;
  std::thread thread_;
  static constexpr const char* kSecret =
      "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";
  size_t max_http_ = 256;
  size_t max_websockets_ = 64;
  uint16_t port_ = 0;
  std::string host_;
  int states_ = 0;
  uint64_t commands_ = 0;
  std::map<std::string, std::vector<double>> commands_by_vehicle_;  // range_m sent, by vehicle.
  std::string pad_;
  std::vector<std::string> vehicles_;  // Empty: one vehicle.
};

TEST_F(ConsoleServerTest, ServesThePageLeafletTilesStateAndCommandsOverHttp) {
  auto page = Request(http::verb::get, "/");
  EXPECT_EQ(page.result(), http::status::ok);
  EXPECT_EQ(page[http::field::content_type], "text/html; charset=utf-8");
  EXPECT_NE(page.body().find("/leaflet/leaflet.js"), std::string::npos);
  auto leaflet = Request(http::verb::get, "/leaflet/leaflet.js");
  EXPECT_EQ(leaflet.result(), http::status::ok);
  EXPECT_NE(leaflet.body().find("Leaflet"), std::string::npos);
  EXPECT_GT(leaflet.body().size(), 100000u);
  auto tile = Request(http::verb::get, "/tiles/3/1/2.png?v=4");
  EXPECT_EQ(tile.result(), http::status::ok);
  EXPECT_EQ(tile[http::field::content_type], "image/png");
  EXPECT_EQ(tile.body(), std::string(3, '\3'));
  EXPECT_EQ(Request(http::verb::get, "/tiles/3/1.png").result(), http::status::not_found);
  EXPECT_EQ(Request(http::verb::get, "/etc/passwd").result(), http::status::not_found);
  EXPECT_EQ(Request(http::verb::delete_, "/").result(), http::status::method_not_allowed);
  auto state = Request(http::verb::get, "/api/state");
  EXPECT_EQ(json::parse(state.body())["type"], "state");

  auto ok = Request(http::verb::post, "/api/commands", R"({"kind": "set_range", "range_m": 30})");
  EXPECT_EQ(ok.result(), http::status::ok);
  EXPECT_EQ(json::parse(ok.body())["id"], 1);
  auto refused = Request(http::verb::post, "/api/commands", R"({"kind": "set_tilt"})");
  EXPECT_EQ(refused.result(), http::status::bad_request);
  EXPECT_EQ(json::parse(refused.body())["error"], "not a set_range");
  auto garbage = Request(http::verb::post, "/api/commands", "{not json");
  EXPECT_EQ(garbage.result(), http::status::bad_request);
  EXPECT_EQ(json::parse(garbage.body())["error"], "the body is not JSON");
  EXPECT_EQ(server_->stats().commands_accepted, 1u);
}

TEST_F(ConsoleServerTest, AWebSocketGetsTheStateAnswersItsCommandsAndHearsBroadcasts) {
  asio::io_context io;
  websocket::stream<tcp::socket> ws(io);
  Handshake(ws);
  beast::flat_buffer buffer;
  auto next = [&] {
    buffer.consume(buffer.size());
    ws.read(buffer);
    return json::parse(beast::buffers_to_string(buffer.data()));
  };
  EXPECT_EQ(next()["type"], "state");  // At once, on connecting.
  ws.text(true);
  ws.write(asio::buffer(std::string(
      R"({"op": "command", "request_id": 5, "command": {"kind": "set_range", "range_m": 9}})")));
  json answer = next();
  EXPECT_EQ(answer["type"], "command_result");
  EXPECT_EQ(answer["request_id"], 5);
  EXPECT_EQ(answer["ok"], true);
  ws.write(asio::buffer(std::string(R"({"op": "command", "request_id": 6, "command": {}})")));
  answer = next();
  EXPECT_EQ(answer["ok"], false);
  EXPECT_EQ(answer["error"], "not a set_range");
  ws.write(asio::buffer(std::string("][")));
  EXPECT_EQ(next()["type"], "error");
  OnServer([&] { server_->Broadcast(); });
  EXPECT_EQ(next()["type"], "state");
  OnServer([&] { EXPECT_EQ(server_->websocket_clients(), 1u); });
  ws.close(websocket::close_code::normal);
}

// Broadcasts keep coming while pages open: none may reach a page before its handshake is done
// (a frame written then goes out masked, as a client's, and a browser drops the connection).
TEST_F(ConsoleServerTest, PagesOpeningDuringBroadcastsGetOnlyWellFormedFrames) {
  std::atomic<bool> done{false};
  std::function<void()> storm = [&] {
    if (done) return;
    server_->Broadcast();
    asio::post(io_, storm);
  };
  asio::post(io_, storm);
  for (int i = 0; i < 30; ++i) {
    asio::io_context io;
    websocket::stream<tcp::socket> ws(io);
    Handshake(ws);
    beast::flat_buffer buffer;
    for (int n = 0; n < 3; ++n) {
      beast::error_code ec;
      buffer.consume(buffer.size());
      ws.read(buffer, ec);  // Beast refuses a masked frame from a server.
      ASSERT_FALSE(ec) << "page " << i << ", message " << n << ": " << ec.message();
      EXPECT_EQ(json::parse(beast::buffers_to_string(buffer.data()))["type"], "state");
    }
    ws.close(websocket::close_code::normal);
  }
  // At most one storm task is queued at a time: once two tasks posted after `done` have run,
  // it has seen `done` and stopped, and nothing refers to this scope any more.
  done = true;
  OnServer([] {});
  OnServer([] {});
}

TEST_F(ConsoleServerTest, APageThatDoesNotReadGetsOnlyTheNewestStateAndMemoryStaysBounded) {
  asio::io_context io;
  websocket::stream<tcp::socket> ws(io);
  Handshake(ws);
  OnServer([&] { pad_.assign(200000, 'x'); });
  // 300 states of 200 kB (60 MB) to a page that reads none of them: the socket's buffers fill,
  // then each new state replaces the one waiting.
  for (int i = 0; i < 300; ++i) OnServer([&] { server_->Broadcast(); });
  uint64_t sent = 0, replaced = 0;
  OnServer([&] {
    sent = server_->stats().states_sent;
    replaced = server_->stats().states_replaced;
  });
  EXPECT_GT(replaced, 200u);
  EXPECT_LT(sent, 100u);
  // Reading now, the page ends on the newest state.
  beast::flat_buffer buffer;
  int last = 0;
  for (;;) {
    buffer.consume(buffer.size());
    ws.read(buffer);
    last = json::parse(beast::buffers_to_string(buffer.data()))["n"].get<int>();
    int total = 0;
    OnServer([&] { total = states_; });
    if (last == total) break;
  }
  EXPECT_EQ(last, 301);  // The first on connecting, then 300 broadcasts.
}

TEST(ConsoleQuery, FindsAParameterAnywhereInTheQueryAndNothingInThePath) {
  EXPECT_EQ(QueryParam("/tiles/1/2/3.png?vehicle=auv-2&v=7", "vehicle"), "auv-2");
  EXPECT_EQ(QueryParam("/tiles/1/2/3.png?v=7&vehicle=b", "vehicle"), "b");
  EXPECT_EQ(QueryParam("/ws?vehicle=", "vehicle"), "");
  EXPECT_EQ(QueryParam("/ws?vehicle", "vehicle"), "");
  EXPECT_EQ(QueryParam("/ws?vehicles=a", "vehicle"), std::nullopt);
  EXPECT_EQ(QueryParam("/vehicle=a", "vehicle"), std::nullopt);
  EXPECT_EQ(QueryParam("/ws", "vehicle"), std::nullopt);
}

// A station of two vehicles: each page and request gets the vehicle it names, the first when
// it names none, and a command can only reach the vehicle it was meant for.
class FleetConsoleServerTest : public ConsoleServerTest {
 protected:
  FleetConsoleServerTest() { vehicles_ = {"alpha", "bravo"}; }
};

TEST_F(FleetConsoleServerTest, EachRequestGetsTheVehicleItNamesAndAnUnknownOneIs404) {
  EXPECT_EQ(json::parse(Request(http::verb::get, "/api/state").body())["vehicle"], "alpha");
  EXPECT_EQ(json::parse(Request(http::verb::get, "/api/state?vehicle=bravo").body())["vehicle"],
            "bravo");
  EXPECT_EQ(Request(http::verb::get, "/tiles/3/1/2.png?vehicle=bravo&v=1").body()[0], 'b');
  EXPECT_EQ(Request(http::verb::get, "/tiles/3/1/2.png?v=1").body()[0], 'a');
  auto unknown = Request(http::verb::get, "/tiles/3/1/2.png?vehicle=charlie");
  EXPECT_EQ(unknown.result(), http::status::not_found);
  EXPECT_NE(unknown.body().find("no vehicle 'charlie'"), std::string::npos) << unknown.body();
  EXPECT_EQ(Request(http::verb::post, "/api/commands?vehicle=bravo",
                    R"({"kind": "set_range", "range_m": 30})")
                .result(),
            http::status::ok);
  EXPECT_EQ(Request(http::verb::post, "/api/commands?vehicle=charlie",
                    R"({"kind": "set_range", "range_m": 31})")
                .result(),
            http::status::not_found);
  // A command that names its vehicle goes to it; one that names another than its address is
  // refused.
  EXPECT_EQ(Request(http::verb::post, "/api/commands",
                    R"({"kind": "set_range", "range_m": 32, "vehicle": "bravo"})")
                .result(),
            http::status::ok);
  auto mismatch = Request(http::verb::post, "/api/commands?vehicle=alpha",
                          R"({"kind": "set_range", "range_m": 33, "vehicle": "bravo"})");
  EXPECT_EQ(mismatch.result(), http::status::bad_request);
  EXPECT_EQ(json::parse(mismatch.body())["error"],
            "the command names vehicle 'bravo', not 'alpha' it was sent to");
  OnServer([&] {
    EXPECT_EQ(commands_by_vehicle_["bravo"], (std::vector<double>{30, 32}));
    EXPECT_TRUE(commands_by_vehicle_["alpha"].empty());
    EXPECT_EQ(commands_by_vehicle_.count("charlie"), 0u);
  });
}

TEST_F(FleetConsoleServerTest, APageFollowsOneVehicleAndItsCommandsGoToTheOneTheyName) {
  asio::io_context io;
  auto open = [&](const std::string& target) {
    auto ws = std::make_unique<websocket::stream<tcp::socket>>(io);
    Handshake(*ws, target);
    ws->text(true);
    return ws;
  };
  beast::flat_buffer buffer;
  auto next = [&](websocket::stream<tcp::socket>& ws) {
    buffer.consume(buffer.size());
    ws.read(buffer);
    return json::parse(beast::buffers_to_string(buffer.data()));
  };
  auto a = open("/ws");
  auto b = open("/ws?vehicle=bravo");
  EXPECT_EQ(next(*a)["vehicle"], "alpha");
  EXPECT_EQ(next(*b)["vehicle"], "bravo");
  OnServer([&] { server_->Broadcast(); });
  EXPECT_EQ(next(*a)["vehicle"], "alpha");
  EXPECT_EQ(next(*b)["vehicle"], "bravo");

  // Page a switches to bravo; an unknown vehicle is an error and changes nothing.
  a->write(asio::buffer(std::string(R"({"op": "select", "vehicle": "charlie"})")));
  json error = next(*a);
  EXPECT_EQ(error["type"], "error");
  EXPECT_EQ(error["error"], "no vehicle 'charlie' at this station");
  a->write(asio::buffer(std::string(R"({"op": "select", "vehicle": "bravo"})")));
  EXPECT_EQ(next(*a)["vehicle"], "bravo");
  OnServer([&] { server_->Broadcast(); });
  EXPECT_EQ(next(*a)["vehicle"], "bravo");
  EXPECT_EQ(next(*b)["vehicle"], "bravo");

  // A command without a vehicle goes to the one the page follows; with one, to that one.
  a->write(asio::buffer(std::string(
      R"({"op": "command", "request_id": 1, "command": {"kind": "set_range", "range_m": 11}})")));
  EXPECT_EQ(next(*a)["ok"], true);
  a->write(asio::buffer(std::string(R"({"op": "command", "request_id": 2, "vehicle": "alpha",)"
                                    R"( "command": {"kind": "set_range", "range_m": 12}})")));
  EXPECT_EQ(next(*a)["ok"], true);
  a->write(asio::buffer(std::string(R"({"op": "command", "request_id": 3, "vehicle": "charlie",)"
                                    R"( "command": {"kind": "set_range", "range_m": 13}})")));
  json refused = next(*a);
  EXPECT_EQ(refused["ok"], false);
  EXPECT_EQ(refused["request_id"], 3);
  OnServer([&] {
    EXPECT_EQ(commands_by_vehicle_["bravo"], std::vector<double>{11});
    EXPECT_EQ(commands_by_vehicle_["alpha"], std::vector<double>{12});
    EXPECT_EQ(server_->stats().commands_refused, 1u);
  });
  a->close(websocket::close_code::normal);
  b->close(websocket::close_code::normal);
}

TEST(ConsoleServer, APortInUseIsAnErrorNamingIt) {
  asio::io_context io;
  ConsoleServer a(io, {}, {}), b(io, {}, {});
  ASSERT_OK(a.Listen("127.0.0.1", 0));
  const Status s = b.Listen("127.0.0.1", a.port());
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("127.0.0.1:" + std::to_string(a.port())), std::string::npos)
      << s.message();
  EXPECT_FALSE(b.Listen("not-an-address", 0).ok());
}

// The console's door (docs/security.md "The operator console"): the secret on every request,
// only its own Host and Origin, commands only as JSON, WebSocket keys that are keys.
TEST_F(ConsoleServerTest, ARequestWithoutTheSecretOrWithAWrongOneIs401AndReachesNothing) {
  auto bare = [&](http::verb verb, const std::string& target, const std::string& body = "") {
    auto req = Authorized(verb, target, body);
    req.erase(http::field::authorization);
    return req;
  };
  for (const char* target : {"/", "/api/state", "/tiles/3/1/2.png", "/console.js", "/nothing"}) {
    auto res = Send(bare(http::verb::get, target));
    EXPECT_EQ(res.result(), http::status::unauthorized) << target;
    EXPECT_NE(res.body().find("console_login_url"), std::string::npos) << res.body();
  }
  auto wrong = bare(http::verb::post, "/api/commands", R"({"kind": "set_range", "range_m": 30})");
  wrong.set(http::field::authorization, "Bearer " + std::string(64, 'a'));
  EXPECT_EQ(Send(wrong).result(), http::status::unauthorized);
  auto short_token = bare(http::verb::get, "/api/state");
  short_token.set(http::field::authorization, std::string("Bearer ") + (kSecret + 1));
  EXPECT_EQ(Send(short_token).result(), http::status::unauthorized);
  auto wrong_cookie = bare(http::verb::get, "/api/state");
  wrong_cookie.set(http::field::cookie,
                   "fls_console_" + std::to_string(port_) + "=" + std::string(64, '0'));
  EXPECT_EQ(Send(wrong_cookie).result(), http::status::unauthorized);
  // Another console's cookie (another port of this host) is not this one's.
  auto other_port = bare(http::verb::get, "/api/state");
  other_port.set(http::field::cookie, "fls_console_1=" + std::string(kSecret));
  EXPECT_EQ(Send(other_port).result(), http::status::unauthorized);
  EXPECT_EQ(Send(bare(http::verb::get, "/login?token=" + std::string(64, 'a'))).result(),
            http::status::unauthorized);
  EXPECT_EQ(Send(bare(http::verb::get, "/login")).result(), http::status::unauthorized);
  OnServer([&] {
    EXPECT_EQ(commands_, 0u);
    EXPECT_EQ(states_, 0);
    EXPECT_EQ(server_->stats().refused_unauthenticated, 11u);
  });
}

TEST_F(ConsoleServerTest, TheLoginUrlSetsACookieThatThenOpensThePageAndTheState) {
  auto login = Authorized(http::verb::get, "/login?token=" + std::string(kSecret));
  login.erase(http::field::authorization);
  auto res = Send(login);
  EXPECT_EQ(res.result(), http::status::see_other);
  EXPECT_EQ(res[http::field::location], "/");
  const std::string cookie(res[http::field::set_cookie]);
  const std::string pair = "fls_console_" + std::to_string(port_) + "=" + kSecret;
  EXPECT_EQ(cookie.rfind(pair + ";", 0), 0u) << cookie;
  EXPECT_NE(cookie.find("HttpOnly"), std::string::npos) << cookie;
  EXPECT_NE(cookie.find("SameSite=Strict"), std::string::npos) << cookie;
  EXPECT_NE(cookie.find("Path=/"), std::string::npos) << cookie;

  // As the browser then asks, with the cookie among others of the host.
  auto with_cookie = [&](const std::string& target) {
    auto req = Authorized(http::verb::get, target);
    req.erase(http::field::authorization);
    req.set(http::field::cookie, "theme=dark; " + pair + "; other=1");
    return Send(req);
  };
  auto page = with_cookie("/");
  EXPECT_EQ(page.result(), http::status::ok);
  EXPECT_NE(page.body().find("/leaflet/leaflet.js"), std::string::npos);
  auto state = with_cookie("/api/state");
  EXPECT_EQ(state.result(), http::status::ok);
  EXPECT_EQ(json::parse(state.body())["type"], "state");

  // The page's WebSocket with the cookie and the page's own Origin.
  asio::io_context io;
  websocket::stream<tcp::socket> ws(io);
  ws.next_layer().connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port_));
  ws.set_option(websocket::stream_base::decorator([&](websocket::request_type& req) {
    req.set(http::field::cookie, pair);
    req.set(http::field::origin, "http://" + host_);
  }));
  ws.handshake(host_, "/ws");
  beast::flat_buffer buffer;
  ws.read(buffer);
  EXPECT_EQ(json::parse(beast::buffers_to_string(buffer.data()))["type"], "state");
  ws.close(websocket::close_code::normal);

  // A login for one vehicle's page goes to that page; a name that is not one goes to "/".
  login.target("/login?token=" + std::string(kSecret) + "&vehicle=auv-2");
  EXPECT_EQ(Send(login)[http::field::location], "/?vehicle=auv-2");
  login.target("/login?vehicle=//evil.example&token=" + std::string(kSecret));
  EXPECT_EQ(Send(login)[http::field::location], "/");
}

TEST_F(ConsoleServerTest, ACrossOriginCommandIsRefused403AndTheVehicleGetsNothing) {
  const std::string body = R"({"kind": "set_range", "range_m": 11})";
  for (const char* origin : {"http://evil.example", "null", "https://127.0.0.1",
                             "http://127.0.0.1:1", "http://localhost.evil.example"}) {
    auto req = Authorized(http::verb::post, "/api/commands", body);
    req.set(http::field::origin, origin);
    EXPECT_EQ(Send(req).result(), http::status::forbidden) << origin;
  }
  OnServer([&] { EXPECT_EQ(commands_, 0u); });
  // The page's own Origin, by either of its loopback names.
  for (const std::string& origin :
       {"http://" + host_, "http://localhost:" + std::to_string(port_)}) {
    auto req = Authorized(http::verb::post, "/api/commands", body);
    req.set(http::field::origin, origin);
    EXPECT_EQ(Send(req).result(), http::status::ok) << origin;
  }
  OnServer([&] { EXPECT_EQ(commands_, 2u); });
}

TEST_F(ConsoleServerTest, ACommandThatIsNotSentAsJsonIsRefused415) {
  for (const char* type : {"text/plain", "application/x-www-form-urlencoded", "multipart/form-data",
                           "", "application/jsonp"}) {
    auto req =
        Authorized(http::verb::post, "/api/commands", R"({"kind": "set_range", "range_m": 1})");
    req.set(http::field::content_type, type);
    EXPECT_EQ(Send(req).result(), http::status::unsupported_media_type) << type;
  }
  OnServer([&] { EXPECT_EQ(commands_, 0u); });
  auto charset =
      Authorized(http::verb::post, "/api/commands", R"({"kind": "set_range", "range_m": 1})");
  charset.set(http::field::content_type, "Application/JSON; charset=utf-8");
  EXPECT_EQ(Send(charset).result(), http::status::ok);
}

TEST_F(ConsoleServerTest, AWebSocketUpgradeFromAnotherSiteWithoutTheSecretOrWithABadKeyIsRefused) {
  auto upgrade = [&](const std::string& key) {
    auto req = Authorized(http::verb::get, "/ws");
    req.set(http::field::connection, "Upgrade");
    req.set(http::field::upgrade, "websocket");
    req.set(http::field::sec_websocket_version, "13");
    req.set(http::field::sec_websocket_key, key);
    return req;
  };
  const std::string key = "dGhlIHNhbXBsZSBub25jZQ==";
  auto foreign = upgrade(key);
  foreign.set(http::field::origin, "http://evil.example");
  EXPECT_EQ(Send(foreign).result(), http::status::forbidden);
  auto anonymous = upgrade(key);
  anonymous.erase(http::field::authorization);
  EXPECT_EQ(Send(anonymous).result(), http::status::unauthorized);
  for (const char* bad : {"", "   ", "abc", "dGhlIHNhbXBsZSBub25jZQ", "!!!!!!!!!!!!!!!!!!!!!!=="}) {
    EXPECT_EQ(Send(upgrade(bad)).result(), http::status::bad_request) << "'" << bad << "'";
  }
  auto no_key = upgrade(key);
  no_key.erase(http::field::sec_websocket_key);
  EXPECT_EQ(Send(no_key).result(), http::status::bad_request);
  OnServer([&] {
    EXPECT_EQ(server_->websocket_clients(), 0u);
    EXPECT_EQ(server_->stats().websocket_sessions, 0u);
  });
}

TEST_F(ConsoleServerTest, ARequestNamingAnotherHostIsRefusedSoThatDnsRebindingReadsNothing) {
  for (const char* host :
       {"attacker.example", "attacker.example:80", "127.0.0.1", "", "127.0.0.1:1", "localhost"}) {
    auto req = Authorized(http::verb::get, "/api/state");
    req.set(http::field::host, host);
    auto res = Send(req);
    EXPECT_EQ(res.result(), http::status::misdirected_request) << "'" << host << "'";
    EXPECT_EQ(res.body().find("\"state\""), std::string::npos);
  }
  auto no_host = Authorized(http::verb::get, "/api/state");
  no_host.erase(http::field::host);
  EXPECT_EQ(Send(no_host).result(), http::status::misdirected_request);
  OnServer([&] { EXPECT_EQ(states_, 0); });
  for (const std::string& host :
       {host_, "localhost:" + std::to_string(port_), "LOCALHOST:" + std::to_string(port_),
        "[::1]:" + std::to_string(port_)}) {
    auto req = Authorized(http::verb::get, "/api/state");
    req.set(http::field::host, host);
    EXPECT_EQ(Send(req).result(), http::status::ok) << host;
  }
}

TEST_F(ConsoleServerTest, AOneVehicleStationRefusesACommandForAnotherVehicle) {
  EXPECT_EQ(Request(http::verb::post, "/api/commands?vehicle=ghost",
                    R"({"kind": "set_range", "range_m": 30})")
                .result(),
            http::status::not_found);
  EXPECT_EQ(Request(http::verb::post, "/api/commands",
                    R"({"kind": "set_range", "range_m": 30, "vehicle": "ghost"})")
                .result(),
            http::status::not_found);
  EXPECT_EQ(Request(http::verb::post, "/api/commands",
                    R"({"kind": "set_range", "range_m": 30, "vehicle": 7})")
                .result(),
            http::status::bad_request);
  asio::io_context io;
  websocket::stream<tcp::socket> ws(io);
  Handshake(ws);
  beast::flat_buffer buffer;
  auto next = [&] {
    buffer.consume(buffer.size());
    ws.read(buffer);
    return json::parse(beast::buffers_to_string(buffer.data()));
  };
  EXPECT_EQ(next()["type"], "state");
  ws.text(true);
  ws.write(asio::buffer(std::string(R"({"op": "command", "request_id": 1, "vehicle": "ghost",)"
                                    R"( "command": {"kind": "set_range", "range_m": 9}})")));
  json answer = next();
  EXPECT_EQ(answer["ok"], false);
  EXPECT_EQ(answer["error"], "no vehicle 'ghost' at this station");
  ws.write(asio::buffer(std::string(R"({"op": "command", "request_id": 2,)"
                                    R"( "command": {"kind": "set_range", "range_m": 9,)"
                                    R"( "vehicle": "ghost"}})")));
  EXPECT_EQ(next()["ok"], false);
  ws.write(asio::buffer(std::string(R"({"op": "command", "request_id": 3, "vehicle": 5,)"
                                    R"( "command": {"kind": "set_range", "range_m": 9}})")));
  EXPECT_EQ(next()["type"], "error");
  OnServer([&] { EXPECT_EQ(commands_, 0u); });
  ws.close(websocket::close_code::normal);
}

// Small caps, to overflow them: 4 HTTP connections, 2 pages.
class CappedConsoleServerTest : public ConsoleServerTest {
 protected:
  CappedConsoleServerTest() {
    max_http_ = 4;
    max_websockets_ = 2;
  }
};

TEST_F(CappedConsoleServerTest,
       IdleConnectionsBeyondTheCapCloseOldestFirstAndAFreshClientIsServed) {
  asio::io_context io;
  std::vector<std::unique_ptr<tcp::socket>> idle;
  for (int i = 0; i < 12; ++i) {
    idle.push_back(std::make_unique<tcp::socket>(io));
    idle.back()->connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port_));
  }
  // The first ones are closed for the newer: a read ends (EOF or reset), it does not block.
  for (int i = 0; i < 4; ++i) {
    char byte;
    beast::error_code ec;
    idle[i]->read_some(asio::buffer(&byte, 1), ec);
    EXPECT_TRUE(ec) << "idle connection " << i << " is still open";
  }
  auto res = Request(http::verb::get, "/api/state");
  EXPECT_EQ(res.result(), http::status::ok);
  OnServer([&] {
    EXPECT_LE(server_->http_connections(), 4u);
    EXPECT_GE(server_->stats().http_closed_idle, 9u);  // 13 came, at most 4 stay.
  });
}

TEST_F(CappedConsoleServerTest, PagesBeyondTheCapCloseTheOneIdleLongestAndANewPageOpens) {
  asio::io_context io;
  beast::flat_buffer buffer;
  std::vector<std::unique_ptr<websocket::stream<tcp::socket>>> pages;
  for (int i = 0; i < 4; ++i) {
    pages.push_back(std::make_unique<websocket::stream<tcp::socket>>(io));
    Handshake(*pages.back());
    buffer.consume(buffer.size());
    pages.back()->read(buffer);  // Its first state: the page is open.
    // Page 1 stays active: it asks for a state after each new page, so page 0 is older.
    if (i >= 1) {
      pages[1]->text(true);
      pages[1]->write(asio::buffer(std::string(R"({"op": "state"})")));
      buffer.consume(buffer.size());
      pages[1]->read(buffer);
    }
  }
  // Four opened, two fit: 0 (idle longest) went for 2, then 2 for 3; page 1 stayed.
  for (int i : {0, 2}) {
    beast::error_code ec;
    for (int n = 0; n < 5 && !ec; ++n) pages[i]->read(buffer, ec);  // Past states queued.
    EXPECT_TRUE(ec) << "page " << i << " is still open";
  }
  OnServer([&] {
    EXPECT_EQ(server_->websocket_clients(), 2u);
    EXPECT_EQ(server_->stats().websockets_closed_idle, 2u);
    server_->Broadcast();
  });
  for (int i : {1, 3}) {
    buffer.consume(buffer.size());
    beast::error_code ec;
    pages[i]->read(buffer, ec);
    EXPECT_FALSE(ec) << "page " << i << ": " << ec.message();
  }
}

TEST(AcceptBackoff, PausesFrom100MsDoublingTo1SAndStartsAgainAfterASuccess) {
  AcceptBackoff b;
  using std::chrono::milliseconds;
  EXPECT_EQ(b.Next(), milliseconds(100));
  EXPECT_EQ(b.Next(), milliseconds(200));
  EXPECT_EQ(b.Next(), milliseconds(400));
  EXPECT_EQ(b.Next(), milliseconds(800));
  EXPECT_EQ(b.Next(), milliseconds(1000));
  EXPECT_EQ(b.Next(), milliseconds(1000));
  b.Reset();
  EXPECT_EQ(b.Next(), milliseconds(100));
}

}  // namespace
}  // namespace fls::topside
