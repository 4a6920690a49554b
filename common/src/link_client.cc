#include "fls/common/link_client.h"

#include "fls/common/log.h"

namespace fls {

namespace asio = boost::asio;
using asio::ip::tcp;

LinkClient::LinkClient(asio::io_context& io, const Clock& clock, Options options)
    : io_(io), clock_(clock), options_(std::move(options)), resolver_(io), timer_(io) {}

LinkClient::~LinkClient() { Stop(); }

void LinkClient::Start(Handlers handlers) {
  handlers_ = std::move(handlers);
  Connect();
}

void LinkClient::Send(std::vector<uint8_t> payload) {
  if (connected()) {
    connection_->Send(payload);
    return;
  }
  pending_bytes_ += payload.size();
  pending_.push_back(std::move(payload));
}

void LinkClient::Stop() {
  stopped_ = true;
  timer_.cancel();
  resolver_.cancel();
  if (connection_) connection_->Close();
  connection_.reset();
}

size_t LinkClient::backlog_bytes() const {
  return pending_bytes_ + (connected() ? connection_->queued_bytes() : 0);
}

void LinkClient::Connect() {
  if (stopped_) return;
  resolver_.async_resolve(
      options_.host, std::to_string(options_.port),
      [this](boost::system::error_code ec, tcp::resolver::results_type results) {
        if (stopped_) return;
        if (ec) {
          spdlog::warn("link {}:{}: cannot resolve: {}", options_.host, options_.port,
                       ec.message());
          ScheduleReconnect();
          return;
        }
        auto socket = std::make_shared<tcp::socket>(io_);
        asio::async_connect(
            *socket, results, [this, socket](boost::system::error_code cec, const tcp::endpoint&) {
              if (stopped_) return;
              if (cec) {
                if (!warned_) {
                  spdlog::warn("link {}:{}: {}; retrying every {} s", options_.host, options_.port,
                               cec.message(), options_.reconnect_interval_s);
                  warned_ = true;
                }
                ScheduleReconnect();
                return;
              }
              warned_ = false;
              connection_ =
                  FramedConnection::Create(std::move(*socket), options_.max_payload_bytes);
              connection_->Start(
                  {handlers_.on_payload, handlers_.on_bad_frame, [this](const std::string& why) {
                     if (handlers_.on_disconnected) handlers_.on_disconnected(why);
                     ScheduleReconnect();
                   }});
              spdlog::info("link up: {}:{}", options_.host, options_.port);
              while (!pending_.empty()) {
                connection_->Send(pending_.front());
                pending_.pop_front();
              }
              pending_bytes_ = 0;
              if (handlers_.on_connected) handlers_.on_connected();
            });
      });
}

void LinkClient::ScheduleReconnect() {
  if (stopped_) return;
  timer_.expires_after(clock_.ToWall(Seconds(options_.reconnect_interval_s)));
  timer_.async_wait([this](boost::system::error_code ec) {
    if (!ec) Connect();
  });
}

}  // namespace fls
