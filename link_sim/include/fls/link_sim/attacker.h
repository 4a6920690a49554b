// An attacker on the acoustic channel (issue 8, item 2; fls-link-sim --inject): it hears every
// packet on the air and transmits its own, for the tests and the soak that show the link's
// security (docs/security.md). Pure logic over mission time, deterministic per seed; the Relay
// feeds it what crosses the medium and delivers what it sends.
//
//   forged    commands it makes up: a GO BACK to a point of its choosing, as a well-formed
//             plaintext modem packet (valid checksum), alternating with a captured command
//             packet whose ciphertext it has altered (the bit-flipping attack on a stream
//             cipher) under a fresh counter. Sent to the vehicle.
//   replay    packets it captured, sent again unchanged, to the end they were meant for; the
//             vessel's commands first, the vehicle's packets when it has none.
//   corrupt   flips 1 to 8 bits of a fraction of the packets in flight and, for a plaintext
//             packet, fixes its CRC-32C so that only a cryptographic check can tell.
#pragma once

#include <cstdint>
#include <deque>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fls/common/clock.h"
#include "fls/common/status.h"
#include "fls/link_sim/loss_model.h"
#include "fls/link_sim/medium.h"
#include "fls/proto/config.pb.h"

namespace fls::link_sim {

// One --inject operand into `attack`: "forged[:N]", "replay[:N]" or "corrupt[:P]".
// InvalidArgument saying what is wrong and what is valid.
Status ParseInjectSpec(const std::string& text, config::LinkSimConfig::Attack* attack);

// True if `config` asks for an attack (its defaults, as --print-config writes them, do not).
bool AttackRequested(const config::LinkSimConfig& config);

// OK, or InvalidArgument naming the field ("inject.corrupt_probability must be in [0, 1]").
Status ValidateAttackConfig(const config::LinkSimConfig::Attack& attack);

struct AttackStats {
  uint64_t forged_sent = 0;    // Forged command packets transmitted.
  uint64_t replayed_sent = 0;  // Captured packets transmitted again.
  uint64_t corrupted = 0;      // Packets in flight whose bits it flipped.
  uint64_t captured = 0;       // Packets it heard.
};

class Attacker {
 public:
  Attacker(const config::LinkSimConfig::Attack& attack, uint64_t seed);

  // A packet `from` sent arrived at the other end; the attacker heard it (and keeps the last
  // few hundred), and may corrupt it in flight: true if it did.
  bool OnPacket(End from, std::vector<uint8_t>* bytes);

  struct Injection {
    End to = End::kSubsea;
    std::vector<uint8_t> bytes;  // A modem packet.
  };
  // What the attacker transmits by `now` (at most one per interval).
  std::vector<Injection> Due(Seconds now, size_t packet_bytes);
  std::optional<Seconds> NextEvent() const;
  bool done() const;

  const AttackStats& stats() const { return stats_; }
  nlohmann::json StatsJson() const;

 private:
  std::optional<Injection> Forge(size_t packet_bytes);
  std::optional<Injection> Replay();

  config::LinkSimConfig::Attack attack_;
  RandomStream rng_;
  std::deque<std::vector<uint8_t>> heard_[2];  // By sending end.
  uint64_t highest_counter_seen_[2] = {0, 0};  // Of sealed packets, by sending end.
  uint64_t ticks_ = 0;                         // Intervals elapsed.
  uint64_t forged_ = 0, replayed_ = 0;
  AttackStats stats_;
};

}  // namespace fls::link_sim
