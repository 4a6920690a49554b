#include "fls/topside/console_server.h"

#include <sys/resource.h>

#include <algorithm>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <cerrno>
#include <chrono>
#include <deque>
#include <map>

#include "fls/common/log.h"

namespace fls::topside {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using nlohmann::json;

namespace {

constexpr size_t kMaxWebSocketMessage = 64 * 1024;  // From a page.
constexpr auto kHttpTimeout = std::chrono::seconds(30);
constexpr double kAcceptLogEveryS = 10.0;  // One line per this, at most.
// Descriptors kept for the station itself (its state files, exports, links, the log) when the
// console's caps are fitted under RLIMIT_NOFILE.
constexpr size_t kReservedDescriptors = 64;

}  // namespace

class WebSocketSession;
class HttpSession;

struct ConsoleServer::Core : std::enable_shared_from_this<ConsoleServer::Core> {
  Core(asio::io_context& io, Handlers h, ConsoleServerOptions o)
      : io(io), acceptor(io), accept_timer(io), handlers(std::move(h)), options(std::move(o)) {}
  asio::io_context& io;
  tcp::acceptor acceptor;
  asio::steady_timer accept_timer;
  Handlers handlers;
  ConsoleServerOptions options;
  std::optional<ConsoleGate> gate;  // Set by Listen, once the port is known.
  ConsoleServerStats stats;
  std::vector<std::weak_ptr<WebSocketSession>> sockets;
  std::vector<std::weak_ptr<HttpSession>> http_sessions;
  uint64_t activity = 0;  // A clock of events: a larger value was more recent.
  AcceptBackoff accept_backoff;
  LogLimiter accept_log{kAcceptLogEveryS};
  bool stopped = false;

  // Closes the idle connections seen longest ago while options.max_http_connections or more
  // are open; false when every one is busy (writing a response).
  bool MakeRoomForHttp();
  bool CloseOldestIdleHttp();  // False when none is idle.
  void MakeRoomForWebSocket();
  void OnAccepted(tcp::socket socket);
  // The pause before the next accept: none when closing an idle connection made room.
  std::chrono::milliseconds OnAcceptError(const beast::error_code& ec);

  // The vehicle a request names, or the first with none; nullopt for one the station lacks.
  std::optional<std::string> Vehicle(const std::optional<std::string>& asked) const {
    if (!asked || asked->empty()) {
      return handlers.vehicles.empty() ? std::string() : handlers.vehicles.front();
    }
    for (const auto& v : handlers.vehicles) {
      if (v == *asked) return v;
    }
    return std::nullopt;
  }
  static std::string NoSuchVehicle(const std::string& name) {
    return "no vehicle '" + name + "' at this station";
  }

  size_t OpenWebSockets() {
    std::erase_if(sockets, [](const auto& w) { return w.expired(); });
    return sockets.size();
  }

  // A command from a page for `vehicle` (one of the station's), as the JSON answer. A command
  // that names a vehicle itself must name this one.
  json Command(const std::string& vehicle, const json& command) {
    if (command.is_object() && command.contains("vehicle") &&
        !(command["vehicle"].is_string() && command["vehicle"].get<std::string>() == vehicle)) {
      ++stats.commands_refused;
      const json& v = command["vehicle"];
      std::string why = "a command's \"vehicle\" must be a name";
      if (v.is_string()) {
        const std::string named = v.get<std::string>();
        why = Vehicle(named) ? "the command names vehicle '" + named + "', not '" + vehicle +
                                   "' it was sent to"
                             : NoSuchVehicle(named);
      }
      return {{"ok", false}, {"error", why}};
    }
    auto id = handlers.command(vehicle, command);
    if (!id.ok()) {
      ++stats.commands_refused;
      return {{"ok", false}, {"error", id.status().message()}};
    }
    ++stats.commands_accepted;
    return {{"ok", true}, {"id", *id}};
  }
};

// One page's WebSocket: reads commands, writes states and answers, one write in flight.
class WebSocketSession : public std::enable_shared_from_this<WebSocketSession> {
 public:
  WebSocketSession(std::shared_ptr<ConsoleServer::Core> core, tcp::socket socket,
                   std::string vehicle)
      : core_(std::move(core)), ws_(std::move(socket)), vehicle_(std::move(vehicle)) {}

  void Accept(http::request<http::string_body> request) {
    last_active_ = ++core_->activity;
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.read_message_max(kMaxWebSocketMessage);
    ws_.async_accept(request, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return;
      self->open_ = true;
      self->SendState();
      self->Read();
    });
  }

  // The vehicle this page follows: Broadcast sends it that vehicle's state.
  const std::string& vehicle() const { return vehicle_; }
  // When the page last opened or sent something (Core::activity).
  uint64_t last_active() const { return last_active_; }

  // Queues a message; a state replaces a state that is still waiting (not the one on the wire).
  // Nothing goes out before the handshake is done (a frame written then would go out as a
  // client's, masked, and the browser would drop the connection); the state sent on opening is
  // the newest anyway.
  void Send(std::shared_ptr<const std::string> message, bool is_state) {
    if (closed_ || !open_) return;
    if (is_state) {
      for (size_t i = writing_ ? 1 : 0; i < queue_.size(); ++i) {
        if (queue_[i].is_state) {
          queue_[i].message = std::move(message);
          ++core_->stats.states_replaced;
          return;
        }
      }
    }
    queue_.push_back({std::move(message), is_state});
    if (!writing_) Write();
  }

  void Close() {
    if (closed_) return;
    closed_ = true;
    beast::error_code ignored;
    beast::get_lowest_layer(ws_).socket().close(ignored);
  }

 private:
  struct Outgoing {
    std::shared_ptr<const std::string> message;
    bool is_state = false;
  };

  void Write() {
    writing_ = true;
    ws_.text(true);
    ws_.async_write(asio::buffer(*queue_.front().message),
                    [self = shared_from_this()](beast::error_code ec, size_t) {
                      if (ec) {
                        self->Close();
                        return;
                      }
                      if (self->queue_.front().is_state) ++self->core_->stats.states_sent;
                      self->queue_.pop_front();
                      self->writing_ = false;
                      if (!self->queue_.empty()) self->Write();
                    });
  }

  void Read() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) {
        self->Close();
        return;
      }
      const std::string text = beast::buffers_to_string(self->buffer_.data());
      self->buffer_.consume(self->buffer_.size());
      self->last_active_ = ++self->core_->activity;
      self->OnMessage(text);
      self->Read();
    });
  }

  void OnMessage(const std::string& text) {
    const ConsoleMessage m = ParseConsoleMessage(text);
    json answer = {{"type", "command_result"}};
    if (!m.request_id.is_null()) answer["request_id"] = m.request_id;
    switch (m.op) {
      case ConsoleMessage::Op::kState:
        SendState();
        return;
      case ConsoleMessage::Op::kSelect:
        if (auto vehicle = core_->Vehicle(*m.vehicle)) {
          vehicle_ = *vehicle;
          SendState();
          return;
        }
        ++core_->stats.bad_requests;
        answer["type"] = "error";
        answer["error"] = ConsoleServer::Core::NoSuchVehicle(*m.vehicle);
        break;
      case ConsoleMessage::Op::kCommand: {
        // A page names the vehicle it means, so that a command can never go to another one
        // after a switch; without a name, the vehicle it follows.
        auto vehicle = m.vehicle ? core_->Vehicle(*m.vehicle) : std::optional(vehicle_);
        if (!vehicle) {
          ++core_->stats.commands_refused;
          answer.update({{"ok", false}, {"error", ConsoleServer::Core::NoSuchVehicle(*m.vehicle)}});
        } else {
          answer.update(core_->Command(*vehicle, m.command));
        }
        break;
      }
      case ConsoleMessage::Op::kInvalid:
        ++core_->stats.bad_requests;
        answer["type"] = "error";
        answer["error"] = m.error;
        break;
    }
    Send(std::make_shared<const std::string>(answer.dump()), false);
  }

  void SendState() {
    Send(std::make_shared<const std::string>(core_->handlers.state(vehicle_).dump()), true);
  }

  std::shared_ptr<ConsoleServer::Core> core_;
  websocket::stream<beast::tcp_stream> ws_;
  std::string vehicle_;
  beast::flat_buffer buffer_;
  std::deque<Outgoing> queue_;
  bool writing_ = false;
  bool open_ = false;  // Handshake done.
  bool closed_ = false;
  uint64_t last_active_ = 0;
};

// One HTTP connection: requests in order, keep-alive, until the page upgrades it to a
// WebSocket or closes it.
class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(std::shared_ptr<ConsoleServer::Core> core, tcp::socket socket,
              ConsoleEndpoint endpoint)
      : core_(std::move(core)), stream_(std::move(socket)), endpoint_(std::move(endpoint)) {}

  void Read() {
    reading_ = true;
    last_active_ = ++core_->activity;
    parser_.emplace();
    parser_->header_limit(kConsoleMaxHeaderBytes);
    parser_->body_limit(kConsoleMaxBodyBytes);
    stream_.expires_after(kHttpTimeout);
    http::async_read(
        stream_, buffer_, *parser_, [self = shared_from_this()](beast::error_code ec, size_t) {
          self->reading_ = false;
          if (ec) {
            // A request that does not parse gets its reason; a closed or idle
            // connection just ends.
            if (!self->closed_ &&
                ec.category() == http::make_error_code(http::error::bad_target).category() &&
                ec != http::error::end_of_stream) {
              self->Respond400(ec.message());
            } else {
              self->Shutdown();
            }
            return;
          }
          self->OnRequest(self->parser_->release());
        });
  }

  // Waiting for a request (or for the rest of one): what the cap closes first.
  bool idle() const { return reading_ && !closed_; }
  uint64_t last_active() const { return last_active_; }
  void Close() {
    closed_ = true;
    stream_.close();
  }

 private:
  using Request = http::request<http::string_body>;

  void OnRequest(Request request) {
    ++core_->stats.http_requests;
    const ConsoleVerdict verdict = core_->gate->Check(ConsoleRequestOf(request), endpoint_);
    if (verdict.status == 303) {
      http::response<http::string_body> res{http::status::see_other, request.version()};
      res.set(http::field::location, verdict.location);
      res.set(http::field::set_cookie, verdict.set_cookie);
      res.set(http::field::cache_control, "no-store");
      return Respond(Finish(request, std::move(res)));
    }
    if (!verdict.allowed()) {
      if (verdict.status == 401) {
        ++core_->stats.refused_unauthenticated;
      } else if (verdict.status == 421 || verdict.status == 403) {
        ++core_->stats.refused_foreign;
      } else {
        ++core_->stats.bad_requests;
      }
      auto res = Text(request, static_cast<http::status>(verdict.status), verdict.reason);
      if (verdict.status == 401) res.set(http::field::www_authenticate, "Bearer realm=\"fls\"");
      res.keep_alive(false);  // A refused client starts again on a new connection.
      return Respond(std::move(res));
    }
    const std::string target(request.target());
    const std::string path = target.substr(0, target.find('?'));
    std::optional<std::string> asked = QueryParam(target, "vehicle");
    json body;
    const bool is_command = request.method() == http::verb::post && path == "/api/commands";
    if (is_command) {
      body = json::parse(request.body(), nullptr, /*allow_exceptions=*/false);
      if (body.is_discarded()) {
        ++core_->stats.bad_requests;
        return Respond(Json(request, http::status::bad_request,
                            {{"ok", false}, {"error", "the body is not JSON"}}));
      }
      // A command that names its vehicle is for that one (and the address may not say
      // another).
      if (!asked && body.is_object() && body.contains("vehicle") && body["vehicle"].is_string()) {
        asked = body["vehicle"].get<std::string>();
      }
    }
    const auto vehicle = core_->Vehicle(asked);
    if (!vehicle) {
      ++core_->stats.bad_requests;
      if (is_command) ++core_->stats.commands_refused;
      return Respond(Text(request, http::status::not_found,
                          ConsoleServer::Core::NoSuchVehicle(*asked) + "\n"));
    }
    if (websocket::is_upgrade(request)) {
      if (path != "/ws")
        return Respond(Text(request, http::status::not_found, "no such WebSocket\n"));
      core_->MakeRoomForWebSocket();
      stream_.expires_never();
      auto ws = std::make_shared<WebSocketSession>(core_, stream_.release_socket(), *vehicle);
      core_->sockets.push_back(ws);
      ++core_->stats.websocket_sessions;
      ws->Accept(std::move(request));
      return;
    }
    if (is_command) {
      json answer = core_->Command(*vehicle, body);
      const auto status = answer["ok"].get<bool>() ? http::status::ok : http::status::bad_request;
      return Respond(Json(request, status, answer));
    }
    if (request.method() != http::verb::get && request.method() != http::verb::head) {
      ++core_->stats.bad_requests;
      return Respond(
          Text(request, http::status::method_not_allowed, "GET or POST /api/commands\n"));
    }
    if (path == "/api/state")
      return Respond(Json(request, http::status::ok, core_->handlers.state(*vehicle)));
    if (auto tile = ParseTileTarget(target)) {
      ++core_->stats.tiles_served;
      std::vector<unsigned char> png = core_->handlers.tile_png(*vehicle, *tile);
      http::response<http::string_body> res{http::status::ok, request.version()};
      res.set(http::field::content_type, "image/png");
      res.set(http::field::cache_control, "no-cache");
      res.body().assign(png.begin(), png.end());
      return Respond(Finish(request, std::move(res)));
    }
    if (auto asset = FindConsoleAsset(path)) {
      http::response<http::string_body> res{http::status::ok, request.version()};
      res.set(http::field::content_type, std::string(asset->content_type));
      res.set(http::field::cache_control, "no-cache");
      res.body().assign(reinterpret_cast<const char*>(asset->bytes.data()), asset->bytes.size());
      return Respond(Finish(request, std::move(res)));
    }
    ++core_->stats.bad_requests;
    return Respond(Text(request, http::status::not_found, "not found: " + path + "\n"));
  }

  static http::response<http::string_body> Finish(const Request& request,
                                                  http::response<http::string_body> res) {
    res.set(http::field::server, "fls-topside");
    res.keep_alive(request.keep_alive());
    const bool head = request.method() == http::verb::head;
    res.prepare_payload();
    if (head) res.body().clear();
    return res;
  }
  static http::response<http::string_body> Text(const Request& request, http::status status,
                                                std::string body) {
    http::response<http::string_body> res{status, request.version()};
    res.set(http::field::content_type, "text/plain; charset=utf-8");
    res.body() = std::move(body);
    return Finish(request, std::move(res));
  }
  static http::response<http::string_body> Json(const Request& request, http::status status,
                                                const json& body) {
    http::response<http::string_body> res{status, request.version()};
    res.set(http::field::content_type, "application/json");
    res.set(http::field::cache_control, "no-store");
    res.body() = body.dump();
    return Finish(request, std::move(res));
  }

  void Respond(http::response<http::string_body> res) {
    if (closed_) return;
    response_ = std::make_shared<http::response<http::string_body>>(std::move(res));
    http::async_write(stream_, *response_,
                      [self = shared_from_this()](beast::error_code ec, size_t) {
                        if (ec || !self->response_->keep_alive()) return self->Shutdown();
                        self->response_.reset();
                        self->Read();
                      });
  }

  void Respond400(const std::string& why) {
    ++core_->stats.bad_requests;
    http::response<http::string_body> res{http::status::bad_request, 11};
    res.set(http::field::content_type, "text/plain; charset=utf-8");
    res.body() = "bad request: " + why + "\n";
    res.keep_alive(false);
    res.prepare_payload();
    Respond(std::move(res));
  }

  void Shutdown() {
    beast::error_code ignored;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
    stream_.close();
    closed_ = true;
  }

  std::shared_ptr<ConsoleServer::Core> core_;
  beast::tcp_stream stream_;
  ConsoleEndpoint endpoint_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<http::response<http::string_body>> response_;
  bool reading_ = false;
  bool closed_ = false;
  uint64_t last_active_ = 0;
};

bool ConsoleServer::Core::CloseOldestIdleHttp() {
  auto oldest = http_sessions.end();
  uint64_t oldest_active = 0;
  for (auto it = http_sessions.begin(); it != http_sessions.end(); ++it) {
    auto s = it->lock();
    if (s && s->idle() && (oldest == http_sessions.end() || s->last_active() < oldest_active)) {
      oldest = it;
      oldest_active = s->last_active();
    }
  }
  if (oldest == http_sessions.end()) return false;
  if (auto s = oldest->lock()) s->Close();
  http_sessions.erase(oldest);
  ++stats.http_closed_idle;
  return true;
}

bool ConsoleServer::Core::MakeRoomForHttp() {
  std::erase_if(http_sessions, [](const auto& w) { return w.expired(); });
  while (http_sessions.size() >= options.max_http_connections) {
    if (!CloseOldestIdleHttp()) return false;
  }
  return true;
}

void ConsoleServer::Core::MakeRoomForWebSocket() {
  while (OpenWebSockets() >= options.max_websockets) {
    auto oldest = sockets.begin();
    for (auto it = sockets.begin(); it != sockets.end(); ++it) {
      if (it->lock()->last_active() < oldest->lock()->last_active()) oldest = it;
    }
    oldest->lock()->Close();
    sockets.erase(oldest);
    ++stats.websockets_closed_idle;
  }
}

namespace {

// Where `socket` was reached; nullopt when it is already gone.
std::optional<ConsoleEndpoint> EndpointOf(const tcp::socket& socket) {
  beast::error_code ec;
  const tcp::endpoint local = socket.local_endpoint(ec);
  if (ec) return std::nullopt;
  asio::ip::address address = local.address();
  if (address.is_v6() && address.to_v6().is_v4_mapped()) {
    address = asio::ip::make_address_v4(asio::ip::v4_mapped, address.to_v6());
  }
  return ConsoleEndpoint{address.to_string(), local.port(), address.is_loopback()};
}

}  // namespace

void ConsoleServer::Core::OnAccepted(tcp::socket socket) {
  auto endpoint = EndpointOf(socket);
  if (!endpoint || !MakeRoomForHttp()) {
    beast::error_code ignored;
    socket.close(ignored);
    return;
  }
  auto session =
      std::make_shared<HttpSession>(shared_from_this(), std::move(socket), std::move(*endpoint));
  http_sessions.push_back(session);
  session->Read();
}

std::chrono::milliseconds ConsoleServer::Core::OnAcceptError(const beast::error_code& ec) {
  ++stats.accept_errors;
  // Out of descriptors: the longest idle connection makes room for the one waiting, which
  // may be the operator's; accept again at once. Otherwise wait, longer each time.
  std::erase_if(http_sessions, [](const auto& w) { return w.expired(); });
  const bool no_descriptors = ec == asio::error::no_descriptors || ec.value() == ENFILE;
  const bool made_room = no_descriptors && CloseOldestIdleHttp();
  const auto pause = made_room ? std::chrono::milliseconds(0) : accept_backoff.Next();
  const double now_s = std::chrono::duration<double>(
                           std::chrono::steady_clock::now().time_since_epoch())
                           .count();
  if (uint64_t skipped = 0; accept_log.Allow(now_s, &skipped)) {
    spdlog::warn(
        "console: accept: {} ({} more since the last report; {} HTTP connections and {} pages "
        "open; {})",
        ec.message(), skipped, http_sessions.size(), OpenWebSockets(),
        made_room ? std::string("closed the one idle longest")
                  : "accepting again in " + std::to_string(pause.count()) + " ms");
  }
  return pause;
}

namespace {

void AcceptLoop(std::shared_ptr<ConsoleServer::Core> core) {
  core->acceptor.async_accept([core](beast::error_code ec, tcp::socket socket) {
    if (core->stopped || ec == asio::error::operation_aborted) return;
    if (!ec) {
      core->accept_backoff.Reset();
      core->OnAccepted(std::move(socket));
      AcceptLoop(core);
      return;
    }
    const auto pause = core->OnAcceptError(ec);
    if (pause.count() == 0) {
      AcceptLoop(core);
      return;
    }
    core->accept_timer.expires_after(pause);
    core->accept_timer.async_wait([core](beast::error_code ec) {
      if (ec || core->stopped) return;
      AcceptLoop(core);
    });
  });
}

}  // namespace

std::chrono::milliseconds AcceptBackoff::Next() {
  pause_ = pause_.count() == 0 ? kFirst : std::min(pause_ * 2, kMax);
  return pause_;
}

ConsoleServer::ConsoleServer(asio::io_context& io, Handlers handlers, ConsoleServerOptions options)
    : core_(std::make_shared<Core>(io, std::move(handlers), std::move(options))) {}

ConsoleServer::~ConsoleServer() { Stop(); }

Status ConsoleServer::Listen(const std::string& address, uint16_t port) {
  const std::string where = address + ":" + std::to_string(port);
  boost::system::error_code ec;
  const auto ip = asio::ip::make_address(address, ec);
  if (ec) return Status::InvalidArgument("console address '" + address + "': " + ec.message());
  const tcp::endpoint endpoint(ip, port);
  core_->acceptor.open(endpoint.protocol(), ec);
  if (!ec) core_->acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) core_->acceptor.bind(endpoint, ec);
  if (!ec) core_->acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    boost::system::error_code ignored;
    core_->acceptor.close(ignored);
    return Status::IoError("console: cannot listen on " + where + ": " + ec.message());
  }
  core_->gate.emplace(core_->options.secret, this->port());
  // The caps must leave the station its own descriptors.
  if (struct rlimit limit{};
      ::getrlimit(RLIMIT_NOFILE, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY) {
    const size_t fds = static_cast<size_t>(limit.rlim_cur);
    const size_t room = fds > kReservedDescriptors + core_->options.max_websockets
                            ? fds - kReservedDescriptors - core_->options.max_websockets
                            : 0;
    if (core_->options.max_http_connections > room) {
      core_->options.max_http_connections = std::max<size_t>(room, 4);
      spdlog::warn(
          "console: at most {} HTTP connections (not more: the open-file limit is {}, of which "
          "{} pages and {} for the station; raise ulimit -n for more)",
          core_->options.max_http_connections, fds, core_->options.max_websockets,
          kReservedDescriptors);
    }
  }
  AcceptLoop(core_);
  return Status::Ok();
}

uint16_t ConsoleServer::port() const {
  boost::system::error_code ec;
  const auto ep = core_->acceptor.local_endpoint(ec);
  return ec ? 0 : ep.port();
}

void ConsoleServer::Broadcast() {
  if (core_->OpenWebSockets() == 0) return;
  // Each vehicle's state is built once, for the pages that follow it.
  std::map<std::string, std::shared_ptr<const std::string>> states;
  for (const auto& w : core_->sockets) {
    auto s = w.lock();
    if (!s) continue;
    auto& message = states[s->vehicle()];
    if (!message) {
      message = std::make_shared<const std::string>(core_->handlers.state(s->vehicle()).dump());
    }
    s->Send(message, true);
  }
}

void ConsoleServer::Stop() {
  if (core_->stopped) return;
  core_->stopped = true;
  boost::system::error_code ignored;
  core_->acceptor.close(ignored);
  core_->accept_timer.cancel();
  for (const auto& w : core_->sockets) {
    if (auto s = w.lock()) s->Close();
  }
  for (const auto& w : core_->http_sessions) {
    if (auto s = w.lock()) s->Close();
  }
}

size_t ConsoleServer::websocket_clients() const { return core_->OpenWebSockets(); }
size_t ConsoleServer::http_connections() const {
  std::erase_if(core_->http_sessions, [](const auto& w) { return w.expired(); });
  return core_->http_sessions.size();
}
const ConsoleServerStats& ConsoleServer::stats() const { return core_->stats; }

}  // namespace fls::topside
