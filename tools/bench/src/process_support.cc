#include "process_support.h"

#include <unistd.h>

#include <algorithm>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <chrono>
#include <fstream>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include "fls/common/files.h"

namespace fls::bench {

std::string Fmt(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

std::string ReadTextOrEmpty(const std::string& path) {
  auto text = ReadTextFile(path);
  return text.ok() ? std::move(text).value() : std::string();
}

nlohmann::json ReadJsonOrEmpty(const std::string& path) {
  auto json = ReadJsonFile(path);
  return json.ok() ? std::move(json).value() : nlohmann::json::object();
}

uint64_t Num(const nlohmann::json& j, std::initializer_list<const char*> path) {
  const nlohmann::json* at = &j;
  for (const char* k : path) {
    if (!at->is_object() || !at->contains(k)) return 0;
    at = &(*at)[k];
  }
  return at->is_number() ? at->get<uint64_t>() : 0;
}

Result<unsigned> FreePort() {
  // Below the kernel's ephemeral range, which it hands to outgoing connections: a port from
  // there (bind to 0) can be taken by any process's connect() in the seconds before fls-link-sim
  // binds it, and was, with other tests running beside.
  unsigned ephemeral_lo = 32768;
  if (std::ifstream range("/proc/sys/net/ipv4/ip_local_port_range"); range) range >> ephemeral_lo;
  const unsigned lo = 10000, hi = std::max(lo + 1000, ephemeral_lo) - 1;
  static std::mt19937 rng(static_cast<unsigned>(::getpid()) ^
                          static_cast<unsigned>(std::chrono::steady_clock::now().time_since_epoch().count()));
  static std::set<unsigned> given;
  std::string why = "none tried";
  for (int attempt = 0; attempt < 200; ++attempt) {
    const unsigned port = std::uniform_int_distribution<unsigned>(lo, hi)(rng);
    if (given.count(port)) continue;
    try {
      boost::asio::io_context io;
      boost::asio::ip::tcp::acceptor a(
          io, boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"),
                                             static_cast<uint16_t>(port)));
      given.insert(port);
      return port;
    } catch (const std::exception& e) {
      why = e.what();
    }
  }
  return Status::Unavailable("no free port in " + std::to_string(lo) + ".." + std::to_string(hi) +
                             " after 200 tries: " + why);
}

Status WaitForLine(const std::string& path, const std::string& text, demo::ChildProcess& p,
                   std::chrono::seconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < until) {
    if (ReadTextOrEmpty(path).find(text) != std::string::npos) return Status::Ok();
    if (auto c = p.Poll()) {
      return Status::Unavailable(p.name() + " exited with " + std::to_string(*c) + "; see " + path);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return Status::Unavailable("no '" + text + "' in " + path + " within " +
                             std::to_string(timeout.count()) + " s");
}

}  // namespace fls::bench
