// Selective-repeat ARQ for a slow, lossy, half-duplex link with seconds-long delays (issue 6,
// item 6). Pure logic over mission time: no sockets, timers, sleeps or threads; the caller
// passes `now` (non-decreasing) to every call and asks for packets when its modem can take one.
//
// The sender sends a batch of up to `batch_packets` fragments, the last one carrying a poll
// id, then waits for one ACK: its bitmaps say which fragments arrived, and every fragment of
// the batch it does not list is sent again in a later batch (an unsolicited ACK, sent by the
// receiver after a silence when the poll was lost, ends the batch too). Without an answer by the
// retransmission timeout (RTO), the batch's unacknowledged fragments are sent again and the
// RTO doubles (up to max_backoff times the estimate). The RTO follows RFC 6298 (SRTT, RTTVAR, RTO =
// SRTT + max(G, 4 RTTVAR)) from round trips measured poll to ACK (minus the receiver's hold time;
// poll ids make every sample unambiguous, so no Karn rule is needed), clamped to [min_rto_s,
// max_rto_s]. A message is given up, and reported kExpired, once its TTL passes unconfirmed.
//
// The receiver reassembles, delivers every message exactly once (a bounded window of delivered
// ids answers late duplicates), and answers a poll at once, or after `ack_delay_s` without data
// when the poll was lost.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <span>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "fls/common/clock.h"
#include "fls/common/link/fragmenter.h"
#include "fls/common/link/packet.h"
#include "fls/common/status.h"

namespace fls::link {

// Message ranks (issue 6, item 7): commands > acks > detections and status > partial mosaics >
// detail mosaics.
inline constexpr int kRankCommand = 0;
inline constexpr int kRankAck = 1;
inline constexpr int kRankStatus = 2;
inline constexpr int kRankPartialMosaic = 3;
inline constexpr int kRankDetailMosaic = 4;

struct ArqSenderConfig {
  size_t packet_bytes = 2048;  // Largest modem packet, header included.
  size_t batch_packets = 8;    // >= 1: packets per batch (one ACK each).
  // Before the first sample; more than the poll's air time (and one queued packet's) plus the
  // round trip (timers start when the poll is handed out).
  double initial_rto_s = 30.0;
  double min_rto_s = 4.0;            // Floor: acoustic round trips are seconds long.
  double max_rto_s = 600.0;          // Ceiling, also of the backoff.
  double clock_granularity_s = 0.1;  // G of RFC 6298.
  double max_backoff = 4.0;          // >= 1: timeouts double the RTO up to this times the estimate.
  size_t max_messages = 256;         // Messages accepted and not yet confirmed or expired.
  // Erasure coding (issue 6, item 10): after the first transmission of every `fec_group`
  // fragments (and of a message's last, shorter group) of a message of rank >= fec_min_rank, a
  // repair packet (their XOR) from which the receiver rebuilds any one of them that is lost.
  // 0: none. Fragments are then cut kRepairExtraBytes shorter, so repairs fit the modem.
  size_t fec_group = 0;
  int fec_min_rank = kRankPartialMosaic;
};

// OK, or InvalidArgument naming the field.
Status ValidateArqSenderConfig(const ArqSenderConfig& config);

struct ArqEvent {
  enum class Kind {
    kConfirmed,  // The receiver has the whole message.
    kExpired,    // Its TTL passed first; it is no longer sent (the receiver may still have
                 // had all of it if only the ACK was lost: `fragments_acked` tells).
  };
  Kind kind = Kind::kConfirmed;
  uint64_t message_id = 0;
  Seconds at{0};
  uint32_t fragments = 0;
  uint32_t fragments_acked = 0;
};

struct ArqSenderStats {
  uint64_t messages_accepted = 0;
  uint64_t messages_confirmed = 0;
  uint64_t messages_expired = 0;
  uint64_t packets_sent = 0;
  uint64_t fragments_retransmitted = 0;
  uint64_t fragments_unacked = 0;  // Acknowledged, then missing from a later ACK's bitmap.
  uint64_t batches_sent = 0;
  uint64_t timeouts = 0;
  uint64_t acks_received = 0;
  uint64_t packets_refused = 0;  // Not a good ACK.
  uint64_t rtt_samples = 0;
  uint64_t repair_packets_sent = 0;
};

class ArqSender {
 public:
  // `config` must be valid (ValidateArqSenderConfig).
  explicit ArqSender(ArqSenderConfig config);

  // Accepts message `id` (unique among messages not yet confirmed or expired, and never reused
  // within the receiver's dedup_window, which would drop it as a repeat) to be confirmed
  // within `ttl_s` (> 0) of `now`. InvalidArgument for a reused id, a bad TTL or a message too
  // large for MaxFragmentCount; Unavailable when max_messages are pending.
  //
  // `rank` orders messages: a lower rank is sent first (the daemons use kRankCommand ..
  // kRankDetail). Within a rank the priority is goby3's value × age / ttl (`value` > 0), so it
  // grows with age and a short-lived message climbs faster; with equal values and TTLs that is
  // acceptance order, and ties go to the message accepted first. A message that outranks the
  // fragments of the batch being handed out takes their place at once, so it waits behind at
  // most the packet already on the modem (and an ACK already due).
  Status Send(Seconds now, uint64_t id, std::span<const uint8_t> bytes, double ttl_s, int rank = 0,
              double value = 1.0);

  // The next packet to put on the modem, or nullopt when waiting for an ACK or idle.
  std::optional<std::vector<uint8_t>> NextPacket(Seconds now);

  // A packet from the far end: ACKs are applied; anything else is refused with the reason. An
  // ACK whose bitmap lacks a fragment an earlier ACK had listed (the receiver restarted, or its
  // partial expired) makes that fragment pending again, so the message can still complete.
  Status OnPacket(Seconds now, std::span<const uint8_t> bytes);

  // When NextPacket should next be called without other input: `now` if a packet is ready,
  // else the RTO deadline or the earliest TTL; nullopt when there is nothing to do.
  std::optional<Seconds> NextTimer(Seconds now) const;

  // Confirmations and expiries since the last call, in order.
  std::vector<ArqEvent> TakeEvents();

  double rto_s() const { return rto_s_; }
  std::optional<double> srtt_s() const { return srtt_s_; }
  double rttvar_s() const { return rttvar_s_; }
  size_t pending_messages() const { return messages_.size(); }
  bool awaiting_ack() const { return awaiting_.has_value(); }
  const ArqSenderStats& stats() const { return stats_; }

 private:
  enum class FragState : uint8_t { kPending, kInFlight, kAcked };
  struct Message {
    std::vector<DataPacket> fragments;
    std::vector<FragState> state;
    std::vector<bool> ever_sent;
    uint32_t acked = 0;
    bool fec = false;               // Repair packets for this message.
    std::vector<bool> repair_sent;  // Per group of fec_group fragments.
    Seconds accepted{0};
    Seconds deadline{0};
    int rank = 0;
    double value = 1.0;
    uint64_t sequence = 0;  // Acceptance order.
  };
  struct FragRef {
    uint64_t id;
    uint32_t index;       // A repair: the group's first fragment.
    bool repair = false;  // The repair packet of the group that starts at `index`.
  };
  struct Awaiting {
    uint32_t poll_id;
    Seconds sent_at;
    Seconds deadline;
    std::vector<FragRef> batch;
  };

  void ExpireMessages(Seconds now);
  void BuildBatch(Seconds now);
  void MarkAcked(Seconds now, uint64_t id, uint32_t index);
  void Confirm(Seconds now, std::map<uint64_t, Message>::iterator it);
  void AddRttSample(double rtt_s);
  void EndBatch();  // In-flight fragments of the batch back to pending.
  // After fragment `index` of `m` went out: the group's repair, if it is due now.
  std::optional<FragRef> RepairDue(uint64_t id, const Message& m, uint32_t index) const;
  RepairPacket MakeRepair(const Message& m, uint64_t id, uint32_t first) const;

  ArqSenderConfig config_;
  std::map<uint64_t, Message> messages_;  // By id.
  uint64_t next_sequence_ = 0;
  std::deque<FragRef> batch_queue_;  // This batch, not yet handed out.
  std::vector<FragRef> batch_sent_;  // This batch, handed out.
  std::optional<Awaiting> awaiting_;
  uint32_t next_poll_id_ = 1;
  double rto_s_;       // With backoff.
  double base_rto_s_;  // From the estimate (or initial_rto_s).
  std::optional<double> srtt_s_;
  double rttvar_s_ = 0.0;
  std::vector<ArqEvent> events_;
  ArqSenderStats stats_;
};

struct ArqReceiverConfig {
  size_t packet_bytes = 2048;  // Largest modem packet (for ACKs).
  double ack_delay_s = 8.0;    // ACK this long after the last data when no poll came; longer
                               // than one packet's air time, or it would cut into a batch.
  size_t dedup_window = 4096;  // Delivered ids remembered (>= 1).
  ReassemblerConfig reassembly;
};

Status ValidateArqReceiverConfig(const ArqReceiverConfig& config);

struct DeliveredMessage {
  uint64_t id = 0;
  Seconds at{0};
  std::vector<uint8_t> bytes;
  uint32_t fragment_count = 0;  // 0 for a whole frame.
};

struct ArqReceiverStats {
  uint64_t packets_received = 0;
  uint64_t packets_refused = 0;  // Bad checksum or malformed (or an ACK).
  uint64_t fragments_duplicate = 0;
  uint64_t messages_delivered = 0;
  uint64_t messages_duplicate = 0;  // Fragments of already delivered messages.
  uint64_t repairs_received = 0;
  uint64_t fragments_repaired = 0;  // Rebuilt from a repair packet.
  uint64_t acks_sent = 0;
  uint64_t polls_received = 0;
};

class ArqReceiver {
 public:
  explicit ArqReceiver(ArqReceiverConfig config);

  // A packet from the far end. Bad packets are counted and refused with the reason.
  Status OnPacket(Seconds now, std::span<const uint8_t> bytes);

  // The next ACK to put on the modem, or nullopt.
  std::optional<std::vector<uint8_t>> NextPacket(Seconds now);

  // When an ACK falls due without input; nullopt if none is owed.
  std::optional<Seconds> NextTimer() const { return ack_due_; }

  // Messages completed since the last call, each id once ever (within dedup_window).
  std::vector<DeliveredMessage> TakeDelivered();
  // The application could not keep `message` (from TakeDelivered; its store failed): it is
  // forgotten as if it never completed, and the next ACK says none of its fragments is here,
  // so the sender sends it again.
  void Forget(const DeliveredMessage& message);

  const ArqReceiverStats& stats() const { return stats_; }
  const Reassembler& reassembler() const { return reassembler_; }

 private:
  void Touch(uint64_t id);
  void HandlePoll(Seconds now, uint32_t poll_id);
  // Rebuilds what the repair packets held for `id` can; true if it completed the message.
  void TryRepair(Seconds now, uint64_t id);
  void Complete(Seconds now, uint64_t id, std::vector<uint8_t> message, uint32_t fragment_count);
  bool WasDelivered(uint64_t id) const { return delivered_set_.contains(id); }

  ArqReceiverConfig config_;
  Reassembler reassembler_;
  std::deque<uint64_t> delivered_order_;
  std::unordered_set<uint64_t> delivered_set_;
  std::vector<uint64_t> touched_;  // Ids to report in the next ACK, first-touched first.
  std::unordered_set<uint64_t> touched_set_;
  std::optional<Seconds> ack_due_;
  uint32_t echo_poll_ = 0;
  Seconds poll_at_{0};
  std::vector<DeliveredMessage> delivered_;
  std::map<uint64_t, std::vector<RepairPacket>> repairs_;  // By message, while it is partial.
  // Forgotten messages not yet reported as missing, and their fragment counts.
  std::unordered_map<uint64_t, uint32_t> forgotten_;
  ArqReceiverStats stats_;
};

}  // namespace fls::link
