// fls-bench load (issue 8, item 7): one fls-topside serving a fleet of vehicles, each through
// its own fls-link-sim and key, and console clients that do what the page does, with real
// processes over loopback.
//
// How each figure is measured:
//   per vehicle: partials sent (its fls-subsea's stats) against those the station blended for
//       it (fls-topside's stats, under vehicles.NAME), duplicates, its console command's
//       state, and whether the station saw the vehicle's mission complete. lost = sent -
//       received over the fleet; cross_talk counts vehicles whose station took more partials
//       than the vehicle sent (another's mosaic in its place).
//   clients: each opens the page's files (/, console.js, console.css, Leaflet), a WebSocket
//       following one vehicle (client i follows vehicle i mod N), and on a new mosaic version
//       (at most every 1.5 s, as the page) fetches the tiles that cover the mosaic at the zoom
//       that fits it in 4 x 4 tiles, as the page's fitBounds would. One client in ten is slow:
//       it reads a message every 2 s, so the server must replace states rather than queue them.
//       Reported: states, tiles (and any non-PNG answer), gaps between states for the others.
//   memory: fls-topside's resident set (VmRSS of /proc/PID/status) sampled every 200 ms: the
//       floor once it is listening and before any partial arrives, the median and peak
//       over the second half of the mission against the first half's peak (a bounded
//       station levels off: only the mosaics grow, by their cells), and VmHWM at the end.
#include <sys/stat.h>

#include <algorithm>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <cinttypes>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <regex>
#include <sstream>
#include <thread>

#include "fls/bench/suites.h"
#include "fls/common/files.h"
#include "fls/common/link/key_store.h"
#include "fls/demo/child_process.h"
#include "process_support.h"

namespace fls::bench {
namespace {

namespace fs = std::filesystem;
namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using demo::ChildProcess;
using nlohmann::json;
using std::chrono::milliseconds;
using SteadyClock = std::chrono::steady_clock;

constexpr double kStatsEveryS = 2.0;  // Mission time.

// A "Key:   123 kB" line of /proc/PID/status, in MB; 0 when the process is gone.
double ProcStatusMb(pid_t pid, const std::string& key) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) {
      return std::strtod(line.c_str() + key.size() + 1, nullptr) / 1024.0;
    }
  }
  return 0;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(std::ceil(p * v.size())) - 1)];
}

struct ClientFigures {
  uint64_t page_files = 0, page_failures = 0;
  uint64_t states = 0, tiles = 0, tile_failures = 0, reconnects = 0;
  bool command_sent = false, command_ok = false;
  std::string error;
  std::vector<double> gaps_s;  // Wall time between states.
};

// One console page, as console.js behaves: the page's files over HTTP, then the WebSocket of
// its vehicle; tiles over a keep-alive HTTP connection when the mosaic changes.
class ConsoleClient : public std::enable_shared_from_this<ConsoleClient> {
 public:
  // `token`: the console's secret, which the page gets as a cookie from the login URL.
  ConsoleClient(asio::io_context& io, tcp::endpoint server, std::string token, std::string vehicle,
                bool slow, std::optional<double> command_range_m)
      : server_(server),
        host_(server.address().to_string() + ":" + std::to_string(server.port())),
        token_(std::move(token)),
        vehicle_(std::move(vehicle)),
        slow_(slow),
        command_range_m_(command_range_m),
        http_(io),
        ws_(io),
        slow_timer_(io) {}

  void Start() {
    // As a browser opens the login URL: its answer sets the cookie, then the page loads.
    pending_gets_ = {
        "/login?token=" + token_, "/", "/console.js", "/console.css", "/leaflet/leaflet.js",
        "/leaflet/leaflet.css"};
    page_phase_ = true;
    http_.async_connect(server_, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return self->Fail("connect: " + ec.message());
      self->NextGet();
    });
  }

  void Close() {
    closed_ = true;
    beast::error_code ignored;
    slow_timer_.cancel();
    http_.socket().close(ignored);
    beast::get_lowest_layer(ws_).socket().close(ignored);
  }

  const ClientFigures& figures() const { return f_; }

 private:
  void Fail(const std::string& what) {
    if (!closed_ && f_.error.empty()) f_.error = what;
  }

  void NextGet() {
    if (pending_gets_.empty()) {
      getting_ = false;
      if (page_phase_) {
        page_phase_ = false;
        OpenWebSocket();
      }
      return;
    }
    getting_ = true;
    request_ = {http::verb::get, pending_gets_.front(), 11};
    request_.set(http::field::host, host_);
    if (!cookie_.empty()) request_.set(http::field::cookie, cookie_);
    request_.keep_alive(true);
    http::async_write(http_, request_, [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return self->Reconnect("http write: " + ec.message());
      self->response_ = {};
      http::async_read(self->http_, self->http_buffer_, self->response_,
                       [self](beast::error_code ec, size_t) { self->OnResponse(ec); });
    });
  }

  // The server closes a keep-alive connection idle for 30 s, as a browser's would be: the
  // page's next tile opens another (a few times at most).
  void Reconnect(const std::string& what) {
    if (closed_) return;
    if (page_phase_ || ++f_.reconnects > 5) return Fail(what);
    beast::error_code ignored;
    http_.socket().close(ignored);
    http_buffer_.consume(http_buffer_.size());
    http_.async_connect(server_, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return self->Fail("reconnect: " + ec.message());
      self->NextGet();
    });
  }

  void OnResponse(beast::error_code ec) {
    if (ec) return Reconnect("http read: " + ec.message());
    const std::string target = pending_gets_.front();
    pending_gets_.pop_front();
    bool ok = response_.result() == http::status::ok;
    if (target.rfind("/login?", 0) == 0) {
      const std::string set_cookie(response_[http::field::set_cookie]);
      cookie_ = set_cookie.substr(0, set_cookie.find(';'));
      ok = response_.result() == http::status::see_other && !cookie_.empty();
    }
    if (page_phase_) {
      ++(ok ? f_.page_files : f_.page_failures);
    } else {
      const std::string& body = response_.body();
      const bool png = ok && body.size() > 8 && body.compare(1, 3, "PNG") == 0;
      ++(png ? f_.tiles : f_.tile_failures);
    }
    NextGet();
  }

  void OpenWebSocket() {
    if (slow_) {
      // A laptop on a poor deck Wi-Fi: a small receive window, read every 2 s, so that the
      // station's states pile up at its end (where it must replace, not queue, them).
      beast::error_code ec;
      auto& socket = beast::get_lowest_layer(ws_).socket();
      socket.open(tcp::v4(), ec);
      if (!ec) socket.set_option(asio::socket_base::receive_buffer_size(4096), ec);
      if (ec) return Fail("ws socket: " + ec.message());
    }
    beast::get_lowest_layer(ws_).async_connect(
        server_, [self = shared_from_this()](beast::error_code ec) {
          if (ec) return self->Fail("ws connect: " + ec.message());
          // A browser's upgrade: the cookie and the page's Origin.
          self->ws_.set_option(websocket::stream_base::decorator(
              [cookie = self->cookie_, host = self->host_](websocket::request_type& req) {
                req.set(http::field::cookie, cookie);
                req.set(http::field::origin, "http://" + host);
              }));
          self->ws_.async_handshake(self->host_, "/ws?vehicle=" + self->vehicle_,
                                    [self](beast::error_code ec) {
                                      if (ec) return self->Fail("ws handshake: " + ec.message());
                                      self->Read();
                                    });
        });
  }

  void Read() {
    ws_.async_read(ws_buffer_, [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) {
        if (ec != websocket::error::closed) self->Fail("ws read: " + ec.message());
        return;
      }
      const std::string text = beast::buffers_to_string(self->ws_buffer_.data());
      self->ws_buffer_.consume(self->ws_buffer_.size());
      self->OnMessage(text);
      if (self->slow_) {
        self->slow_timer_.expires_after(std::chrono::seconds(2));
        self->slow_timer_.async_wait([self](beast::error_code ec) {
          if (!ec) self->Read();
        });
      } else {
        self->Read();
      }
    });
  }

  void OnMessage(const std::string& text) {
    const json m = json::parse(text, nullptr, false);
    if (!m.is_object()) return Fail("a message that is not JSON");
    const std::string type = m.value("type", "");
    if (type == "command_result") {
      f_.command_ok = m.value("ok", false);
      if (!f_.command_ok) Fail("command refused: " + m.value("error", std::string()));
      return;
    }
    if (type != "state") return Fail("unexpected " + type + ": " + m.value("error", ""));
    if (m.value("vehicle_name", "") != vehicle_) {
      return Fail("a state of '" + m.value("vehicle_name", "") + "' on " + vehicle_ + "'s page");
    }
    const auto now = SteadyClock::now();
    if (f_.states > 0) f_.gaps_s.push_back(std::chrono::duration<double>(now - last_).count());
    last_ = now;
    ++f_.states;
    const json& mosaic = m["mosaic"];
    if (!mosaic.is_object()) return;
    if (command_range_m_ && !f_.command_sent) {
      f_.command_sent = true;
      json c = {{"op", "command"},
                {"request_id", 1},
                {"vehicle", vehicle_},
                {"command", {{"kind", "set_range"}, {"range_m", *command_range_m_}}}};
      command_text_ = c.dump();
      ws_.text(true);
      // The only write on this socket, once.
      ws_.async_write(asio::buffer(command_text_),
                      [self = shared_from_this()](beast::error_code ec, size_t) {
                        if (ec) self->Fail("ws write: " + ec.message());
                      });
    }
    const uint64_t version = mosaic.value("version", uint64_t{0});
    if (version == version_ || getting_ || now - last_tiles_ < milliseconds(1500)) return;
    version_ = version;
    last_tiles_ = now;
    const json& b = mosaic["bounds"];
    const double x0 = b.value("x0", 0.0), x1 = b.value("x1", 0.0);
    const double y0 = b.value("y0", 0.0), y1 = b.value("y1", 0.0);
    // The finest zoom at which the mosaic fits in 4 x 4 tiles (y grows south in tiles).
    for (int z = 2; z >= -6; --z) {
      const double size = 256.0 * std::ldexp(1.0, -z);
      const int64_t tx0 = static_cast<int64_t>(std::floor(x0 / size));
      const int64_t tx1 = static_cast<int64_t>(std::floor(x1 / size));
      const int64_t ty0 = static_cast<int64_t>(std::floor(-y1 / size));
      const int64_t ty1 = static_cast<int64_t>(std::floor(-y0 / size));
      if ((tx1 - tx0 + 1) * (ty1 - ty0 + 1) > 16 && z > -6) continue;
      for (int64_t ty = ty0; ty <= ty1; ++ty) {
        for (int64_t tx = tx0; tx <= tx1; ++tx) {
          pending_gets_.push_back("/tiles/" + std::to_string(z) + "/" + std::to_string(tx) + "/" +
                                  std::to_string(ty) + ".png?vehicle=" + vehicle_ +
                                  "&v=" + std::to_string(version));
        }
      }
      break;
    }
    NextGet();
  }

  tcp::endpoint server_;
  std::string host_;  // "127.0.0.1:PORT", as a browser names the console.
  std::string token_;
  std::string cookie_;  // "fls_console_PORT=SECRET", from the login.
  std::string vehicle_;
  bool slow_;
  std::optional<double> command_range_m_;
  beast::tcp_stream http_;
  websocket::stream<beast::tcp_stream> ws_;
  asio::steady_timer slow_timer_;
  beast::flat_buffer http_buffer_, ws_buffer_;
  http::request<http::empty_body> request_;
  http::response<http::string_body> response_;
  std::deque<std::string> pending_gets_;
  bool page_phase_ = false, getting_ = false, closed_ = false;
  uint64_t version_ = 0;
  SteadyClock::time_point last_{}, last_tiles_{};
  std::string command_text_;
  ClientFigures f_;
};

std::string LinkSimConfig(const LoadOptions& o, unsigned subsea_port, unsigned topside_port,
                          const std::string& stats, uint64_t seed) {
  std::ostringstream c;
  c << "subsea_port: " << subsea_port << "\ntopside_port: " << topside_port << "\nmodem: \""
    << o.modem << "\"\nwarp: " << o.warp << "\nseed: " << seed << "\nstats_json: \"" << stats
    << "\"\nlive_stats_interval_s: 0\n";
  if (o.loss > 0) c << "impairments { loss_probability: " << o.loss << " }\n";
  return c.str();
}

}  // namespace

Result<json> RunLoadBench(const LoadOptions& o) {
  const bool temporary = o.work_dir.empty();
  const std::string work =
      temporary ? (fs::temp_directory_path() / ("fls-load-" + std::to_string(::getpid()))).string()
                : o.work_dir;
  std::error_code ec;
  fs::remove_all(work, ec);
  fs::create_directories(work + "/logs", ec);
  fs::create_directories(work + "/keys", ec);
  if (ec) return Status::IoError(work + ": " + ec.message());
  const std::string logs = work + "/logs/";
  std::printf(
      "load: one fls-topside, %d vehicles (%d pings each at %.1f Hz, each its own fls-link-sim "
      "%s, %.0f %% loss, and key), %d console clients (one in ten slow), warp %.0f\n",
      o.vehicles, o.frames, o.ping_rate_hz, o.modem.c_str(), 100 * o.loss, o.clients, o.warp);

  struct Vehicle {
    std::string name, key, stats, link_stats, log;
    unsigned subsea_port = 0, topside_port = 0;
    std::optional<ChildProcess> subsea, link;
  };
  std::vector<Vehicle> fleet(static_cast<size_t>(o.vehicles));
  std::vector<std::string> topside_args;
  for (int i = 0; i < o.vehicles; ++i) {
    Vehicle& v = fleet[static_cast<size_t>(i)];
    v.name = "auv-" + std::to_string(i + 1);
    v.key = work + "/keys/" + v.name + ".key";
    if (auto k = link::CreateKeyFile(v.key); !k.ok()) return k.status();
    auto sp = FreePort(), tp = FreePort();
    if (!sp.ok()) return sp.status();
    if (!tp.ok()) return tp.status();
    v.subsea_port = *sp;
    v.topside_port = *tp;
    v.stats = logs + v.name + ".subsea.json";
    v.link_stats = logs + v.name + ".link.json";
    v.log = logs + v.name + ".subsea.log";
    topside_args.push_back("--vehicle");
    topside_args.push_back(v.name + "=127.0.0.1:" + std::to_string(v.topside_port) +
                           ",key=" + v.key);
  }
  const double mission_s = o.frames / o.ping_rate_hz;
  const std::string topside_stats = logs + "topside.json";
  for (const std::string& a :
       {std::string("--out"), work + "/out", std::string("--exit-when-complete"),
        std::string("--serve-after-complete"), std::string("--memory-budget-mb"),
        Fmt(o.memory_budget_mb), std::string("--max-runtime-s"), Fmt(mission_s * 10 + 1200),
        std::string("--warp"), Fmt(o.warp), std::string("--stats-json"), topside_stats,
        std::string("--stats-every"), Fmt(kStatsEveryS), std::string("--serve"),
        std::string("0")}) {
    topside_args.push_back(a);
  }
  const auto t0 = SteadyClock::now();
  auto topside = ChildProcess::Start(o.bin_dir + "/fls-topside", topside_args, logs + "topside.out",
                                     logs + "topside.log");
  if (!topside.ok()) return topside.status();
  auto console_address = demo::ReadConsole(logs + "topside.out", *topside);
  if (!console_address.ok()) return console_address.status();
  const std::string& url = console_address->url;
  std::smatch m;
  if (!std::regex_search(url, m, std::regex(":([0-9]+)/"))) {
    return Status::Unavailable("console url " + url);
  }
  const tcp::endpoint console(asio::ip::make_address("127.0.0.1"),
                              static_cast<uint16_t>(std::stoi(m[1].str())));
  const pid_t topside_pid = topside->pid();
  const double rss_listening_mb = ProcStatusMb(topside_pid, "VmRSS");

  // The vehicles: each fls-subsea, then its fls-link-sim once it is ready (its simulator takes
  // seconds to build the seabed, which the link's warped clock would otherwise count).
  for (size_t i = 0; i < fleet.size(); ++i) {
    Vehicle& v = fleet[i];
    auto subsea =
        ChildProcess::Start(o.bin_dir + "/fls-subsea",
                            {"--link",           "127.0.0.1:" + std::to_string(v.subsea_port),
                             "--vehicle-id",     std::to_string(i + 1),
                             "--frames",         std::to_string(o.frames),
                             "--seed",           std::to_string(o.seed + i),
                             "--scenario",       "transect",
                             "--cell-m",         Fmt(o.cell_m),
                             "--ping-rate-hz",   Fmt(o.ping_rate_hz),
                             "--partial-every",  std::to_string(o.partial_every),
                             "--send-threshold", "0",
                             "--warp",           Fmt(o.warp),
                             "--stats-json",     v.stats,
                             "--stats-every",    Fmt(kStatsEveryS),
                             "--state-dir",      work + "/" + v.name + ".state",
                             "--key-file",       v.key},
                            logs + v.name + ".subsea.out", v.log);
    if (!subsea.ok()) return subsea.status();
    v.subsea.emplace(std::move(subsea).value());
  }
  for (size_t i = 0; i < fleet.size(); ++i) {
    Vehicle& v = fleet[i];
    if (Status s = WaitForLine(v.log, "link: authenticated", *v.subsea, std::chrono::seconds(120));
        !s.ok())
      return s;
    const std::string config = work + "/" + v.name + ".link.pb.txt";
    if (Status s = WriteFileAtomic(config, LinkSimConfig(o, v.subsea_port, v.topside_port,
                                                         v.link_stats, o.seed + 100 + i));
        !s.ok()) {
      return s;
    }
    auto link = ChildProcess::Start(o.bin_dir + "/fls-link-sim", {"--config", config},
                                    logs + v.name + ".link.out", logs + v.name + ".link.log");
    if (!link.ok()) return link.status();
    v.link.emplace(std::move(link).value());
  }
  const auto t_started = SteadyClock::now();

  // The console clients, on a thread of their own.
  asio::io_context io;
  std::vector<std::shared_ptr<ConsoleClient>> clients;
  for (int i = 0; i < o.clients; ++i) {
    const size_t vehicle = static_cast<size_t>(i) % fleet.size();
    const bool slow = i % 10 == 9;
    // The first page of each vehicle sends it one command (a range it already has).
    std::optional<double> command;
    if (static_cast<size_t>(i) < fleet.size()) command = 40.0;
    clients.push_back(std::make_shared<ConsoleClient>(io, console, console_address->token,
                                                      fleet[vehicle].name, slow, command));
  }
  for (auto& c : clients) c->Start();
  auto work_guard = asio::make_work_guard(io);
  std::thread client_thread([&] { io.run(); });

  // Memory, while the mission runs.
  struct Sample {
    double t_s, rss_mb;
  };
  std::vector<Sample> samples;
  std::optional<int> code;
  std::string failure;
  // The station says so once every vehicle is complete, and keeps serving the pages until
  // it is stopped (so that no page sees the server go away before the figures are taken).
  bool complete = false;
  const auto deadline = t_started + std::chrono::seconds(static_cast<int64_t>(o.timeout_s));
  auto last_sample = SteadyClock::now() - milliseconds(1000);
  double hwm_mb = 0;
  while (SteadyClock::now() < deadline) {
    if (SteadyClock::now() - last_sample >= milliseconds(200)) {
      last_sample = SteadyClock::now();
      const double rss = ProcStatusMb(topside_pid, "VmRSS");
      hwm_mb = std::max(hwm_mb, ProcStatusMb(topside_pid, "VmHWM"));
      if (rss > 0) {
        samples.push_back(
            {std::chrono::duration<double>(SteadyClock::now() - t_started).count(), rss});
      }
      complete =
          ReadTextOrEmpty(logs + "topside.log").find("mission complete; the console stays up") !=
          std::string::npos;
      if (complete) break;
    }
    if ((code = topside->Poll())) {
      failure = "fls-topside exited early with " + std::to_string(*code);
      break;
    }
    for (Vehicle& v : fleet) {
      for (ChildProcess* p : {&*v.subsea, &*v.link}) {
        if (auto c = p->Poll()) {
          failure = v.name + "'s " + p->name() + " exited early with " + std::to_string(*c);
        }
      }
    }
    if (!failure.empty()) break;
    std::this_thread::sleep_for(milliseconds(20));
  }
  const double wall_s = std::chrono::duration<double>(SteadyClock::now() - t_started).count();
  asio::post(io, [&] {
    for (auto& c : clients) c->Close();
    work_guard.reset();
  });
  client_thread.join();
  for (Vehicle& v : fleet) {
    v.subsea->Stop(milliseconds(5000));
    v.link->Stop(milliseconds(5000));
  }
  if (!code) code = topside->Stop(milliseconds(5000));  // Its last stats on the way out.
  if (!failure.empty()) return Status::Unavailable(failure + " (see " + logs + ")");
  if (!complete) {
    return Status::Unavailable("the fleet's mission did not complete within " + Fmt(o.timeout_s) +
                               " s (see " + logs + ")");
  }
  if (*code != 0) {
    return Status::Unavailable("fls-topside exited with " + std::to_string(*code) +
                               " on SIGTERM (see " + logs + ")");
  }

  // The vehicles.
  const json t = ReadJsonOrEmpty(topside_stats);
  json vehicles = json::array();
  uint64_t sent_total = 0, received_total = 0, duplicates = 0, lost = 0, cross_talk = 0;
  uint64_t commands_executed = 0, vehicles_complete = 0;
  for (const Vehicle& v : fleet) {
    const json s = ReadJsonOrEmpty(v.stats);
    const json& at =
        t.contains("vehicles") ? t["vehicles"].value(v.name, json::object()) : json::object();
    const uint64_t sent = Num(s, {"partial_mosaics_sent"});
    const uint64_t received = Num(at, {"partial_mosaics_received"});
    std::string command_state = "none";
    if (at.contains("commands") && at["commands"].is_array()) {
      for (const auto& c : at["commands"]) {
        if (c.value("kind", "") == "set_range") command_state = c.value("state", "");
      }
    }
    sent_total += sent;
    received_total += received;
    duplicates += Num(at, {"partial_mosaics_duplicate"});
    lost += sent > received ? sent - received : 0;
    cross_talk += received > sent ? 1 : 0;
    commands_executed += command_state == "executed" ? 1 : 0;
    vehicles_complete += at.value("complete", false) ? 1 : 0;
    vehicles.push_back(
        {{"name", v.name},
         {"partials_sent", sent},
         {"partials_received", received},
         {"duplicates", Num(at, {"partial_mosaics_duplicate"})},
         {"detections", Num(at, {"detections_topside"})},
         {"bytes_received", Num(at, {"bytes_received"})},
         {"command", command_state},
         {"complete", at.value("complete", false)},
         {"refused_forged", Num(at, {"link", "security", "refused_forged"})},
         {"mosaic_cells", Num(at, {"mosaic", "width_cells"}) * Num(at, {"mosaic", "height_cells"})},
         {"mosaic_memory_bytes", Num(at, {"mosaic", "memory_bytes"})},
         {"spilled_tiles", Num(at, {"mosaic", "spilled_tiles"})}});
  }

  // The clients.
  uint64_t states = 0, tiles = 0, tile_failures = 0, page_failures = 0, client_errors = 0;
  uint64_t reconnects = 0;
  uint64_t min_states = UINT64_MAX, slow_states = 0;
  std::vector<double> gaps;
  std::vector<std::string> errors;
  for (size_t i = 0; i < clients.size(); ++i) {
    const ClientFigures& f = clients[i]->figures();
    states += f.states;
    tiles += f.tiles;
    tile_failures += f.tile_failures;
    reconnects += f.reconnects;
    page_failures += f.page_failures + (f.page_files == 6 ? 0 : 1);  // The login and 5 files.
    if (!f.error.empty()) {
      ++client_errors;
      if (errors.size() < 5) errors.push_back("client " + std::to_string(i + 1) + ": " + f.error);
    }
    if (i % 10 == 9) {
      slow_states += f.states;
    } else {
      min_states = std::min(min_states, f.states);
      gaps.insert(gaps.end(), f.gaps_s.begin(), f.gaps_s.end());
    }
  }
  if (min_states == UINT64_MAX) min_states = 0;

  // Memory: the first half of the mission against the second.
  double first_half_peak = 0, second_half_peak = 0;
  std::vector<double> second_half;
  for (const Sample& s : samples) {
    if (s.t_s < wall_s / 2) {
      first_half_peak = std::max(first_half_peak, s.rss_mb);
    } else {
      second_half_peak = std::max(second_half_peak, s.rss_mb);
      second_half.push_back(s.rss_mb);
    }
  }
  const json& cs = t.value("console", json::object());
  json out = {{"vehicles", o.vehicles},
              {"clients", o.clients},
              {"partials_sent", sent_total},
              {"partials_received", received_total},
              {"lost", lost},
              {"duplicates", duplicates},
              {"cross_talk", cross_talk},
              {"vehicles_complete", vehicles_complete},
              {"commands_executed", commands_executed},
              {"by_vehicle", vehicles},
              {"states_received", states},
              {"states_min_per_client", min_states},
              {"states_slow_clients", slow_states},
              {"state_gap_s_median", Median(gaps)},
              {"state_gap_s_p95", Percentile(gaps, 0.95)},
              {"tiles_fetched", tiles},
              {"tile_failures", tile_failures},
              {"http_reconnects", reconnects},
              {"page_failures", page_failures},
              {"client_errors", client_errors},
              {"client_error_examples", errors},
              {"console",
               {{"websocket_sessions", Num(cs, {"websocket_sessions"})},
                {"states_sent", Num(cs, {"states_sent"})},
                {"states_replaced", Num(cs, {"states_replaced"})},
                {"tiles_served", Num(cs, {"tiles_served"})},
                {"bad_requests", Num(cs, {"bad_requests"})}}},
              {"memory_budget_mb", o.memory_budget_mb},
              {"rss_mb_listening", rss_listening_mb},
              {"rss_mb_first_half_peak", first_half_peak},
              {"rss_mb_second_half_median", Median(second_half)},
              {"rss_mb_second_half_peak", second_half_peak},
              {"peak_rss_mb", hwm_mb},
              {"rss_samples", samples.size()},
              {"mission_s", mission_s},
              {"wall_s", wall_s},
              {"startup_wall_s", std::chrono::duration<double>(t_started - t0).count()},
              {"work_dir", temporary ? "" : work}};
  std::printf("  partials: %" PRIu64 " sent, %" PRIu64 " received, %" PRIu64 " lost, %" PRIu64
              " duplicates, %" PRIu64 " vehicles with another's; %" PRIu64
              " of %d complete, %" PRIu64 " commands executed\n",
              sent_total, received_total, lost, duplicates, cross_talk, vehicles_complete,
              o.vehicles, commands_executed);
  std::printf("  clients: %" PRIu64 " states (at least %" PRIu64 " per page, slow pages %" PRIu64
              "; gap median %.2f s, p95 %.2f s), %" PRIu64 " tiles, %" PRIu64 " failures, %" PRIu64
              " client errors; server replaced %" PRIu64 " states\n",
              states, min_states, slow_states, Median(gaps), Percentile(gaps, 0.95), tiles,
              tile_failures + page_failures, client_errors, Num(cs, {"states_replaced"}));
  for (const auto& e : errors) std::printf("    %s\n", e.c_str());
  std::printf(
      "  fls-topside memory: %.1f MB listening, peak %.1f MB in the first half, %.1f MB "
      "(median) / %.1f MB (peak) in the second; VmHWM %.1f MB\n",
      rss_listening_mb, first_half_peak, Median(second_half), second_half_peak, hwm_mb);
  std::printf("  wall: %.1f s (+ %.1f s starting the vehicles)\n", wall_s,
              out["startup_wall_s"].get<double>());
  if (temporary) fs::remove_all(work, ec);
  return out;
}

}  // namespace fls::bench
