// What reaches the operator console from the network (topside/console_access.h): byte 0 bit 0
// clear, the bytes of an HTTP request as a client sends them, parsed by Beast with the
// server's limits and judged by ConsoleGate (bit 1: reached on the ship's network, else on
// loopback); set, a WebSocket message from a page for ParseConsoleMessage. Checks: a request
// the gate lets through names one of the console's hosts, carries the secret (bearer or
// cookie), comes from no other Origin, is JSON when it is a POST and has a key when it is an
// upgrade; a login redirects only into the console, with an HttpOnly, SameSite=Strict cookie;
// a refusal has a status the server sends and a reason that does not hold the secret; a
// message is one of the ops, or says why not.
#include <algorithm>
#include <boost/asio/buffer.hpp>
#include <boost/beast/http/parser.hpp>
#include <boost/beast/http/string_body.hpp>
#include <cctype>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fls/topside/console_access.h"
#include "fuzz_support.h"

namespace fls::topside {
namespace {

namespace http = boost::beast::http;

constexpr uint8_t kOpWebSocket = 0x01;
constexpr uint8_t kOpLan = 0x02;
constexpr const char* kSecret = "0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

std::string Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return std::string(s);
}

void CheckRequest(std::string_view bytes, bool lan) {
  http::request_parser<http::string_body> parser;
  parser.header_limit(kConsoleMaxHeaderBytes);
  parser.body_limit(kConsoleMaxBodyBytes);
  parser.eager(true);
  boost::beast::error_code ec;
  while (!bytes.empty() && !parser.is_done()) {
    const size_t used = parser.put(boost::asio::buffer(bytes.data(), bytes.size()), ec);
    if (ec == http::error::need_more) break;
    if (ec) return;  // The server answers 400 itself.
    if (used == 0) break;
    bytes.remove_prefix(used);
  }
  if (!parser.is_done()) {
    if (!parser.got_some()) return;
    parser.put_eof(ec);
    if (ec || !parser.is_done()) return;
  }
  const http::request<http::string_body>& request = parser.get();
  const ConsoleEndpoint endpoint =
      lan ? ConsoleEndpoint{"192.168.1.20", 8080, false} : ConsoleEndpoint{"127.0.0.1", 8080, true};
  static const ConsoleGate gate(kSecret, 8080);
  const ConsoleRequest r = ConsoleRequestOf(request);
  const ConsoleVerdict v = gate.Check(r, endpoint);
  const auto hosts = ConsoleGate::AllowedHosts(endpoint);
  auto own_host = [&](std::string_view h) {
    return std::find(hosts.begin(), hosts.end(), Lower(Trim(h))) != hosts.end();
  };
  if (v.allowed() || v.status == 303) {
    FLS_FUZZ_CHECK(r.host && own_host(*r.host), "let in with another Host");
    if (r.origin) {
      const std::string origin = Lower(Trim(*r.origin));
      FLS_FUZZ_CHECK(origin.rfind("http://", 0) == 0 && own_host(origin.substr(7)),
                     "let in from another Origin: " + origin);
    }
  }
  if (v.allowed()) {
    const bool bearer = r.authorization.find(kSecret) != std::string_view::npos;
    const bool cookie = r.cookie.find(gate.cookie_name() + "=" + kSecret) != std::string_view::npos;
    FLS_FUZZ_CHECK(bearer || cookie, "let in without the secret");
    if (r.method == "POST") {
      FLS_FUZZ_CHECK(Lower(r.content_type).find("application/json") != std::string::npos,
                     "a POST let in that is not JSON");
    }
    if (r.websocket_upgrade) {
      FLS_FUZZ_CHECK(r.websocket_key && Trim(*r.websocket_key).size() == 24,
                     "an upgrade let in without a key");
    }
    return;
  }
  if (v.status == 303) {
    FLS_FUZZ_CHECK(r.target.find(kSecret) != std::string_view::npos, "a login without the secret");
    FLS_FUZZ_CHECK(!v.location.empty() && v.location[0] == '/' &&
                       (v.location.size() == 1 || (v.location[1] != '/' && v.location[1] != '\\')),
                   "a login that redirects out of the console: " + v.location);
    FLS_FUZZ_CHECK(v.location.find_first_of("\r\n") == std::string::npos, "CR or LF in Location");
    FLS_FUZZ_CHECK(v.set_cookie.find("HttpOnly") != std::string::npos &&
                       v.set_cookie.find("SameSite=Strict") != std::string::npos,
                   "a cookie a script or another site could use: " + v.set_cookie);
    return;
  }
  FLS_FUZZ_CHECK(
      v.status == 400 || v.status == 401 || v.status == 403 || v.status == 415 || v.status == 421,
      "refused with status " + std::to_string(v.status));
  FLS_FUZZ_CHECK(!v.reason.empty(), "refused without a reason");
  FLS_FUZZ_CHECK(v.reason.find(kSecret) == std::string::npos, "the secret in a refusal");
}

void CheckMessage(std::string_view text) {
  const ConsoleMessage m = ParseConsoleMessage(text);
  switch (m.op) {
    case ConsoleMessage::Op::kInvalid:
      FLS_FUZZ_CHECK(!m.error.empty(), "refused without a reason");
      break;
    case ConsoleMessage::Op::kSelect:
      FLS_FUZZ_CHECK(m.vehicle.has_value(), "a select without a vehicle");
      break;
    case ConsoleMessage::Op::kState:
    case ConsoleMessage::Op::kCommand:
      FLS_FUZZ_CHECK(m.error.empty(), "an op with an error");
      break;
  }
}

}  // namespace
}  // namespace fls::topside

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
  if (data[0] & fls::topside::kOpWebSocket) {
    fls::topside::CheckMessage(text);
  } else {
    fls::topside::CheckRequest(text, (data[0] & fls::topside::kOpLan) != 0);
  }
  return 0;
}
