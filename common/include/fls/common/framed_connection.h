// One TCP connection that carries frames (common/framing): reads feed a FrameStream and each
// good payload goes to a handler; writes come from a queue that owns its buffers, with one
// write in flight at a time (after the Asio chat example). Bad frames are reported and skipped;
// the connection stays up.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "fls/common/asio.h"
#include "fls/common/framing.h"

namespace fls {

class FramedConnection : public std::enable_shared_from_this<FramedConnection> {
 public:
  using PayloadHandler = std::function<void(std::vector<uint8_t> payload)>;
  using ErrorHandler = std::function<void(const std::string& what)>;
  using FlaggedHandler = std::function<void(uint8_t flags, std::vector<uint8_t> payload)>;

  // Handlers run on the socket's executor. `on_closed` runs once, when the peer goes or on
  // Close(); no handler runs after it.
  struct Handlers {
    PayloadHandler on_payload;  // Frames with flags 0.
    ErrorHandler on_bad_frame;
    ErrorHandler on_closed;
    // Frames with non-zero flags (the modem protocol); without it they are bad frames.
    FlaggedHandler on_flagged = nullptr;
  };

  static std::shared_ptr<FramedConnection> Create(boost::asio::ip::tcp::socket socket,
                                                  size_t max_payload_bytes);
  FramedConnection(const FramedConnection&) = delete;
  FramedConnection& operator=(const FramedConnection&) = delete;

  void Start(Handlers handlers);
  // Frames `payload` (with `flags`) and queues it for writing. Ignored once closed.
  void Send(std::span<const uint8_t> payload, uint8_t flags = 0);
  void Close();

  bool open() const { return open_; }
  size_t queued_bytes() const { return queued_bytes_; }
  uint64_t bytes_read() const { return bytes_read_; }
  uint64_t bytes_written() const { return bytes_written_; }
  std::string peer() const { return peer_; }

 private:
  FramedConnection(boost::asio::ip::tcp::socket socket, size_t max_payload_bytes);
  void DoRead();
  void DoWrite();
  void Shutdown(const std::string& why);

  boost::asio::ip::tcp::socket socket_;
  FrameStream stream_;
  Handlers handlers_;
  std::vector<uint8_t> read_buffer_;
  std::deque<std::vector<uint8_t>> write_queue_;
  size_t queued_bytes_ = 0;
  uint64_t bytes_read_ = 0;
  uint64_t bytes_written_ = 0;
  bool open_ = true;
  std::string peer_;
};

}  // namespace fls
