#include "fls/common/framed_connection.h"

namespace fls {

namespace asio = boost::asio;
using asio::ip::tcp;

std::shared_ptr<FramedConnection> FramedConnection::Create(tcp::socket socket,
                                                           size_t max_payload_bytes) {
  return std::shared_ptr<FramedConnection>(
      new FramedConnection(std::move(socket), max_payload_bytes));
}

FramedConnection::FramedConnection(tcp::socket socket, size_t max_payload_bytes)
    : socket_(std::move(socket)), stream_(max_payload_bytes), read_buffer_(64 * 1024) {
  boost::system::error_code ec;
  const auto ep = socket_.remote_endpoint(ec);
  peer_ = ec ? "unknown peer" : ep.address().to_string() + ":" + std::to_string(ep.port());
  socket_.set_option(tcp::no_delay(true), ec);
}

void FramedConnection::Start(Handlers handlers) {
  handlers_ = std::move(handlers);
  DoRead();
}

void FramedConnection::Send(std::span<const uint8_t> payload, uint8_t flags) {
  if (!open_) return;
  std::vector<uint8_t> frame = EncodeFrame(payload, flags);
  queued_bytes_ += frame.size();
  write_queue_.push_back(std::move(frame));
  if (write_queue_.size() == 1) DoWrite();
}

void FramedConnection::Close() { Shutdown("closed locally"); }

void FramedConnection::DoRead() {
  auto self = shared_from_this();
  socket_.async_read_some(
      asio::buffer(read_buffer_), [this, self](boost::system::error_code ec, size_t n) {
        if (!open_) return;
        if (ec) {
          Shutdown(ec == asio::error::eof ? "peer closed the connection" : ec.message());
          return;
        }
        bytes_read_ += n;
        stream_.Append(std::span<const uint8_t>(read_buffer_.data(), n));
        FrameStream::Event event;
        while (open_ && stream_.Next(&event)) {
          if (event.ok && event.flags != 0) {
            if (handlers_.on_flagged) {
              handlers_.on_flagged(event.flags, std::move(event.payload));
            } else if (handlers_.on_bad_frame) {
              handlers_.on_bad_frame("a frame with flags " + std::to_string(event.flags) +
                                     " (the modem protocol) where none is expected");
            }
          } else if (event.ok) {
            if (handlers_.on_payload) handlers_.on_payload(std::move(event.payload));
          } else if (handlers_.on_bad_frame) {
            handlers_.on_bad_frame(event.error);
          }
        }
        if (open_) DoRead();
      });
}

void FramedConnection::DoWrite() {
  auto self = shared_from_this();
  asio::async_write(socket_, asio::buffer(write_queue_.front()),
                    [this, self](boost::system::error_code ec, size_t n) {
                      if (!open_) return;
                      if (ec) {
                        Shutdown(ec.message());
                        return;
                      }
                      bytes_written_ += n;
                      queued_bytes_ -= write_queue_.front().size();
                      write_queue_.pop_front();
                      if (!write_queue_.empty()) DoWrite();
                    });
}

void FramedConnection::Shutdown(const std::string& why) {
  if (!open_) return;
  open_ = false;
  boost::system::error_code ignored;
  socket_.shutdown(tcp::socket::shutdown_both, ignored);
  socket_.close(ignored);
  write_queue_.clear();
  queued_bytes_ = 0;
  auto on_closed = std::move(handlers_.on_closed);
  handlers_ = {};
  if (on_closed) on_closed(why);
}

}  // namespace fls
