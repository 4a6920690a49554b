#include "fls/link_sim/relay.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <optional>

#include "fls/common/framing.h"
#include "fls/common/log.h"
#include "fls/proto/wire.pb.h"

namespace fls::link_sim {

namespace asio = boost::asio;
using asio::ip::tcp;

// One end of the link: its listening socket, its current connection, and the channel
// direction that carries frames *towards* it.
struct Relay::Side {
  Side(asio::io_context& io, std::string side_name, const config::LinkSimConfig& c)
      : name(std::move(side_name)),
        acceptor(io),
        timer(io),
        inbound(c.bitrate_bps(), OneWayDelay(c), c.max_queued_frames(), kFrameHeaderBytes),
        connection_log(c.log_interval_s()),
        disconnect_log(c.log_interval_s()),
        refused_log(c.log_interval_s()),
        frame_log(c.log_interval_s()),
        packet_log(c.log_interval_s()),
        queue_log(c.log_interval_s()) {}
  std::string name;
  tcp::acceptor acceptor;
  asio::steady_timer timer;
  std::shared_ptr<FramedConnection> connection;
  ChannelDirection inbound;  // Frames on their way to this side.
  // Arrived while this side had no connection: frame flags and payload.
  std::deque<std::pair<uint8_t, std::vector<uint8_t>>> waiting;
  Side* peer = nullptr;
  End end = End::kSubsea;  // Which end of the medium this side is.
  uint64_t connections = 0;
  uint32_t granted = 0;  // Packet slots granted to the daemon and not used yet.
  std::optional<wire::ModemPosition> position;
  uint64_t packets_refused = 0;  // Modem packets it sent that the modem could not take.
  // The current connection has carried a well-formed frame (a modem packet, a control message
  // or a whole frame): it is kept against newcomers while it is not silent (docs/link.md).
  bool proven = false;
  Seconds last_heard{0.0};            // Its last well-formed frame (or its accept), mission time.
  uint64_t connections_refused = 0;   // Newcomers refused: the kept connection was alive.
  uint64_t connections_replaced = 0;  // Connections a newcomer replaced (unproven or silent).
  // Rate limits of this side's repeated log lines.
  LogLimiter connection_log;  // Connected / replaced.
  LogLimiter disconnect_log;  // Disconnected.
  LogLimiter refused_log;     // Newcomers refused.
  LogLimiter frame_log;       // Bad frames, unreadable control messages, unknown flags.
  LogLimiter packet_log;      // Modem packets refused.
  LogLimiter queue_log;       // Transmit queue full.
};

Status ValidateConfig(const config::LinkSimConfig& c) {
  if (!(c.bitrate_bps() > 0.0) || !std::isfinite(c.bitrate_bps())) {
    return Status::InvalidArgument("bitrate_bps must be > 0, got " +
                                   std::to_string(c.bitrate_bps()));
  }
  if (c.has_delay_ms() && (!(c.delay_ms() >= 0.0) || !std::isfinite(c.delay_ms()))) {
    return Status::InvalidArgument("delay_ms must be >= 0, got " + std::to_string(c.delay_ms()));
  }
  if (!(c.distance_m() >= 0.0)) {
    return Status::InvalidArgument("distance_m must be >= 0, got " +
                                   std::to_string(c.distance_m()));
  }
  if (!(c.sound_speed_mps() > 0.0)) return Status::InvalidArgument("sound_speed_mps must be > 0");
  if (c.subsea_port() > 65535) return Status::InvalidArgument("subsea_port must be 0..65535");
  if (c.topside_port() > 65535) return Status::InvalidArgument("topside_port must be 0..65535");
  if (c.subsea_port() != 0 && c.subsea_port() == c.topside_port()) {
    return Status::InvalidArgument("subsea_port and topside_port must differ");
  }
  if (c.max_frame_bytes() < 64) return Status::InvalidArgument("max_frame_bytes must be >= 64");
  if (c.max_queued_frames() < 1) return Status::InvalidArgument("max_queued_frames must be >= 1");
  if (!(c.warp() > 0.0)) return Status::InvalidArgument("warp must be > 0");
  if (!(c.displace_after_idle_s() > 0.0)) {
    return Status::InvalidArgument("displace_after_idle_s must be > 0, got " +
                                   std::to_string(c.displace_after_idle_s()));
  }
  if (!(c.log_interval_s() >= 0.0) || !std::isfinite(c.log_interval_s())) {
    return Status::InvalidArgument("log_interval_s must be >= 0, got " +
                                   std::to_string(c.log_interval_s()));
  }
  if (c.modem().empty()) {
    if (UsesModemFields(c) || c.live_distance() || AttackRequested(c)) {
      return Status::InvalidArgument(
          "impairments, full_duplex, modem_*, live_distance and inject apply only with modem set "
          "(a preset named in --help, e.g. clean-5400)");
    }
    return Status::Ok();
  }
  if (c.has_inject()) {
    if (Status s = ValidateAttackConfig(c.inject()); !s.ok()) return s;
  }
  Result<MediumSettings> settings = MediumSettingsFromConfig(c);
  return settings.ok() ? Status::Ok() : settings.status();
}

Seconds OneWayDelay(const config::LinkSimConfig& c) {
  if (c.has_delay_ms()) return Seconds(c.delay_ms() / 1000.0);
  return Seconds(c.distance_m() / c.sound_speed_mps());
}

Relay::Relay(asio::io_context& io, const Clock& clock, config::LinkSimConfig config)
    : io_(io), clock_(clock), config_(std::move(config)), modem_timer_(io), attack_timer_(io) {
  subsea_ = std::make_unique<Side>(io_, "subsea", config_);
  topside_ = std::make_unique<Side>(io_, "topside", config_);
  subsea_->peer = topside_.get();
  topside_->peer = subsea_.get();
  subsea_->end = End::kSubsea;
  topside_->end = End::kTopside;
  if (!config_.modem().empty()) {
    Result<MediumSettings> settings = MediumSettingsFromConfig(config_);
    assert(settings.ok() && "the config must have passed ValidateConfig");
    Result<ModemLink> link =
        ModemLink::Create(*settings, config_.max_frame_bytes(), config_.max_queued_frames());
    assert(link.ok());
    modem_ = std::make_unique<ModemLink>(std::move(*link));
    if (AttackRequested(config_)) {
      attacker_ = std::make_unique<Attacker>(config_.inject(), config_.seed());
    }
  }
}

Relay::~Relay() = default;

Status Relay::Start() {
  boost::system::error_code ec;
  const auto address = asio::ip::make_address(config_.bind_address(), ec);
  if (ec)
    return Status::InvalidArgument("bind_address '" + config_.bind_address() +
                                   "': " + ec.message());
  for (auto [side, port] : {std::pair{subsea_.get(), config_.subsea_port()},
                            std::pair{topside_.get(), config_.topside_port()}}) {
    const tcp::endpoint ep(address, static_cast<unsigned short>(port));
    side->acceptor.open(ep.protocol(), ec);
    if (!ec) side->acceptor.set_option(tcp::acceptor::reuse_address(true), ec);
    if (!ec) side->acceptor.bind(ep, ec);
    if (!ec) side->acceptor.listen(asio::socket_base::max_listen_connections, ec);
    if (ec) {
      return Status::Unavailable(side->name + " port " + config_.bind_address() + ":" +
                                 std::to_string(port) + ": " + ec.message());
    }
    Accept(*side);
  }
  if (attacker_) ScheduleAttack();
  return Status::Ok();
}

void Relay::Stop() {
  for (Side* side : {subsea_.get(), topside_.get()}) {
    boost::system::error_code ignored;
    side->acceptor.close(ignored);
    side->timer.cancel();
    modem_timer_.cancel();
    attack_timer_.cancel();
    if (side->connection) side->connection->Close();
    side->connection.reset();
  }
}

unsigned Relay::subsea_port() const { return subsea_->acceptor.local_endpoint().port(); }
unsigned Relay::topside_port() const { return topside_->acceptor.local_endpoint().port(); }

void Relay::Accept(Side& side) {
  side.acceptor.async_accept([this, &side](boost::system::error_code ec, tcp::socket socket) {
    if (ec) {
      if (ec != asio::error::operation_aborted) {
        spdlog::warn("{} side: accept failed: {}", side.name, ec.message());
        Accept(side);
      }
      return;
    }
    const Seconds now = clock_.Now();
    uint64_t suppressed = 0;
    if (side.connection && side.connection->open()) {
      const double silent_s = (now - side.last_heard).count();
      if (side.proven && silent_s < config_.displace_after_idle_s()) {
        // The daemon holding this port has carried traffic and is alive: keep it.
        ++side.connections_refused;
        boost::system::error_code ignored;
        const auto from = socket.remote_endpoint(ignored);
        socket.close(ignored);
        if (side.refused_log.Allow(now.count(), &suppressed)) {
          spdlog::warn(
              "{} side: refused a connection from {}:{}: {} holds this port (it has carried "
              "traffic, last {:.1f} s ago); {} refused so far{}",
              side.name, from.address().to_string(), from.port(), side.connection->peer(), silent_s,
              side.connections_refused, SuppressedNote(suppressed));
        }
        Accept(side);
        return;
      }
      ++side.connections_replaced;
      if (side.connection_log.Allow(now.count(), &suppressed)) {
        spdlog::warn("{} side: a new connection replaces {} ({}){}", side.name,
                     side.connection->peer(),
                     side.proven ? "silent for " + std::to_string(silent_s) + " s"
                                 : "it has carried nothing yet",
                     SuppressedNote(suppressed));
      }
      side.connection->Close();
    }
    side.connection = FramedConnection::Create(std::move(socket), config_.max_frame_bytes());
    side.proven = false;
    side.last_heard = now;
    ++side.connections;
    if (side.connection_log.Allow(now.count(), &suppressed)) {
      spdlog::info("{} side: connected from {}{}", side.name, side.connection->peer(),
                   SuppressedNote(suppressed));
    }
    auto* conn = side.connection.get();
    side.granted = 0;
    side.connection->Start(
        {[this, &side](std::vector<uint8_t> payload) { OnPayload(side, std::move(payload)); },
         [this, &side](const std::string& what) {
           ++StatsTowards(*side.peer).frames_bad;
           uint64_t n = 0;
           if (side.frame_log.Allow(clock_.Now().count(), &n)) {
             spdlog::warn("{} side: refused a frame: {}{}", side.name, what, SuppressedNote(n));
           }
         },
         [this, &side, conn](const std::string& why) {
           uint64_t n = 0;
           if (side.disconnect_log.Allow(clock_.Now().count(), &n)) {
             spdlog::info("{} side: disconnected: {}{}", side.name, why, SuppressedNote(n));
           }
           if (side.connection.get() == conn) {
             side.connection.reset();
             side.granted = 0;
           }
         },
         [this, &side](uint8_t flags, std::vector<uint8_t> payload) {
           OnFlagged(side, flags, std::move(payload));
         }});
    SendHello(side);
    // Frames that arrived while this side was away.
    while (!side.waiting.empty() && side.connection) {
      side.connection->Send(side.waiting.front().second, side.waiting.front().first);
      side.waiting.pop_front();
    }
    MaybeGrant(side);
    Accept(side);
  });
}

void Relay::SendHello(Side& side) {
  wire::ModemControl control;
  wire::ModemHello* hello = control.mutable_hello();
  if (modem_) {
    const ModemConfig& m = modem_->modem();
    hello->set_mode("packets");
    hello->set_packet_bytes(static_cast<uint32_t>(m.packet_bytes));
    hello->set_bitrate_bps(m.bitrate_bps);
    hello->set_full_duplex(m.full_duplex);
    hello->set_preset(config_.modem());
  } else {
    hello->set_mode("frames");
    hello->set_bitrate_bps(config_.bitrate_bps());
    hello->set_full_duplex(true);
  }
  const std::string bytes = control.SerializeAsString();
  side.connection->Send(std::span(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()),
                        kFrameModemControl);
}

void Relay::MaybeGrant(Side& side) {
  // One packet slot at a time, and only once the previous packet has gone on air: what waits
  // here cannot be overtaken, so a daemon's urgent message waits behind at most the packet on
  // air and the one granted (as a real modem asks its host for data when it is ready).
  if (!modem_ || !side.connection || !side.connection->open() || side.granted > 0) return;
  modem_->medium().Advance(clock_.Now());
  if (modem_->medium().queued(side.end) > 0) return;
  side.granted = 1;
  wire::ModemControl control;
  control.set_grant_packets(1);
  const std::string bytes = control.SerializeAsString();
  side.connection->Send(std::span(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()),
                        kFrameModemControl);
}

void Relay::Heard(Side& from) {
  from.proven = true;
  from.last_heard = clock_.Now();
}

void Relay::WarnBadFrame(Side& from, const std::string& what) {
  ++StatsTowards(*from.peer).frames_bad;
  uint64_t n = 0;
  if (from.frame_log.Allow(clock_.Now().count(), &n)) {
    spdlog::warn("{} side: {}: refused{}", from.name, what, SuppressedNote(n));
  }
}

void Relay::OnFlagged(Side& from, uint8_t flags, std::vector<uint8_t> payload) {
  if (flags == kFrameModemPacket) {
    if (!modem_) return WarnBadFrame(from, "a modem packet on a frame channel (no --modem)");
    Heard(from);
    from.granted = from.granted > 0 ? from.granted - 1 : 0;
    if (Status s = modem_->OfferPacket(clock_.Now(), from.end, std::move(payload)); !s.ok()) {
      ++from.packets_refused;
      uint64_t n = 0;
      if (from.packet_log.Allow(clock_.Now().count(), &n)) {
        spdlog::warn("{} side: modem packet refused: {}{}", from.name, s.message(),
                     SuppressedNote(n));
      }
    }
    ScheduleModem();
    MaybeGrant(from);
    return;
  }
  if (flags == kFrameModemControl) {
    wire::ModemControl control;
    if (!control.ParseFromArray(payload.data(), static_cast<int>(payload.size()))) {
      return WarnBadFrame(from, "an unreadable modem control message (" +
                                    std::to_string(payload.size()) + " bytes)");
    }
    Heard(from);
    if (control.has_position()) {
      const auto& p = control.position();
      if (std::isfinite(p.x_m()) && std::isfinite(p.y_m()) && std::isfinite(p.depth_m())) {
        from.position = p;
        UpdateDistance();
      }
    }
    return;
  }
  WarnBadFrame(from, "a frame with unknown flags " + std::to_string(flags));
}

void Relay::UpdateDistance() {
  if (!modem_ || !config_.live_distance() || !subsea_->position || !topside_->position) return;
  const auto& a = *subsea_->position;
  const auto& b = *topside_->position;
  const double d = std::sqrt((a.x_m() - b.x_m()) * (a.x_m() - b.x_m()) +
                             (a.y_m() - b.y_m()) * (a.y_m() - b.y_m()) +
                             (a.depth_m() - b.depth_m()) * (a.depth_m() - b.depth_m()));
  modem_->medium().SetDistance(clock_.Now(), d);
  ScheduleModem();
}

ChannelStats& Relay::StatsTowards(Side& to) {
  if (modem_) return modem_->mutable_frame_stats(Other(to.end));
  return to.inbound.mutable_stats();
}

void Relay::OnPayload(Side& from, std::vector<uint8_t> payload) {
  Side& to = *from.peer;
  Heard(from);
  uint64_t n = 0;
  if (modem_) {
    if (!modem_->OfferFrame(clock_.Now(), from.end, payload)) {
      if (from.queue_log.Allow(clock_.Now().count(), &n)) {
        spdlog::warn("{} -> {}: modem transmit queue full ({} packets), frame dropped{}", from.name,
                     to.name, config_.max_queued_frames(), SuppressedNote(n));
      }
      return;
    }
    ScheduleModem();
    return;
  }
  if (!to.inbound.Offer(clock_.Now(), std::move(payload))) {
    if (from.queue_log.Allow(clock_.Now().count(), &n)) {
      spdlog::warn("{} -> {}: transmit queue full ({} frames), frame dropped{}", from.name, to.name,
                   config_.max_queued_frames(), SuppressedNote(n));
    }
    return;
  }
  ScheduleDelivery(to);
}

void Relay::ScheduleDelivery(Side& to) {
  const auto next = to.inbound.NextArrival();
  if (!next) return;
  to.timer.expires_after(clock_.ToWall(*next - clock_.Now()));
  to.timer.async_wait([this, &to](boost::system::error_code ec) {
    if (!ec) Deliver(to);
  });
}

void Relay::Deliver(Side& to) {
  for (auto& payload : to.inbound.TakeArrived(clock_.Now())) {
    DeliverPayload(to, std::move(payload), to.inbound.mutable_stats());
  }
  ScheduleDelivery(to);
}

void Relay::DeliverPayload(Side& to, std::vector<uint8_t> payload, ChannelStats& stats,
                           uint8_t flags) {
  if (to.connection && to.connection->open()) {
    to.connection->Send(payload, flags);
  } else if (to.waiting.size() < config_.max_queued_frames()) {
    to.waiting.emplace_back(flags, std::move(payload));
  } else {
    ++stats.frames_dropped;
  }
}

void Relay::ScheduleModem() {
  const auto next = modem_->NextEvent();
  if (!next) {
    modem_timer_.cancel();
    return;
  }
  const Seconds wait = std::max(Seconds(0), *next - clock_.Now());
  modem_timer_.expires_after(clock_.ToWall(wait));
  modem_timer_.async_wait([this](boost::system::error_code ec) {
    if (!ec) OnModemTimer();
  });
}

void Relay::OnModemTimer() {
  const Seconds now = clock_.Now();
  for (Side* to : {topside_.get(), subsea_.get()}) {
    for (auto& arrival : modem_->TakeFrames(now, to->end)) {
      if (attacker_ && arrival.flags == kFrameModemPacket) {
        (void)attacker_->OnPacket(Other(to->end), &arrival.payload);
      }
      DeliverPayload(*to, std::move(arrival.payload), modem_->mutable_frame_stats(Other(to->end)),
                     arrival.flags);
    }
  }
  MaybeGrant(*subsea_);
  MaybeGrant(*topside_);
  ScheduleModem();
}

void Relay::ScheduleAttack() {
  const std::optional<Seconds> next = attacker_->NextEvent();
  if (!next) return;
  attack_timer_.expires_after(clock_.ToWall(std::max(Seconds(0), *next - clock_.Now())));
  attack_timer_.async_wait([this](boost::system::error_code ec) {
    if (!ec) OnAttackTimer();
  });
}

void Relay::OnAttackTimer() {
  auto up = [](const Side& s) { return s.connection && s.connection->open(); };
  if (!up(*subsea_) || !up(*topside_)) {
    // Nobody to attack (or to capture from): try again in a second of mission time.
    attack_timer_.expires_after(clock_.ToWall(Seconds(1.0)));
    attack_timer_.async_wait([this](boost::system::error_code ec) {
      if (!ec) OnAttackTimer();
    });
    return;
  }
  for (Attacker::Injection& i : attacker_->Due(clock_.Now(), modem_->modem().packet_bytes)) {
    Side& to = i.to == End::kSubsea ? *subsea_ : *topside_;
    to.connection->Send(i.bytes, kFrameModemPacket);
  }
  ScheduleAttack();
}

uint64_t Relay::LogLinesSuppressed() const {
  uint64_t n = 0;
  for (const Side* side : {subsea_.get(), topside_.get()}) {
    for (const LogLimiter* l : {&side->connection_log, &side->disconnect_log, &side->refused_log,
                                &side->frame_log, &side->packet_log, &side->queue_log}) {
      n += l->suppressed_total();
    }
  }
  return n;
}

nlohmann::json Relay::StatsJson() const {
  const Seconds now = clock_.Now();
  auto direction = [this, now](const Side& to) {
    const ChannelStats s = modem_ ? modem_->frame_stats(Other(to.end)) : to.inbound.stats();
    nlohmann::json j{{"frames_offered", s.frames_offered},
                     {"bytes_offered", s.bytes_offered},
                     {"frames_delivered", s.frames_delivered},
                     {"bytes_delivered", s.bytes_delivered},
                     {"frames_dropped", s.frames_dropped},
                     {"frames_bad", s.frames_bad},
                     {"busy_s", s.busy_s},
                     {"max_latency_s", s.max_latency_s}};
    if (modem_) j["medium"] = modem_->MediumJson(now, Other(to.end));
    return j;
  };
  nlohmann::json stats{
      {"bitrate_bps", config_.bitrate_bps()},
      {"delay_s", OneWayDelay(config_).count()},
      {"mission_time_s", now.count()},
      {"subsea_to_topside", direction(*topside_)},
      {"topside_to_subsea", direction(*subsea_)},
      {"subsea_connections", subsea_->connections},
      {"topside_connections", topside_->connections},
      {"subsea_connections_refused", subsea_->connections_refused},
      {"topside_connections_refused", topside_->connections_refused},
      {"subsea_connections_replaced", subsea_->connections_replaced},
      {"topside_connections_replaced", topside_->connections_replaced},
      {"log_lines_suppressed", LogLinesSuppressed()},
      {"subsea_connected", subsea_->connection != nullptr && subsea_->connection->open()},
      {"topside_connected", topside_->connection != nullptr && topside_->connection->open()},
  };
  if (modem_) {
    const ModemConfig& m = modem_->modem();
    stats["bitrate_bps"] = m.bitrate_bps;
    stats["delay_s"] = PropagationDelay(m, modem_->medium().distance_m()).count();
    stats["modem"] = nlohmann::json{{"preset", config_.modem()},
                                    {"packet_bytes", m.packet_bytes},
                                    {"preamble_s", m.preamble_s},
                                    {"turnaround_s", m.turnaround_s},
                                    {"full_duplex", m.full_duplex},
                                    {"distance_m", modem_->medium().distance_m()},
                                    {"live_distance", config_.live_distance()},
                                    {"seed", config_.seed()},
                                    {"subsea_packets_refused", subsea_->packets_refused},
                                    {"topside_packets_refused", topside_->packets_refused}};
  }
  if (attacker_) stats["inject"] = attacker_->StatsJson();
  return stats;
}

}  // namespace fls::link_sim
