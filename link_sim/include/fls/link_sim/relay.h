// The fls-link-sim relay: listens on a subsea-side and a topside-side TCP port, takes whole
// frames from each side and delivers them to the other through a ChannelDirection, on real
// timers scaled by the injected clock's warp. With `modem` set in the config, frames cross a
// shared modem medium as packets instead (ModemLink; docs/link.md).
// Each port keeps its first connection once it has carried a well-formed frame, against any
// newcomer, until it closes or stays silent for displace_after_idle_s (docs/link.md,
// "Connections"); repeated warnings are rate-limited (log_interval_s).
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/framed_connection.h"
#include "fls/common/status.h"
#include "fls/link_sim/attacker.h"
#include "fls/link_sim/channel.h"
#include "fls/link_sim/modem_link.h"
#include "fls/proto/config.pb.h"

namespace fls::link_sim {

// Checks a config before start, the modem fields too; the message names the field.
Status ValidateConfig(const config::LinkSimConfig& config);

// The one-way delay a config gives: delay_ms if set, else distance_m / sound_speed_mps.
Seconds OneWayDelay(const config::LinkSimConfig& config);

class Relay {
 public:
  // `io` and `clock` must outlive the relay. `config` must be valid.
  Relay(boost::asio::io_context& io, const Clock& clock, config::LinkSimConfig config);
  ~Relay();
  Relay(const Relay&) = delete;
  Relay& operator=(const Relay&) = delete;

  // Binds both ports; an error names the address and port.
  Status Start();
  void Stop();

  unsigned subsea_port() const;
  unsigned topside_port() const;

  // Per-direction statistics, as written by --stats-json (with the connections each port
  // refused and replaced, and the log lines suppressed); with a modem, each direction also
  // has a "medium" object (packets, utilisation, queueing delay, latency percentiles).
  nlohmann::json StatsJson() const;

 private:
  struct Side;
  void Accept(Side& side);
  void OnPayload(Side& from, std::vector<uint8_t> payload);
  void ScheduleDelivery(Side& to);
  void Deliver(Side& to);
  // To `to`'s connection, or held while it has none; `stats` counts a drop.
  void DeliverPayload(Side& to, std::vector<uint8_t> payload, ChannelStats& stats,
                      uint8_t flags = 0);
  // The daemon <-> modem protocol (wire.ModemControl; docs/link.md).
  void SendHello(Side& side);
  void MaybeGrant(Side& side);
  void OnFlagged(Side& from, uint8_t flags, std::vector<uint8_t> payload);
  // A well-formed frame from `from`'s connection: it has proven itself and is alive.
  void Heard(Side& from);
  // A frame refused at the input: counted, logged rate-limited.
  void WarnBadFrame(Side& from, const std::string& what);
  uint64_t LogLinesSuppressed() const;
  void UpdateDistance();
  // The statistics of the frames that travel towards `to`.
  ChannelStats& StatsTowards(Side& to);
  // Modem mode: the timer that drives the medium.
  void ScheduleModem();
  void OnModemTimer();
  // --inject: the attacker's transmissions, while both daemons are connected.
  void ScheduleAttack();
  void OnAttackTimer();

  boost::asio::io_context& io_;
  const Clock& clock_;
  config::LinkSimConfig config_;
  std::unique_ptr<Side> subsea_;
  std::unique_ptr<Side> topside_;
  std::unique_ptr<ModemLink> modem_;  // Null without a modem.
  boost::asio::steady_timer modem_timer_;
  std::unique_ptr<Attacker> attacker_;  // Null without --inject.
  boost::asio::steady_timer attack_timer_;
};

}  // namespace fls::link_sim
