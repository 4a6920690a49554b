// Who may use the operator console, decided from the bytes of a request alone (no I/O): the
// station's secret (a cookie set by the login URL, or `Authorization: Bearer SECRET`), the Host
// a request names (only the console's own address: a page of another site that a DNS name
// rebinds to the console cannot read it), the Origin of a browser's request (only the
// console's own: another page the operator has open cannot send commands or open a
// WebSocket), and the form of what it sends (commands as application/json, a WebSocket key
// as a WebSocket key). Also the secret's file and the page's WebSocket messages, parsed.
// What ConsoleServer and the console_request fuzz target share (docs/security.md "The
// operator console").
#pragma once

#include <boost/beast/http/message.hpp>
#include <boost/beast/http/string_body.hpp>
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fls/common/status.h"

namespace fls::topside {

// Bytes of the request head and body the console reads at most (more: 431 or 413 from Beast).
inline constexpr size_t kConsoleMaxHeaderBytes = 8 * 1024;
inline constexpr size_t kConsoleMaxBodyBytes = 64 * 1024;  // A command is a few hundred bytes.

// The secret: 32 random bytes as 64 lowercase hex digits.
inline constexpr size_t kConsoleSecretHexDigits = 64;

// The station's console secret in the file at `path`: read when the file exists (it must be a
// regular file of mode 0600 or stricter holding 64 hex digits, else an error naming the file
// and what to do), otherwise made from libsodium's randombytes and written there with mode
// 0600. Deleting the file makes a new secret at the next start (old logins stop working).
Result<std::string> LoadOrCreateConsoleSecret(const std::string& path);

// Where a connection reached the console: the local address of its socket (an IPv4-mapped
// IPv6 address as IPv4) and the console's port.
struct ConsoleEndpoint {
  std::string address;  // "127.0.0.1", "192.168.1.20", "::1"...
  uint16_t port = 0;
  bool loopback = false;
};

// What the gate reads of a request: views into it, valid while it lives.
struct ConsoleRequest {
  std::string_view method;  // "GET", "POST"...
  std::string_view target;  // "/api/state?vehicle=a"
  std::optional<std::string_view> host;
  std::optional<std::string_view> origin;
  std::string_view content_type;
  std::string_view cookie;
  std::string_view authorization;
  bool websocket_upgrade = false;
  std::optional<std::string_view> websocket_key;
};
ConsoleRequest ConsoleRequestOf(
    const boost::beast::http::request<boost::beast::http::string_body>& request);

// What to do with a request: serve it (status 0), or answer `status` with `reason` as the
// body; a good login is a 303 to `location` with `set_cookie`.
struct ConsoleVerdict {
  int status = 0;
  std::string reason;
  std::string location;
  std::string set_cookie;
  bool allowed() const { return status == 0; }
};

// The console's door. Copyable; Check is pure and thread-compatible.
class ConsoleGate {
 public:
  // `secret`: the 64 hex digits of LoadOrCreateConsoleSecret. `port`: the console's.
  ConsoleGate(std::string secret, uint16_t port);

  // In order: a Host that is not the console's is 421; a foreign Origin (any other scheme,
  // host or port, or "null") is 403; GET /login?token=SECRET[&vehicle=NAME] is a 303 to the
  // page (`/`, `/?vehicle=NAME`) that sets the cookie (HttpOnly, SameSite=Strict), a wrong
  // token 401; without the secret (cookie or bearer, compared in constant time) 401; a
  // WebSocket upgrade with an empty or malformed Sec-WebSocket-Key 400; a POST whose
  // Content-Type is not application/json 415. Everything else is for the server to route.
  ConsoleVerdict Check(const ConsoleRequest& request, const ConsoleEndpoint& endpoint) const;

  // The Host values a request over `endpoint` may name: its address and port, and on loopback
  // "localhost", "127.0.0.1" and "[::1]" with the port (without it when the port is 80).
  static std::vector<std::string> AllowedHosts(const ConsoleEndpoint& endpoint);
  // The cookie's name: fls_console_PORT (consoles on other ports of the host keep theirs).
  const std::string& cookie_name() const { return cookie_name_; }

 private:
  bool HasSecret(const ConsoleRequest& request) const;

  std::string secret_;
  std::string cookie_name_;
};

// One message from a page's WebSocket (docs/console.md), parsed.
struct ConsoleMessage {
  enum class Op { kInvalid, kState, kSelect, kCommand };
  Op op = Op::kInvalid;
  nlohmann::json request_id;           // Echoed in the answer; null when the page gave none.
  std::optional<std::string> vehicle;  // kSelect: always; kCommand: when the page named one.
  nlohmann::json command;              // kCommand: what CommandFromConsole reads.
  std::string error;                   // kInvalid: why, for the page.
};
ConsoleMessage ParseConsoleMessage(std::string_view text);

}  // namespace fls::topside
