#include "fls/common/link_client.h"

#include <algorithm>
#include <cmath>

#include "fls/common/envelope.h"
#include "fls/common/framing.h"
#include "fls/common/log.h"

namespace fls {

namespace asio = boost::asio;
using asio::ip::tcp;

link::MessageClass ClassOfKind(wire::MessageKind kind) {
  switch (kind) {
    case wire::KIND_COMMAND:
      return link::MessageClass::kCommand;
    case wire::KIND_COMMAND_ACK:
      return link::MessageClass::kAck;
    case wire::KIND_PARTIAL_SUMMARY:
      return link::MessageClass::kDetection;
    case wire::KIND_PARTIAL_MOSAIC:
      return link::MessageClass::kPartialMosaic;
    case wire::KIND_VEHICLE_STATUS:
    default:
      return link::MessageClass::kStatus;
  }
}

namespace {

// The class of an Envelope's bytes. A detail mosaic (the answer to a RequestDetail) is a
// partial mosaic with `detail` set: it goes last, after the survey's own partials.
link::MessageClass ClassOfEnvelope(std::span<const uint8_t> bytes) {
  wire::Envelope e;
  if (!e.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    return link::MessageClass::kStatus;
  }
  if (e.kind() == wire::KIND_PARTIAL_MOSAIC) {
    wire::PartialMosaic p;
    if (p.ParseFromString(e.payload()) && p.detail()) return link::MessageClass::kDetailMosaic;
  }
  return ClassOfKind(e.kind());
}

}  // namespace

Status ValidateLinkEndpoint(const config::LinkEndpoint& link) {
  if (link.tag_bytes() < link::kMinTagBytes || link.tag_bytes() > link::kMaxTagBytes) {
    return Status::InvalidArgument("link.tag_bytes " + std::to_string(link.tag_bytes()) +
                                   " is outside " + std::to_string(link::kMinTagBytes) + ".." +
                                   std::to_string(link::kMaxTagBytes));
  }
  if (!(link.keepalive_s() >= 0.0) || !std::isfinite(link.keepalive_s())) {
    return Status::InvalidArgument("link.keepalive_s must be >= 0 (0: none), got " +
                                   std::to_string(link.keepalive_s()));
  }
  if (!(link.partial_mosaic_ttl_s() > 0.0) || !std::isfinite(link.partial_mosaic_ttl_s())) {
    return Status::InvalidArgument("link.partial_mosaic_ttl_s must be > 0, got " +
                                   std::to_string(link.partial_mosaic_ttl_s()));
  }
  return Status::Ok();
}

Result<LinkClient::Options> LinkClient::FromConfig(const config::LinkEndpoint& link,
                                                   const std::string& state_dir, link::Role role) {
  Options o;
  o.host = link.host();
  o.port = link.port();
  o.reconnect_interval_s = link.reconnect_interval_s();
  o.max_payload_bytes = link.max_frame_bytes();
  o.transport.state_dir = state_dir;
  o.transport.fec_group = link.fec_group();
  o.transport.role = role;
  o.transport.tag_bytes = link.tag_bytes();
  o.keepalive_s = link.keepalive_s();
  if (Status s = ValidateLinkEndpoint(link); !s.ok()) return s;
  o.transport.policies[static_cast<size_t>(link::MessageClass::kPartialMosaic)].ttl_s =
      link.partial_mosaic_ttl_s();
  if (!link.key_file().empty()) {
    if (state_dir.empty()) {
      return Status::InvalidArgument(
          "link.key_file needs a state directory (--state-dir): the link's counters and replay "
          "window must survive a restart");
    }
    Result<link::LinkKey> key = link::ReadKeyFile(link.key_file());
    if (!key.ok()) return key.status();
    o.transport.key = *key;
  }
  return o;
}

LinkClient::LinkClient(asio::io_context& io, const Clock& clock, Options options)
    : io_(io),
      clock_(clock),
      options_(std::move(options)),
      resolver_(io),
      timer_(io),
      transport_timer_(io),
      keepalive_timer_(io) {}

LinkClient::~LinkClient() { Stop(); }

Status LinkClient::Start(Handlers handlers) {
  handlers_ = std::move(handlers);
  auto transport = link::Transport::Open(options_.transport, clock_.Now());
  if (!transport.ok()) return transport.status();
  if (options_.transport.key) {
    spdlog::info(
        "link: authenticated and encrypted (ChaCha20-Poly1305, {}-byte tags) as the {}, key {}",
        options_.transport.tag_bytes, link::RoleName(options_.transport.role),
        link::KeyFingerprint(*options_.transport.key));
  } else {
    spdlog::warn(
        "link: NOT authenticated or encrypted (no link.key_file / --key-file): anyone on "
        "the channel can read the traffic and send commands");
  }
  transport_ = std::move(transport).value();
  if (!transport_->replay_note().empty()) spdlog::warn("link: {}", transport_->replay_note());
  if (transport_->stats().messages_restored > 0) {
    spdlog::info("link: {} messages ({} bytes) restored from {}",
                 transport_->stats().messages_restored, transport_->pending_bytes(),
                 options_.transport.state_dir);
  }
  Connect();
  return Status::Ok();
}

Status LinkClient::Send(std::vector<uint8_t> envelope) {
  if (!transport_) return Status::Unavailable("link: not started");
  const link::MessageClass c = ClassOfEnvelope(envelope);
  const uint64_t not_persisted = transport_->stats().messages_not_persisted;
  auto id = transport_->Send(clock_.Now(), c, std::move(envelope));
  if (!id.ok()) return id.status();
  if (transport_->stats().messages_not_persisted != not_persisted) {
    // Degraded, and said so: at most a line per 10 s of mission time.
    const double now_s = clock_.Now().count();
    if (now_s - last_journal_log_s_ >= 10.0) {
      last_journal_log_s_ = now_s;
      spdlog::error(
          "link: {} message(s) queued in memory only, not on disk ({}): they go, but a restart "
          "before they are confirmed would lose them",
          transport_->stats().messages_not_persisted, transport_->last_journal_error());
    }
  }
  Pump();
  return Status::Ok();
}

void LinkClient::ReportPosition(double x_m, double y_m, double depth_m) {
  wire::ModemPosition p;
  p.set_x_m(x_m);
  p.set_y_m(y_m);
  p.set_depth_m(depth_m);
  position_ = p;
  if (!connected() || mode_.empty()) return;
  wire::ModemControl control;
  *control.mutable_position() = p;
  SendControl(control);
}

void LinkClient::Stop() {
  stopped_ = true;
  timer_.cancel();
  transport_timer_.cancel();
  keepalive_timer_.cancel();
  resolver_.cancel();
  if (connection_) connection_->Close();
  connection_.reset();
}

size_t LinkClient::backlog_bytes() const {
  return (transport_ ? transport_->pending_bytes() : 0) +
         (connected() ? connection_->queued_bytes() : 0);
}

size_t LinkClient::pending_messages() const {
  return transport_ ? transport_->pending_messages() : 0;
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
          ScheduleReconnect(options_.reconnect_interval_s);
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
                ScheduleReconnect(options_.reconnect_interval_s);
                return;
              }
              warned_ = false;
              OnConnected(FramedConnection::Create(std::move(*socket), options_.max_payload_bytes));
            });
      });
}

void LinkClient::OnConnected(std::shared_ptr<FramedConnection> connection) {
  connection_ = std::move(connection);
  mode_.clear();
  grants_ = 0;
  const uint64_t serial = ++connection_serial_;
  connection_->Start({[this](std::vector<uint8_t> payload) {
                        // A whole message: the frame channel's way (or a legacy peer's),
                        // opened by the transport when the link is sealed.
                        if (transport_->sealer() == nullptr) {
                          if (handlers_.on_payload) handlers_.on_payload(std::move(payload));
                          return;
                        }
                        if (Status s = transport_->OnFrame(clock_.Now(), std::move(payload));
                            !s.ok()) {
                          NoteRefused(s);
                        }
                        Pump();
                      },
                      handlers_.on_bad_frame,
                      [this, serial](const std::string& why) {
                        if (serial != connection_serial_) return;
                        mode_.clear();
                        grants_ = 0;
                        if (handlers_.on_disconnected) handlers_.on_disconnected(why);
                        ScheduleReconnect(options_.reconnect_interval_s);
                      },
                      [this](uint8_t flags, std::vector<uint8_t> payload) {
                        OnFlagged(flags, std::move(payload));
                      }});
  // While the modem's hellos are refused, each retry is not news (RefuseHello logs them).
  if (link_problem_.empty()) spdlog::info("link up: {}:{}", options_.host, options_.port);
  // A peer that does not speak first is a plain frame channel.
  timer_.expires_after(clock_.ToWall(Seconds(options_.hello_timeout_s)));
  timer_.async_wait([this, serial](boost::system::error_code ec) {
    if (ec || stopped_ || serial != connection_serial_ || !mode_.empty() || !connected()) return;
    spdlog::warn("link {}:{}: no modem hello within {} s: sending whole frames", options_.host,
                 options_.port, options_.hello_timeout_s);
    wire::ModemHello frames;
    frames.set_mode("frames");
    OnHello(frames, /*from_modem=*/false);
  });
}

void LinkClient::OnFlagged(uint8_t flags, std::vector<uint8_t> payload) {
  if (flags == kFrameModemPacket) {
    if (mode_ != "packets") {
      if (handlers_.on_bad_frame) handlers_.on_bad_frame("a modem packet before the modem's hello");
      return;
    }
    if (Status s = transport_->OnPacket(clock_.Now(), payload); !s.ok()) {
      if (transport_->sealer() != nullptr) {
        NoteRefused(s);
      } else {
        spdlog::debug("link: packet refused: {}", s.message());
      }
    }
    Pump();
    return;
  }
  if (flags == kFrameModemControl) {
    wire::ModemControl control;
    if (!control.ParseFromArray(payload.data(), static_cast<int>(payload.size()))) {
      if (handlers_.on_bad_frame) {
        handlers_.on_bad_frame("an unreadable modem control message (" +
                               std::to_string(payload.size()) + " bytes)");
      }
      return;
    }
    if (control.has_hello()) OnHello(control.hello());
    if (control.grant_packets() > 0 && mode_ == "packets") {
      grants_ += control.grant_packets();
      Pump();
    }
    return;
  }
  if (handlers_.on_bad_frame) {
    handlers_.on_bad_frame("a frame with unknown flags " + std::to_string(flags));
  }
}

void LinkClient::OnHello(const wire::ModemHello& hello, bool from_modem) {
  timer_.cancel();
  const Seconds now = clock_.Now();
  if (hello.mode() == "packets") {
    // The transport refuses packets too small for its ARQ and seal, or beyond any modem's,
    // and is then as it was.
    if (Status s = transport_->SetModem(now, hello.packet_bytes()); !s.ok()) {
      return RefuseHello(hello, s);
    }
    mode_ = "packets";
    spdlog::info("link: modem {} with {}-byte packets at {} bps{}", hello.preset(),
                 hello.packet_bytes(), hello.bitrate_bps(),
                 hello.full_duplex() ? "" : ", half duplex");
  } else if (hello.mode() == "frames") {
    (void)transport_->SetModem(now, 0);
    mode_ = "frames";
  } else {
    return RefuseHello(hello, Status::InvalidArgument("mode '" + hello.mode() +
                                                      "' is neither packets nor frames"));
  }
  // Only a hello taken sets the bit rate (the link budget reads it).
  if (hello.has_bitrate_bps() && hello.bitrate_bps() > 0 && std::isfinite(hello.bitrate_bps())) {
    bitrate_bps_ = hello.bitrate_bps();
  }
  if (!link_problem_.empty()) {
    spdlog::info("link {}:{}: a usable modem at last; the {} message(s) held go now", options_.host,
                 options_.port, transport_->pending_messages());
    link_problem_.clear();
  }
  last_mode_ = mode_;
  // A peer that does not speak the modem protocol gets no keepalives.
  if (from_modem) ScheduleKeepalive(connection_serial_, /*now=*/connected());
  if (position_) ReportPosition(position_->x_m(), position_->y_m(), position_->depth_m());
  if (handlers_.on_connected) handlers_.on_connected();
  Pump();
}

void LinkClient::RefuseHello(const wire::ModemHello& hello, const Status& why) {
  ++hellos_refused_;
  link_problem_ = "modem hello refused (" + std::to_string(hello.packet_bytes()) + "-byte packets" +
                  (hello.preset().empty() ? "" : ", " + hello.preset()) + "): " + why.message();
  uint64_t suppressed = 0;
  if (hello_log_.Allow(clock_.Now().count(), &suppressed)) {
    spdlog::error(
        "link {}:{}: {}; nothing is sent through it and the {} message(s) queued wait for a "
        "modem that can carry them (trying again every {} s; {} refused so far){}",
        options_.host, options_.port, link_problem_, transport_->pending_messages(),
        std::max(options_.reconnect_interval_s, options_.refused_retry_s), hellos_refused_,
        SuppressedNote(suppressed));
  }
  mode_.clear();
  last_mode_ = "refused";
  grants_ = 0;
  ++connection_serial_;  // The closed connection's handlers do nothing more.
  if (connection_) connection_->Close();
  ScheduleReconnect(std::max(options_.reconnect_interval_s, options_.refused_retry_s));
}

void LinkClient::ScheduleKeepalive(uint64_t serial, bool now) {
  if (options_.keepalive_s <= 0.0 || stopped_) return;
  if (now) {
    // At once too: the modem keeps a connection against newcomers once it has carried a frame.
    wire::ModemControl control;
    control.set_keepalive(true);
    SendControl(control);
  }
  keepalive_timer_.expires_after(clock_.ToWall(Seconds(options_.keepalive_s)));
  keepalive_timer_.async_wait([this, serial](boost::system::error_code ec) {
    if (ec || stopped_ || serial != connection_serial_ || !connected() || mode_.empty()) return;
    wire::ModemControl control;
    control.set_keepalive(true);
    SendControl(control);
    ScheduleKeepalive(serial, false);
  });
}

void LinkClient::NoteRefused(const Status& why) {
  ++refused_since_log_;
  const double now_s = clock_.Now().count();
  if (now_s - last_refused_log_s_ < 10.0) return;
  const link::SealStats& s = transport_->sealer()->stats();
  spdlog::warn(
      "link: refused {} packet(s) since the last report, none acted upon: {}; in all {} failed "
      "authentication, {} replays, {} plaintext, {} malformed",
      refused_since_log_, why.message(), s.refused_forged, s.refused_replayed, s.refused_plain,
      s.refused_malformed);
  last_refused_log_s_ = now_s;
  refused_since_log_ = 0;
}

void LinkClient::SendControl(const wire::ModemControl& control) {
  const std::string bytes = control.SerializeAsString();
  connection_->Send(std::span(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()),
                    kFrameModemControl);
}

void LinkClient::Pump() {
  if (!transport_ || stopped_) return;
  if (pumping_) {  // A handler below sent a message: go round once more.
    pump_again_ = true;
    return;
  }
  pumping_ = true;
  do {
    pump_again_ = false;
    const Seconds now = clock_.Now();
    // Delivered first: an ACK goes only for what the application kept.
    transport_->Deliver([this](link::DeliveredMessage& message) {
      refuse_delivery_ = false;
      if (handlers_.on_payload) handlers_.on_payload(std::move(message.bytes));
      return !std::exchange(refuse_delivery_, false);
    });
    if (mode_ == "frames" && connected()) {
      for (auto& bytes : transport_->TakeForFrames(now)) connection_->Send(bytes);
    }
    while (mode_ == "packets" && connected() && grants_ > 0) {
      auto packet = transport_->NextPacket(now);
      if (!packet) break;
      connection_->Send(*packet, kFrameModemPacket);
      --grants_;
    }
    for (const link::TransportEvent& e : transport_->TakeEvents(now)) {
      uint64_t suppressed = 0;
      if (e.kind == link::TransportEvent::Kind::kExpired &&
          expiry_log_.Allow(now.count(), &suppressed)) {
        spdlog::warn("link: message {} ({}, {} bytes) expired after {:.0f} s unconfirmed{}", e.id,
                     link::MessageClassName(e.message_class), e.bytes, e.age_s,
                     SuppressedNote(suppressed));
      }
      if (handlers_.on_event) handlers_.on_event(e);
    }
  } while (pump_again_);
  pumping_ = false;
  // Wake for the transport's next timer (a retransmission, a delayed ACK, a TTL).
  transport_timer_.cancel();
  const Seconds now = clock_.Now();
  if (std::optional<Seconds> t = transport_->NextTimer(now)) {
    // Due now but nothing can go (no slot granted, or the link down): the next grant or
    // connection pumps again; meanwhile look again in a second, for TTLs running out.
    Seconds wait = std::max(Seconds(0), *t - now);
    if (*t <= now) wait = Seconds(1.0);
    transport_timer_.expires_after(clock_.ToWall(wait));
    transport_timer_.async_wait([this](boost::system::error_code ec) {
      if (!ec) Pump();
    });
  }
}

nlohmann::json LinkClientJson(const LinkClient& link) {
  nlohmann::json j{{"mode", link.last_mode()},
                   {"pending_messages", link.pending_messages()},
                   {"backlog_bytes", link.backlog_bytes()},
                   {"hellos_refused", link.hellos_refused()},
                   {"problem", link.link_problem()},
                   {"messages_undeliverable", link.messages_undeliverable()}};
  const link::Transport* t = link.transport();
  if (t == nullptr) return j;
  const link::TransportStats& s = t->stats();
  j["messages_queued"] = s.messages_queued;
  j["messages_restored"] = s.messages_restored;
  j["messages_confirmed"] = s.messages_confirmed;
  j["messages_expired"] = s.messages_expired;
  j["messages_framed"] = s.messages_framed;
  j["messages_delivered"] = s.messages_delivered;
  j["messages_duplicate"] = s.messages_duplicate;
  j["messages_refused_by_receiver"] = s.messages_refused_by_receiver;
  j["packets_out"] = s.packets_out;
  j["packets_in"] = s.packets_in;
  j["packets_refused"] = s.packets_refused;
  j["journal_errors"] = s.journal_errors;
  j["messages_not_persisted"] = s.messages_not_persisted;
  if (const link::Sealer* sealer = t->sealer()) {
    const link::SealStats& ss = sealer->stats();
    j["security"] = {{"sealed", true},
                     {"tag_bytes", sealer->tag_bytes()},
                     {"key_fingerprint", link::KeyFingerprint(*link.options().transport.key)},
                     {"sealed_out", ss.sealed},
                     {"opened", ss.opened},
                     {"refused_forged", ss.refused_forged},
                     {"refused_replayed", ss.refused_replayed},
                     {"refused_plain", ss.refused_plain},
                     {"refused_malformed", ss.refused_malformed},
                     {"persist_errors", ss.persist_errors}};
  } else {
    j["security"] = {{"sealed", false}};
  }
  if (const link::ArqSender* a = t->sender()) {
    const link::ArqSenderStats& as = a->stats();
    j["arq"] = {{"packet_bytes", t->packet_bytes()},
                {"packets_sent", as.packets_sent},
                {"fragments_retransmitted", as.fragments_retransmitted},
                {"batches_sent", as.batches_sent},
                {"timeouts", as.timeouts},
                {"acks_received", as.acks_received},
                {"rto_s", a->rto_s()},
                {"srtt_s", a->srtt_s().value_or(0.0)}};
  }
  if (const link::ArqReceiver* r = t->receiver()) {
    const link::ArqReceiverStats& rs = r->stats();
    j["arq_receiver"] = {{"packets_received", rs.packets_received},
                         {"packets_refused", rs.packets_refused},
                         {"fragments_duplicate", rs.fragments_duplicate},
                         {"messages_delivered", rs.messages_delivered},
                         {"acks_sent", rs.acks_sent}};
  }
  return j;
}

void LinkClient::ScheduleReconnect(double after_s) {
  if (stopped_) return;
  timer_.expires_after(clock_.ToWall(Seconds(after_s)));
  timer_.async_wait([this](boost::system::error_code ec) {
    if (!ec) Connect();
  });
}

}  // namespace fls
