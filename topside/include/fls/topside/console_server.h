// The operator console's web server (Boost.Beast): the page and Leaflet compiled into the
// binary, the global mosaic as map tiles, the state as JSON, and a WebSocket that pushes the
// state to every page and takes the operator's commands. Runs on the caller's io_context (one
// thread, the station's), so the handlers may touch the station directly. Each WebSocket has
// one write in flight; a page that reads slower than the state comes gets the newest state
// only (older ones still queued are replaced), so a slow laptop never grows the server's memory.
//
//   GET  /, /console.js, /console.css, /leaflet/leaflet.js, /leaflet/leaflet.css
//   GET  /tiles/{z}/{x}/{y}.png       the mosaic (console.h: RenderTile)
//   GET  /api/state                   the state message (console.h: ConsoleState)
//   POST /api/commands                a command (console.h: CommandFromConsole) -> {"ok", "id"}
//   GET  /ws                          WebSocket: server -> page {"type": "state", ...};
//                                     page -> server {"op": "command", "request_id", "command"}
//                                     answered {"type": "command_result", "request_id", "ok",
//                                     "id" | "error"}, and {"op": "state"} for a state now,
//                                     {"op": "select", "vehicle"} to follow another vehicle.
//   GET  /login?token=SECRET          sets the cookie that lets a browser in, then 303 to /
// A station with several vehicles (fleet.h) serves each one's state, tiles and commands: add
// ?vehicle=NAME to any of these (none: the first vehicle); a page's WebSocket follows one
// vehicle at a time. An unknown vehicle is answered 404 (HTTP) or an error (WebSocket), by a
// one-vehicle station too.
// Every request passes ConsoleGate first (console_access.h: the secret, Host, Origin, the
// Content-Type of commands). At most max_http_connections HTTP connections and
// max_websockets pages are open; one more closes the one idle longest. Accept errors (out of
// file descriptors) pause accepting, 100 ms doubling to 1 s, logged once per 10 s.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "fls/common/asio.h"
#include "fls/common/log.h"
#include "fls/common/status.h"
#include "fls/topside/console.h"
#include "fls/topside/console_access.h"

namespace fls::topside {

struct ConsoleServerStats {
  uint64_t http_requests = 0;
  uint64_t tiles_served = 0;
  uint64_t websocket_sessions = 0;  // Opened so far.
  uint64_t states_sent = 0;
  uint64_t states_replaced = 0;  // Dropped for a newer one before a slow page read them.
  uint64_t commands_accepted = 0;
  uint64_t commands_refused = 0;
  uint64_t bad_requests = 0;
  uint64_t refused_unauthenticated = 0;  // 401: no secret, or a wrong one.
  uint64_t refused_foreign = 0;          // 421 or 403: another Host or Origin.
  uint64_t http_closed_idle = 0;         // Closed for a newer one over the cap.
  uint64_t websockets_closed_idle = 0;   // Likewise.
  uint64_t accept_errors = 0;            // E.g. EMFILE; each pauses accepting.
};

// The pause before accepting again after an accept error that closing an idle connection
// cannot fix (EMFILE with none idle, ENFILE, ENOBUFS...): 100 ms, doubling to 1 s while the
// errors go on; a good accept resets it. Without it the acceptor, still readable, fails again
// at once, for ever.
class AcceptBackoff {
 public:
  static constexpr std::chrono::milliseconds kFirst{100};
  static constexpr std::chrono::milliseconds kMax{1000};
  std::chrono::milliseconds Next();  // After an error.
  void Reset() { pause_ = std::chrono::milliseconds(0); }

 private:
  std::chrono::milliseconds pause_{0};
};

struct ConsoleServerOptions {
  std::string secret;  // LoadOrCreateConsoleSecret's 64 hex digits.
  // Caps (config.proto: console_max_http_connections, console_max_websockets). Listen lowers
  // the HTTP cap, saying so, when the two with the station's own files would not fit under
  // the open-file limit (RLIMIT_NOFILE).
  size_t max_http_connections = 256;
  size_t max_websockets = 64;
};

class ConsoleServer {
 public:
  // Each handler gets the vehicle's name, one of `vehicles` (the first when a request names
  // none); with `vehicles` empty there is one vehicle and its name is "".
  struct Handlers {
    std::function<nlohmann::json(const std::string& vehicle)> state;  // The state message now.
    // A command from a page; the id queued, or why not.
    std::function<Result<uint64_t>(const std::string& vehicle, const nlohmann::json& command)>
        command;
    // A tile, PNG-encoded.
    std::function<std::vector<unsigned char>(const std::string& vehicle, TileKey)> tile_png;
    std::vector<std::string> vehicles;
  };
  ConsoleServer(boost::asio::io_context& io, Handlers handlers, ConsoleServerOptions options);
  ~ConsoleServer();
  ConsoleServer(const ConsoleServer&) = delete;
  ConsoleServer& operator=(const ConsoleServer&) = delete;

  // Listens on `address`:`port` (port 0: any free one, see port()). IoError naming the address
  // and port (e.g. in use) when it cannot.
  Status Listen(const std::string& address, uint16_t port);
  uint16_t port() const;
  // Sends the state to every open WebSocket page (built once, shared).
  void Broadcast();
  // Stops accepting and closes every connection.
  void Stop();
  size_t websocket_clients() const;
  size_t http_connections() const;  // Open, not yet upgraded.
  const ConsoleServerStats& stats() const;

  struct Core;  // Shared with the sessions (defined in console_server.cc).

 private:
  std::shared_ptr<Core> core_;
};

}  // namespace fls::topside
