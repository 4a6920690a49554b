// A daemon's end of the link: connects to HOST:PORT (the fls-link-sim relay or a modem
// gateway), reconnects after a loss, and keeps what was sent while down until the link is back.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/framed_connection.h"

namespace fls {

class LinkClient {
 public:
  struct Options {
    std::string host = "127.0.0.1";
    unsigned port = 0;
    double reconnect_interval_s = 1.0;  // Mission time.
    size_t max_payload_bytes = 4u << 20;
  };
  struct Handlers {
    FramedConnection::PayloadHandler on_payload;
    FramedConnection::ErrorHandler on_bad_frame;
    std::function<void()> on_connected;
    FramedConnection::ErrorHandler on_disconnected;
  };

  // `io` and `clock` must outlive this client.
  LinkClient(boost::asio::io_context& io, const Clock& clock, Options options);
  ~LinkClient();
  LinkClient(const LinkClient&) = delete;
  LinkClient& operator=(const LinkClient&) = delete;

  void Start(Handlers handlers);
  // Queues `payload`; it is written as soon as the link is up, in order.
  void Send(std::vector<uint8_t> payload);
  void Stop();

  bool connected() const { return connection_ && connection_->open(); }
  // Bytes queued here or in the socket's write queue, not yet written.
  size_t backlog_bytes() const;
  size_t pending_messages() const { return pending_.size(); }

 private:
  void Connect();
  void ScheduleReconnect();

  boost::asio::io_context& io_;
  const Clock& clock_;
  Options options_;
  Handlers handlers_;
  boost::asio::ip::tcp::resolver resolver_;
  boost::asio::steady_timer timer_;
  std::shared_ptr<FramedConnection> connection_;
  std::deque<std::vector<uint8_t>> pending_;  // Sent while down.
  size_t pending_bytes_ = 0;
  bool stopped_ = false;
  bool warned_ = false;
};

}  // namespace fls
