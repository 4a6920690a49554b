#include "fls/topside/console_access.h"

#include <fcntl.h>
#include <sodium.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <boost/beast/websocket/rfc6455.hpp>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>

namespace fls::topside {

namespace http = boost::beast::http;
using nlohmann::json;

namespace {

std::string Errno() { return std::strerror(errno); }

std::string Octal(mode_t mode) {
  char text[8];
  std::snprintf(text, sizeof(text), "%04o", static_cast<unsigned>(mode & 07777));
  return text;
}

bool IsHexSecret(std::string_view s) {
  return s.size() == kConsoleSecretHexDigits && std::all_of(s.begin(), s.end(), [](char c) {
           return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
         });
}

// Equal in time that depends on the lengths only (both are public: 64 digits).
bool SecretEquals(std::string_view given, const std::string& secret) {
  return given.size() == secret.size() &&
         sodium_memcmp(given.data(), secret.data(), secret.size()) == 0;
}

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// The value of `name` in the query of `target` (no decoding: the secret and vehicle names
// need none), nullopt when absent.
std::optional<std::string_view> Query(std::string_view target, std::string_view name) {
  const size_t q = target.find('?');
  if (q == std::string_view::npos) return std::nullopt;
  std::string_view rest = target.substr(q + 1);
  while (!rest.empty()) {
    const size_t amp = rest.find('&');
    const std::string_view part = rest.substr(0, amp);
    const size_t eq = part.find('=');
    if (part.substr(0, eq) == name) {
      return eq == std::string_view::npos ? std::string_view() : part.substr(eq + 1);
    }
    if (amp == std::string_view::npos) break;
    rest.remove_prefix(amp + 1);
  }
  return std::nullopt;
}

// A vehicle name as the fleet allows them (1..32 of A-Z a-z 0-9 _ -): safe in a Location.
bool IsVehicleName(std::string_view s) {
  return !s.empty() && s.size() <= 32 && std::all_of(s.begin(), s.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-';
  });
}

// A Sec-WebSocket-Key: base64 of 16 bytes (RFC 6455 4.2.1), 22 digits and "==".
bool IsWebSocketKey(std::string_view key) {
  key = Trim(key);
  if (key.size() != 24 || key.substr(22) != "==") return false;
  return std::all_of(key.begin(), key.begin() + 22, [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '+' || c == '/';
  });
}

bool IsJsonContentType(std::string_view content_type) {
  const std::string_view media = Trim(content_type.substr(0, content_type.find(';')));
  return Lower(media) == "application/json";
}

ConsoleVerdict Refuse(int status, std::string reason) {
  ConsoleVerdict v;
  v.status = status;
  v.reason = std::move(reason);
  return v;
}

}  // namespace

Result<std::string> LoadOrCreateConsoleSecret(const std::string& path) {
  const std::string what = "console secret " + path;
  for (int attempt = 0; attempt < 2; ++attempt) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK);
    if (fd >= 0) {
      struct stat st {};
      if (::fstat(fd, &st) != 0) {
        const std::string why = Errno();
        ::close(fd);
        return Status::IoError(what + ": " + why);
      }
      auto refuse = [&](const std::string& why) {
        ::close(fd);
        return Status::InvalidArgument(what + " " + why);
      };
      if (!S_ISREG(st.st_mode)) return refuse("is not a regular file; delete it");
      if ((st.st_mode & 077) != 0) {
        return refuse("has mode " + Octal(st.st_mode) +
                      ": group or others may read it; chmod 600 it, or delete it for a new "
                      "secret");
      }
      std::array<char, 128> text{};
      const ssize_t n = ::read(fd, text.data(), text.size());
      const std::string read_error = n < 0 ? Errno() : "";
      ::close(fd);
      if (n < 0) return Status::IoError(what + ": " + read_error);
      std::string_view s(text.data(), static_cast<size_t>(n));
      while (!s.empty() && (s.back() == '\n' || s.back() == '\r')) s.remove_suffix(1);
      if (!IsHexSecret(s)) {
        return Status::InvalidArgument(what + ": not a console secret (" +
                                       std::to_string(kConsoleSecretHexDigits) +
                                       " lowercase hex digits); delete it for a new secret");
      }
      return std::string(s);
    }
    if (errno == ELOOP) return Status::InvalidArgument(what + ": a symbolic link is refused");
    if (errno != ENOENT) return Status::IoError(what + ": " + Errno());
    if (sodium_init() < 0) return Status::IoError(what + ": libsodium did not initialise");
    std::array<unsigned char, kConsoleSecretHexDigits / 2> bytes{};
    randombytes_buf(bytes.data(), bytes.size());
    std::array<char, kConsoleSecretHexDigits + 1> hex{};
    sodium_bin2hex(hex.data(), hex.size(), bytes.data(), bytes.size());
    sodium_memzero(bytes.data(), bytes.size());
    const std::string secret(hex.data(), kConsoleSecretHexDigits);
    const int out = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
    if (out < 0) {
      if (errno == EEXIST) continue;  // Another start made it first: read that one.
      return Status::IoError(what + ": cannot create: " + Errno());
    }
    const std::string line = secret + "\n";
    const bool written =
        ::write(out, line.data(), line.size()) == static_cast<ssize_t>(line.size()) &&
        ::fsync(out) == 0;
    const std::string why = written ? "" : Errno();
    ::close(out);
    if (!written) {
      ::unlink(path.c_str());
      return Status::IoError(what + ": cannot write: " + why);
    }
    return secret;
  }
  return Status::IoError(what + ": made and removed while starting; start again");
}

ConsoleRequest ConsoleRequestOf(const http::request<http::string_body>& request) {
  auto view = [](boost::beast::string_view v) { return std::string_view(v.data(), v.size()); };
  auto header = [&](http::field f) -> std::optional<std::string_view> {
    auto it = request.find(f);
    if (it == request.end()) return std::nullopt;
    return view(it->value());
  };
  ConsoleRequest r;
  r.method = view(request.method_string());
  r.target = view(request.target());
  r.host = header(http::field::host);
  r.origin = header(http::field::origin);
  r.content_type = header(http::field::content_type).value_or(std::string_view());
  r.cookie = header(http::field::cookie).value_or(std::string_view());
  r.authorization = header(http::field::authorization).value_or(std::string_view());
  r.websocket_upgrade = boost::beast::websocket::is_upgrade(request);
  r.websocket_key = header(http::field::sec_websocket_key);
  return r;
}

ConsoleGate::ConsoleGate(std::string secret, uint16_t port)
    : secret_(std::move(secret)), cookie_name_("fls_console_" + std::to_string(port)) {}

std::vector<std::string> ConsoleGate::AllowedHosts(const ConsoleEndpoint& endpoint) {
  const std::string port = std::to_string(endpoint.port);
  std::vector<std::string> names;
  const bool v6 = endpoint.address.find(':') != std::string::npos;
  names.push_back(v6 ? "[" + Lower(endpoint.address) + "]" : endpoint.address);
  if (endpoint.loopback) {
    for (const char* n : {"localhost", "127.0.0.1", "[::1]"}) {
      if (std::find(names.begin(), names.end(), n) == names.end()) names.emplace_back(n);
    }
  }
  std::vector<std::string> hosts;
  for (const auto& n : names) {
    hosts.push_back(n + ":" + port);
    if (endpoint.port == 80) hosts.push_back(n);
  }
  return hosts;
}

bool ConsoleGate::HasSecret(const ConsoleRequest& request) const {
  std::string_view auth = Trim(request.authorization);
  if (auth.size() > 7 && Lower(auth.substr(0, 7)) == "bearer " &&
      SecretEquals(Trim(auth.substr(7)), secret_)) {
    return true;
  }
  std::string_view cookies = request.cookie;
  while (!cookies.empty()) {
    const size_t semi = cookies.find(';');
    const std::string_view pair = Trim(cookies.substr(0, semi));
    const size_t eq = pair.find('=');
    if (eq != std::string_view::npos && pair.substr(0, eq) == cookie_name_ &&
        SecretEquals(pair.substr(eq + 1), secret_)) {
      return true;
    }
    if (semi == std::string_view::npos) break;
    cookies.remove_prefix(semi + 1);
  }
  return false;
}

ConsoleVerdict ConsoleGate::Check(const ConsoleRequest& request,
                                  const ConsoleEndpoint& endpoint) const {
  const std::vector<std::string> hosts = AllowedHosts(endpoint);
  const std::string host = request.host ? Lower(Trim(*request.host)) : std::string();
  if (std::find(hosts.begin(), hosts.end(), host) == hosts.end()) {
    // What the client sent is not echoed: a refusal reflects nothing of the request.
    return Refuse(
        421, "this console answers to " + hosts.front() + ", not to the host the request names\n");
  }
  if (request.origin) {
    const std::string origin = Lower(Trim(*request.origin));
    const bool own = origin.rfind("http://", 0) == 0 &&
                     std::find(hosts.begin(), hosts.end(), origin.substr(7)) != hosts.end();
    if (!own) {
      return Refuse(403, "a request from the page of another site (its Origin is not " +
                             std::string("http://") + hosts.front() + ") is refused\n");
    }
  }
  const std::string_view path = request.target.substr(0, request.target.find('?'));
  if (path == "/login") {
    const auto token = Query(request.target, "token");
    if (!token || !SecretEquals(*token, secret_)) {
      return Refuse(401,
                    "wrong or missing token: open the console_login_url fls-topside printed "
                    "when it started (the secret is in STATE/console.secret)\n");
    }
    ConsoleVerdict v;
    v.status = 303;
    const auto vehicle = Query(request.target, "vehicle");
    v.location = vehicle && IsVehicleName(*vehicle) ? "/?vehicle=" + std::string(*vehicle) : "/";
    v.set_cookie = cookie_name_ + "=" + secret_ + "; Path=/; HttpOnly; SameSite=Strict";
    return v;
  }
  if (!HasSecret(request)) {
    return Refuse(401,
                  "this console needs its secret: open the console_login_url fls-topside "
                  "printed when it started, or send 'Authorization: Bearer SECRET' (the secret "
                  "is in STATE/console.secret)\n");
  }
  if (request.websocket_upgrade &&
      !(request.websocket_key && IsWebSocketKey(*request.websocket_key))) {
    return Refuse(400, "a WebSocket upgrade needs a Sec-WebSocket-Key of 16 bytes in base64\n");
  }
  if (request.method == "POST" && !IsJsonContentType(request.content_type)) {
    return Refuse(415, "a command must be sent as Content-Type: application/json\n");
  }
  return {};
}

ConsoleMessage ParseConsoleMessage(std::string_view text) {
  ConsoleMessage m;
  const json request = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (request.is_object() && request.contains("request_id")) m.request_id = request["request_id"];
  if (!request.is_object() || !request.contains("op") || !request["op"].is_string()) {
    m.error = "a message must be a JSON object with \"op\" (command, state, select)";
    return m;
  }
  const std::string op = request["op"].get<std::string>();
  const json vehicle = request.contains("vehicle") ? request["vehicle"] : json();
  if (op == "state") {
    m.op = ConsoleMessage::Op::kState;
  } else if (op == "select") {
    if (!vehicle.is_string()) {
      m.error = "select needs \"vehicle\": a name";
      return m;
    }
    m.op = ConsoleMessage::Op::kSelect;
    m.vehicle = vehicle.get<std::string>();
  } else if (op == "command") {
    if (!vehicle.is_null() && !vehicle.is_string()) {
      m.error = "a command's \"vehicle\" must be a name";
      return m;
    }
    m.op = ConsoleMessage::Op::kCommand;
    if (vehicle.is_string()) m.vehicle = vehicle.get<std::string>();
    m.command = request.contains("command") ? request["command"] : json();
  } else {
    m.error = "unknown op \"" + op + "\"";
  }
  return m;
}

}  // namespace fls::topside
