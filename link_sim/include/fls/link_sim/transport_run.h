// The reliable transport of common/link (fragmentation, selective-repeat ARQ) between the two
// ends of a Medium, in virtual time: what fls-bench link and fls-linkbudget measure. Pure logic:
// no sockets, clocks or threads; the same seed gives the same run.
//
// Each end is the daemons' own link::Transport (memory only; a message's rank picks its class),
// sharing one modem: it hands the modem a packet only when the modem's queue is empty, as
// fls-link-sim grants a daemon one packet slot at a time, alternating ACKs and data when both
// are ready.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "fls/common/link/seal.h"
#include "fls/link_sim/medium.h"

namespace fls::link_sim {

struct TransportMessage {
  End from = End::kSubsea;
  uint64_t id = 0;  // The caller's; the transport numbers messages itself.
  double at_s = 0;  // Mission time it is offered.
  double ttl_s = 0;
  std::vector<uint8_t> bytes;
  int rank = 0;  // link::kRankCommand .. kRankDetailMosaic: lower goes first.
};

struct TransportOutcome {
  bool delivered = false;
  bool expired = false;  // Its TTL passed unconfirmed (or the sender refused it).
  bool refused = false;  // Refused by the sender: too large for the modem (the ACK bitmap of its
                         // fragments would not fit one packet) or too many pending.
  double delivered_s = 0;
};

struct BacklogSample {
  double t_s = 0;
  uint64_t subsea_bytes = 0;  // Offered by the subsea end and not yet delivered.
  uint64_t topside_bytes = 0;
};

struct TransportRunResult {
  std::vector<TransportOutcome> outcomes;  // One per message, in the order given.
  uint64_t duplicates = 0;                 // Deliveries of a message already delivered.
  uint64_t app_bytes = 0;                  // Delivered, both ways.
  uint64_t packets_on_air = 0;             // Both ways (data, repairs, ACKs; retries included).
  uint64_t repair_packets = 0;             // Repair packets sent (FEC).
  uint64_t fragments_repaired = 0;         // Lost fragments rebuilt from them.
  uint64_t fragments_retransmitted = 0;
  double first_offer_s = 0, last_delivery_s = 0;
  std::vector<BacklogSample> backlog;  // Every `sample_every_s` (when > 0).
  // Not empty when the transport cannot run on this modem (e.g. sealed packets too small for
  // an ACK entry); nothing was sent then.
  std::string setup_error;
};

struct TransportRunOptions {
  size_t batch_packets = 8;  // ARQ: packets per batch (one ACK each).
  double ack_delay_s = 8.0;  // ARQ: unsolicited ACK after this much silence.
  size_t fec_group = 0;      // ARQ: a repair packet per this many mosaic fragments (0: none).
  double sample_every_s = 0;
  double until_s = 1e7;  // Give up at this mission time.
  // Both ends sealed under this key (link/seal.h) with tags of tag_bytes; none: plaintext.
  std::optional<link::LinkKey> key;
  size_t tag_bytes = link::kMaxTagBytes;
};

// The `p` quantile (0..1) of `values`, interpolated linearly between ranks; NaN when empty.
double Percentile(std::vector<double> values, double p);

// Runs `messages` across `medium` (packet size from its modem) until every one is confirmed or
// expired, or until_s.
TransportRunResult RunTransport(Medium& medium, const std::vector<TransportMessage>& messages,
                                const TransportRunOptions& options = {});

}  // namespace fls::link_sim
