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
// A station with several vehicles (fleet.h) serves each one's state, tiles and commands: add
// ?vehicle=NAME to any of these (none: the first vehicle); a page's WebSocket follows one
// vehicle at a time. An unknown vehicle is answered 404 (HTTP) or an error (WebSocket).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "fls/common/asio.h"
#include "fls/common/status.h"
#include "fls/topside/console.h"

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
  // At most this many WebSocket pages at once; more are answered 503.
  static constexpr size_t kMaxWebSockets = 64;

  ConsoleServer(boost::asio::io_context& io, Handlers handlers);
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
  const ConsoleServerStats& stats() const;

  struct Core;  // Shared with the sessions (defined in console_server.cc).

 private:
  std::shared_ptr<Core> core_;
};

}  // namespace fls::topside
