// A daemon's end of the link: connects to HOST:PORT (the fls-link-sim relay or a modem
// gateway), reconnects after a loss, and runs the reliable transport (link/transport.h) over it.
//
// The modem speaks first on every connection (wire.ModemHello, docs/link.md):
//   "packets"  a modem with packets of packet_bytes: messages go through the transport's ARQ,
//              one packet per slot the modem grants (wire.ModemControl.grant_packets), so what
//              the daemon sends next is chosen at the last moment (a command overtakes a
//              mosaic); incoming packets are reassembled, acknowledged and deduplicated.
//   "frames"   a channel that loses nothing: each message goes whole, best first.
// A peer that says nothing within hello_timeout_s is taken as "frames". Messages sent while the
// link is down, or before the hello, wait in the transport (on disk with a state directory).
// A "packets" hello whose packets cannot carry the transport (too small for the ARQ with this
// end's tag, or beyond kMaxModemPacketBytes: a mismatched modem or a forged hello) is refused:
// the connection is closed and tried again after refused_retry_s, nothing is sent through it, and
// the messages wait (their TTLs run, and an expiry is an event like any other). The refusal is
// logged (rate-limited), counted (hellos_refused) and said in link_problem() until a hello is
// taken. Whole frames are never sent over a modem: cut into packets without the ARQ, one lost
// packet would lose the frame, and nothing would tell.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/framed_connection.h"
#include "fls/common/link/transport.h"
#include "fls/common/log.h"
#include "fls/common/status.h"
#include "fls/proto/config.pb.h"
#include "fls/proto/wire.pb.h"

namespace fls {

// The transport class of an Envelope of `kind`.
link::MessageClass ClassOfKind(wire::MessageKind kind);

class LinkClient {
 public:
  struct Options {
    std::string host = "127.0.0.1";
    unsigned port = 0;
    double reconnect_interval_s = 1.0;  // Mission time.
    size_t max_payload_bytes = 4u << 20;
    double hello_timeout_s = 5.0;  // Mission time.
    double keepalive_s = 10.0;     // Mission time between keepalives to the modem; 0: none.
    // Mission time before connecting again after a refused hello (at least reconnect_interval_s).
    double refused_retry_s = 10.0;
    link::TransportOptions transport;
  };
  struct Handlers {
    FramedConnection::PayloadHandler on_payload;  // Each incoming message, once.
    FramedConnection::ErrorHandler on_bad_frame;
    std::function<void()> on_connected;  // After the hello (or its timeout).
    FramedConnection::ErrorHandler on_disconnected;
    // A message confirmed by the far end or given up at its TTL (optional).
    std::function<void(const link::TransportEvent&)> on_event = nullptr;
  };

  // The options a daemon's config gives: its `link` endpoint, its state directory and which
  // end it is. Reads the key file if there is one: an error names it and says why (others
  // may read it, it is no key, there is no state directory for its counters).
  static Result<Options> FromConfig(const config::LinkEndpoint& link, const std::string& state_dir,
                                    link::Role role);

  // `io` and `clock` must outlive this client.
  LinkClient(boost::asio::io_context& io, const Clock& clock, Options options);
  ~LinkClient();
  LinkClient(const LinkClient&) = delete;
  LinkClient& operator=(const LinkClient&) = delete;

  // Opens the transport (its state directory: an error names the file) and starts connecting.
  Status Start(Handlers handlers);
  // Queues an Envelope; its class comes from its kind (unparseable bytes go as status). Errors:
  // the transport's (queue full, journal write failed, too large for the modem).
  Status Send(std::vector<uint8_t> envelope);
  // Tells the modem where this end is (for a live range); sent again on every connection.
  void ReportPosition(double x_m, double y_m, double depth_m);
  // From on_payload only: the message in hand could not be kept (its store failed). Over a
  // modem it is then not acknowledged, and the far end sends it again; over whole frames there
  // is no acknowledgement to hold back (counted all the same).
  void RefuseDelivery() { refuse_delivery_ = true; }
  void Stop();

  bool connected() const { return connection_ && connection_->open(); }
  // "packets", "frames", or "" before the hello.
  const std::string& mode() const { return mode_; }
  // The mode of the latest connection that had one (kept after it closed), for statistics.
  const std::string& last_mode() const { return last_mode_; }
  // Bytes of the messages not yet confirmed (or framed), and the socket's unwritten bytes.
  size_t backlog_bytes() const;
  size_t pending_messages() const;
  const link::Transport* transport() const { return transport_.get(); }
  // Modem hellos refused so far, and why the last one was ("" once a hello has been taken).
  uint64_t hellos_refused() const { return hellos_refused_; }
  const std::string& link_problem() const { return link_problem_; }
  // The messages held back by link_problem() (0 when there is none).
  size_t messages_undeliverable() const { return link_problem_.empty() ? 0 : pending_messages(); }
  std::optional<double> modem_bitrate_bps() const { return bitrate_bps_; }
  const Options& options() const { return options_; }

 private:
  void Connect();
  void ScheduleReconnect(double after_s);
  void OnConnected(std::shared_ptr<FramedConnection> connection);
  void OnFlagged(uint8_t flags, std::vector<uint8_t> payload);
  // `from_modem`: the peer sent it (false: none came within hello_timeout_s).
  void OnHello(const wire::ModemHello& hello, bool from_modem = true);
  void Pump();  // Delivers, reports events, fills granted slots, rearms the timer.
  void SendControl(const wire::ModemControl& control);
  // Logs refused packets: the first at once, then at most a line per 10 s with the counts.
  void NoteRefused(const Status& why);
  // A hello whose modem cannot carry the transport: logged, counted, the connection closed.
  void RefuseHello(const wire::ModemHello& hello, const Status& why);
  // A keepalive every keepalive_s while connection `serial` lasts (and one at once if `now`).
  void ScheduleKeepalive(uint64_t serial, bool now);

  boost::asio::io_context& io_;
  const Clock& clock_;
  Options options_;
  Handlers handlers_;
  boost::asio::ip::tcp::resolver resolver_;
  boost::asio::steady_timer timer_;            // Reconnect and hello timeout.
  boost::asio::steady_timer transport_timer_;  // The transport's NextTimer.
  std::shared_ptr<FramedConnection> connection_;
  std::unique_ptr<link::Transport> transport_;
  std::string mode_;
  std::string last_mode_;
  uint32_t grants_ = 0;
  std::optional<double> bitrate_bps_;
  std::optional<wire::ModemPosition> position_;
  bool pumping_ = false;
  bool pump_again_ = false;
  bool refuse_delivery_ = false;  // Set by RefuseDelivery() during on_payload.
  bool stopped_ = false;
  bool warned_ = false;
  uint64_t connection_serial_ = 0;
  double last_refused_log_s_ = -1e300;
  double last_journal_log_s_ = -1e300;
  uint64_t refused_since_log_ = 0;
  boost::asio::steady_timer keepalive_timer_;
  uint64_t hellos_refused_ = 0;
  std::string link_problem_;
  LogLimiter hello_log_{60.0};
  LogLimiter expiry_log_{10.0};  // Expiries; the application says which partials were lost.
};

// Checks a daemon's `link` block before start (tag_bytes, keepalive_s, partial_mosaic_ttl_s);
// the message names the field. The daemons exit 2 on it, like any config error.
Status ValidateLinkEndpoint(const config::LinkEndpoint& link);

// The client's link figures for a daemon's --stats-json: "mode", "pending_messages",
// "backlog_bytes", "hellos_refused", "problem", "messages_undeliverable", the transport's and ARQ's
// counters (docs/link.md), and "security": whether the link is sealed, the key's fingerprint, and
// what was sealed, opened and refused (docs/security.md).
nlohmann::json LinkClientJson(const LinkClient& link);

}  // namespace fls
