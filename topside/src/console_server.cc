#include "fls/topside/console_server.h"

#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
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

constexpr size_t kMaxBodyBytes = 64 * 1024;         // A command is a few hundred bytes.
constexpr size_t kMaxWebSocketMessage = 64 * 1024;  // From a page.
constexpr auto kHttpTimeout = std::chrono::seconds(30);

}  // namespace

class WebSocketSession;

struct ConsoleServer::Core {
  Core(asio::io_context& io, Handlers h) : io(io), acceptor(io), handlers(std::move(h)) {}
  asio::io_context& io;
  tcp::acceptor acceptor;
  Handlers handlers;
  ConsoleServerStats stats;
  std::vector<std::weak_ptr<WebSocketSession>> sockets;
  std::vector<std::weak_ptr<beast::tcp_stream>> http_streams;
  bool stopped = false;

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

  // A command from a page for `vehicle` (one of the station's), as the JSON answer.
  json Command(const std::string& vehicle, const json& command) {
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
      self->OnMessage(text);
      self->Read();
    });
  }

  void OnMessage(const std::string& text) {
    json request = json::parse(text, nullptr, /*allow_exceptions=*/false);
    json answer = {{"type", "command_result"}};
    if (request.is_object() && request.contains("request_id")) {
      answer["request_id"] = request["request_id"];
    }
    if (!request.is_object() || !request.contains("op") || !request["op"].is_string()) {
      ++core_->stats.bad_requests;
      answer["type"] = "error";
      answer["error"] = "a message must be a JSON object with \"op\" (command, state)";
    } else if (request["op"] == "state") {
      SendState();
      return;
    } else if (request["op"] == "select") {
      const json& v = request.contains("vehicle") ? request["vehicle"] : json();
      auto vehicle = v.is_string() ? core_->Vehicle(v.get<std::string>()) : std::nullopt;
      if (!vehicle) {
        ++core_->stats.bad_requests;
        answer["type"] = "error";
        answer["error"] = v.is_string() ? ConsoleServer::Core::NoSuchVehicle(v.get<std::string>())
                                        : "select needs \"vehicle\": a name";
      } else {
        vehicle_ = *vehicle;
        SendState();
        return;
      }
    } else if (request["op"] == "command") {
      // A page names the vehicle it means, so that a command can never go to another one
      // after a switch; without a name, the vehicle it follows.
      const json& v = request.contains("vehicle") ? request["vehicle"] : json();
      auto vehicle = v.is_string() ? core_->Vehicle(v.get<std::string>())
                                   : std::optional<std::string>(vehicle_);
      if (!vehicle) {
        ++core_->stats.commands_refused;
        answer.update(
            {{"ok", false}, {"error", ConsoleServer::Core::NoSuchVehicle(v.get<std::string>())}});
      } else {
        answer.update(core_->Command(*vehicle, request.value("command", json())));
      }
    } else {
      ++core_->stats.bad_requests;
      answer["type"] = "error";
      answer["error"] = "unknown op \"" + request["op"].get<std::string>() + "\"";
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
};

namespace {

// One HTTP connection: requests in order, keep-alive, until the page upgrades it to a
// WebSocket or closes it.
class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(std::shared_ptr<ConsoleServer::Core> core, tcp::socket socket)
      : core_(std::move(core)), stream_(std::make_shared<beast::tcp_stream>(std::move(socket))) {
    core_->http_streams.push_back(stream_);
  }

  void Read() {
    parser_.emplace();
    parser_->body_limit(kMaxBodyBytes);
    stream_->expires_after(kHttpTimeout);
    http::async_read(
        *stream_, buffer_, *parser_, [self = shared_from_this()](beast::error_code ec, size_t) {
          if (ec) {
            // A request that does not parse gets its reason; a closed or idle
            // connection just ends.
            if (ec.category() == http::make_error_code(http::error::bad_target).category() &&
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

 private:
  using Request = http::request<http::string_body>;

  void OnRequest(Request request) {
    ++core_->stats.http_requests;
    const std::string target(request.target());
    const std::string path = target.substr(0, target.find('?'));
    const auto asked = QueryParam(target, "vehicle");
    const auto vehicle = core_->Vehicle(asked);
    if (!vehicle) {
      ++core_->stats.bad_requests;
      return Respond(Text(request, http::status::not_found,
                          ConsoleServer::Core::NoSuchVehicle(*asked) + "\n"));
    }
    if (websocket::is_upgrade(request)) {
      if (path != "/ws")
        return Respond(Text(request, http::status::not_found, "no such WebSocket\n"));
      if (core_->OpenWebSockets() >= ConsoleServer::kMaxWebSockets) {
        return Respond(
            Text(request, http::status::service_unavailable, "too many consoles open\n"));
      }
      stream_->expires_never();
      auto ws = std::make_shared<WebSocketSession>(core_, stream_->release_socket(), *vehicle);
      core_->sockets.push_back(ws);
      ++core_->stats.websocket_sessions;
      ws->Accept(std::move(request));
      return;
    }
    if (request.method() == http::verb::post && path == "/api/commands") {
      json body = json::parse(request.body(), nullptr, /*allow_exceptions=*/false);
      if (body.is_discarded()) {
        ++core_->stats.bad_requests;
        return Respond(Json(request, http::status::bad_request,
                            {{"ok", false}, {"error", "the body is not JSON"}}));
      }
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
    response_ = std::make_shared<http::response<http::string_body>>(std::move(res));
    http::async_write(*stream_, *response_,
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
    stream_->socket().shutdown(tcp::socket::shutdown_send, ignored);
    stream_->close();
  }

  std::shared_ptr<ConsoleServer::Core> core_;
  std::shared_ptr<beast::tcp_stream> stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<http::response<http::string_body>> response_;
};

void AcceptLoop(std::shared_ptr<ConsoleServer::Core> core) {
  core->acceptor.async_accept([core](beast::error_code ec, tcp::socket socket) {
    if (core->stopped) return;
    if (!ec) {
      std::erase_if(core->http_streams, [](const auto& w) { return w.expired(); });
      std::make_shared<HttpSession>(core, std::move(socket))->Read();
    } else if (ec == asio::error::operation_aborted) {
      return;
    } else {
      spdlog::warn("console: accept: {}", ec.message());
    }
    AcceptLoop(core);
  });
}

}  // namespace

ConsoleServer::ConsoleServer(asio::io_context& io, Handlers handlers)
    : core_(std::make_shared<Core>(io, std::move(handlers))) {}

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
  for (const auto& w : core_->sockets) {
    if (auto s = w.lock()) s->Close();
  }
  for (const auto& w : core_->http_streams) {
    if (auto s = w.lock()) s->socket().close(ignored);
  }
}

size_t ConsoleServer::websocket_clients() const { return core_->OpenWebSockets(); }
const ConsoleServerStats& ConsoleServer::stats() const { return core_->stats; }

}  // namespace fls::topside
