// The shared acoustic (or optical) medium between the vehicle and the vessel, as pure logic over
// mission time and a seed (issue 6, items 1 and 2): no sockets, clocks, sleeps or threads.
//
// A modem sends packets of at most `packet_bytes`; each costs `preamble_s` + 8 bytes / bitrate on
// air and arrives `distance_m / propagation_speed_mps` after its last bit left.
//
// Half duplex (the default): one transmission at a time. Back-to-back packets in one direction
// follow each other at once; a change of direction waits until the last packet has fully arrived
// at the far end (a half-duplex modem cannot receive while it transmits) plus `turnaround_s`.
// When both ends have packets waiting as the medium frees, the end that did not send last goes
// next (one packet per turn). Full duplex: each direction is its own transmitter.
//
// Each direction then applies its impairments to every packet on air, in this order: outages
// (a packet whose air time overlaps an outage window is lost), the loss model, and for delivered
// packets corruption (1 to 3 distinct bits flipped, length kept), reordering (held back
// `reorder_delay_s`, so later packets overtake it) and duplication (a second copy with the same
// arrival time). Every random draw comes from a stream keyed by (seed, purpose, direction,
// packet number), so one seed fixes every outcome, and enabling one impairment does not change
// the outcomes of another.
//
// Time: every call takes mission time `now`, non-decreasing across calls (going back is a bug).
// Which packet goes on air next is decided when the medium frees, from the packets offered by
// then; calling later gives the same result as calling at that moment.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "fls/common/clock.h"
#include "fls/common/status.h"
#include "fls/link_sim/loss_model.h"

namespace fls::link_sim {

// The two ends of the link. Statistics and impairments are indexed by the sending end.
enum class End : uint8_t { kSubsea = 0, kTopside = 1 };
constexpr End Other(End end) { return end == End::kSubsea ? End::kTopside : End::kSubsea; }
std::string_view EndName(End end);  // "subsea" / "topside".

struct ModemConfig {
  double bitrate_bps = 5400.0;  // > 0: the rate of the payload bits.
  size_t packet_bytes = 2048;   // >= 1: the largest payload of one modem packet.
  double preamble_s = 0.0;      // >= 0: fixed air time per packet (probe, sync, header).
  double turnaround_s = 0.0;    // >= 0: half duplex, the guard before a change of direction.
  bool full_duplex = false;
  double propagation_speed_mps = 1500.0;  // > 0: sound in sea water; ~2.25e8 for light.
  double distance_m = 1000.0;             // >= 0: the initial range; Medium::SetDistance moves it.
  // >= 1: packets waiting per end (not yet on air); beyond that Offer refuses.
  size_t max_queued_packets = std::numeric_limits<size_t>::max();
};

// OK, or InvalidArgument naming the field ("modem.bitrate_bps must be > 0 (got 0)").
Status ValidateModemConfig(const ModemConfig& modem);

// preamble_s + 8 * payload_bytes / bitrate_bps.
Seconds AirTime(const ModemConfig& modem, size_t payload_bytes);
// distance_m / propagation_speed_mps.
Seconds PropagationDelay(const ModemConfig& modem, double distance_m);

// Named modems (distance 1,000 m for acoustic ones):
//   micromodem-rate1: 192 B packets, 3.07 s per full packet: a 0.30 s probe + null, then
//                     1,536 bits in 2.77 s (554.5 bps); half duplex, 0.5 s turnaround.
//   micromodem-rate5: 2,048 B packets, 3.0 s per full packet: 0.30 s probe + null, then
//                     16,384 bits in 2.70 s (6,068 bps); half duplex, 0.5 s turnaround.
//   fsk-80bps:        32 B frames at 80 bps, no separate preamble (3.2 s per frame); half
//                     duplex, 0.5 s turnaround.
//   optical:          10 Mbps, 1,024 B packets, 100 us preamble, 50 m at 2.25e8 m/s, half
//                     duplex, 1 ms turnaround.
//   clean-5400:       5,400 bps, 2,048 B packets, no preamble or turnaround, 1,000 m, half
//                     duplex (the benchmark cases' link).
// NotFound listing the valid names for any other name.
Result<ModemConfig> ModemPreset(std::string_view name);
const std::vector<std::string>& ModemPresetNames();

// Nothing sent with air time overlapping [start_s, end_s) of mission time gets through.
struct Outage {
  double start_s = 0.0;
  double end_s = 0.0;
};

// What one direction does to the packets it carries.
struct ImpairmentConfig {
  LossModel loss = NoLoss{};
  std::vector<Outage> outages;          // Each start_s < end_s; any order, may overlap.
  double corruption_probability = 0.0;  // Delivered with 1-3 bits flipped.
  double duplicate_probability = 0.0;   // Delivered twice.
  double reorder_probability = 0.0;     // Held back reorder_delay_s.
  double reorder_delay_s = 0.0;         // >= 0.
};

// OK, or InvalidArgument naming the field under `field_prefix`
// ("impairments.corruption_probability must be ...").
Status ValidateImpairmentConfig(const ImpairmentConfig& impairments,
                                const std::string& field_prefix = "impairments");

// A packet as the receiving end gets it.
struct ArrivedPacket {
  std::vector<uint8_t> bytes;  // Corrupted ones have bits flipped, never a changed length.
  uint64_t sequence = 0;       // Per sending end, from 0, in offer order (refused ones skipped).
  Seconds offered{0};
  Seconds arrival{0};
  bool corrupted = false;
  bool duplicate = false;  // The second copy; the first has duplicate == false.
  bool reordered = false;  // Held back by reorder_delay_s.
};

// Counters of one direction (indexed by the sending end).
struct DirectionStats {
  uint64_t packets_offered = 0;  // Every Offer, refused ones included.
  uint64_t bytes_offered = 0;
  uint64_t packets_refused = 0;  // Empty, larger than packet_bytes, or the queue full.
  uint64_t packets_sent = 0;     // Put on air.
  uint64_t bytes_sent = 0;
  uint64_t packets_lost = 0;         // By the loss model.
  uint64_t packets_lost_outage = 0;  // By an outage (not counted in packets_lost).
  uint64_t packets_delivered = 0;    // Taken by the receiver, duplicates excluded.
  uint64_t bytes_delivered = 0;
  uint64_t packets_corrupted = 0;     // Delivered with flipped bits (duplicates excluded).
  uint64_t packets_duplicated = 0;    // Extra copies delivered.
  uint64_t packets_reordered = 0;     // Delivered after a reorder hold.
  double busy_s = 0.0;                // Air time of the packets sent.
  double queueing_delay_sum_s = 0.0;  // Offer to start of transmission, over packets sent.
  double queueing_delay_max_s = 0.0;
  std::vector<double> latency_s;  // Offer to arrival of each delivered packet (no duplicates).
};

struct LatencySummary {
  size_t count = 0;
  double mean_s = 0.0;
  double p50_s = 0.0;  // Nearest-rank percentiles.
  double p95_s = 0.0;
  double max_s = 0.0;
};
LatencySummary SummariseLatency(std::vector<double> samples_s);

// Derived figures of one direction at a moment.
struct DirectionReport {
  DirectionStats stats;
  double utilisation = 0.0;  // Fraction of [0, now] this end was on air.
  double mean_queueing_delay_s = 0.0;
  LatencySummary latency;
};

class Medium {
 public:
  // Both ends see the same impairments (each direction with its own random streams).
  static Result<Medium> Create(const ModemConfig& modem, const ImpairmentConfig& impairments,
                               uint64_t seed);
  // `from_subsea` applies to packets the subsea end sends, `from_topside` to the others.
  static Result<Medium> Create(const ModemConfig& modem, const ImpairmentConfig& from_subsea,
                               const ImpairmentConfig& from_topside, uint64_t seed);

  // Queues `bytes` for `from` to send at mission time `now`. Returns the packet's sequence
  // number, or InvalidArgument (empty, or larger than packet_bytes) or Unavailable (queue full);
  // refused packets are counted and otherwise forgotten.
  Result<uint64_t> Offer(Seconds now, End from, std::vector<uint8_t> bytes);

  // Packets that have fully arrived at `at` by `now`, in arrival order (ties in send order).
  std::vector<ArrivedPacket> TakeArrived(Seconds now, End at);

  // Sequence numbers of the packets `from` sent that were lost (loss model or outage) since
  // the last call, in transmission order.
  std::vector<uint64_t> TakeLost(End from);
  // Puts on air everything due by `now`. Offer, TakeArrived, SetDistance and Report call it.
  void Advance(Seconds now);

  // The next time the medium changes: an arrival not yet taken, or a transmission decision.
  // nullopt when nothing is queued or in flight. Valid until the next Offer.
  std::optional<Seconds> NextEvent() const;

  // Live range between the ends (from the positions they report): applies to transmissions
  // that start after `now` (propagation delay and range-table success). `distance_m` >= 0.
  void SetDistance(Seconds now, double distance_m);
  double distance_m() const { return distance_m_; }

  const ModemConfig& modem() const { return modem_; }
  const DirectionStats& stats(End from) const { return dir(from).stats; }
  // Statistics of `from` as of `now`, with utilisation, mean queueing delay and latency figures.
  DirectionReport Report(Seconds now, End from);
  // Packets `from` has waiting (not yet on air), and packets on their way to Other(from).
  size_t queued(End from) const { return dir(from).queue.size(); }
  size_t in_flight(End from) const { return dir(from).flying.size(); }

 private:
  struct Waiting {
    uint64_t sequence;
    Seconds offered;
    std::vector<uint8_t> bytes;
  };
  struct Direction {
    Direction(ImpairmentConfig impairments_in, LossProcess loss_in)
        : impairments(std::move(impairments_in)), loss(std::move(loss_in)) {}
    ImpairmentConfig impairments;
    LossProcess loss;
    std::deque<Waiting> queue;
    std::deque<ArrivedPacket> flying;  // Sorted by arrival, stable.
    uint64_t next_sequence = 0;
    Seconds free_at{0};      // Full duplex: this transmitter is free from then.
    Seconds last_tx_end{0};  // End of this end's latest transmission (for utilisation).
    Seconds last_air{0};
    DirectionStats stats;
    std::vector<uint64_t> lost;  // Sequences lost, not yet taken (TakeLost).
  };

  Medium(const ModemConfig& modem, const ImpairmentConfig& from_subsea,
         const ImpairmentConfig& from_topside, uint64_t seed);
  Direction& dir(End e) { return dirs_[static_cast<size_t>(e)]; }
  const Direction& dir(End e) const { return dirs_[static_cast<size_t>(e)]; }
  // Half duplex: when `from` may start, as far as the previous transmission is concerned.
  Seconds HalfDuplexFreeFor(End from) const;
  // Half duplex: the next decision time and the end it picks; nullopt if both queues are empty.
  std::optional<std::pair<Seconds, End>> NextHalfDuplexDecision() const;
  void Transmit(End from, Seconds start);
  void Deliver(Direction& d, ArrivedPacket packet);

  ModemConfig modem_;
  uint64_t seed_;
  double distance_m_;
  std::array<Direction, 2> dirs_;
  Seconds last_now_{0};
  // Half duplex: the latest transmission on the medium.
  std::optional<End> last_sender_;
  Seconds medium_tx_end_{0};    // Its last bit left.
  Seconds medium_clear_at_{0};  // Its last bit arrived at the far end.
};

}  // namespace fls::link_sim
