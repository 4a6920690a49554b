#include "process_support.h"

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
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
  try {
    boost::asio::io_context io;
    boost::asio::ip::tcp::acceptor a(
        io, boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), 0));
    return static_cast<unsigned>(a.local_endpoint().port());
  } catch (const std::exception& e) {
    return Status::Unavailable(std::string("no free port: ") + e.what());
  }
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
