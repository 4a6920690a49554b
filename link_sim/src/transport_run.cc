#include "fls/link_sim/transport_run.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <map>
#include <memory>
#include <numeric>
#include <optional>

#include "fls/common/link/transport.h"

namespace fls::link_sim {
namespace {

// The class whose ARQ rank is `rank` (ranks outside the range clamp to its ends).
link::MessageClass ClassOfRank(int rank) {
  switch (std::clamp(rank, link::kRankCommand, link::kRankDetailMosaic)) {
    case link::kRankCommand:
      return link::MessageClass::kCommand;
    case link::kRankAck:
      return link::MessageClass::kAck;
    case link::kRankStatus:
      return link::MessageClass::kStatus;
    case link::kRankPartialMosaic:
      return link::MessageClass::kPartialMosaic;
    default:
      return link::MessageClass::kDetailMosaic;
  }
}

}  // namespace

double Percentile(std::vector<double> values, double p) {
  if (values.empty()) return std::nan("");
  std::sort(values.begin(), values.end());
  const double pos = std::clamp(p, 0.0, 1.0) * static_cast<double>(values.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(values.size() - 1, lo + 1);
  return values[lo] + (pos - static_cast<double>(lo)) * (values[hi] - values[lo]);
}

TransportRunResult RunTransport(Medium& medium, const std::vector<TransportMessage>& messages,
                                const TransportRunOptions& options) {
  // Each end is the daemons' own transport (memory only), on the medium's packet size.
  link::TransportOptions to;
  to.batch_packets = options.batch_packets;
  to.ack_delay_s = options.ack_delay_s;
  to.fec_group = options.fec_group;
  to.received_ids_window = 1 << 16;
  to.key = options.key;
  to.tag_bytes = options.tag_bytes;
  std::array<std::unique_ptr<link::Transport>, 2> ends;
  std::array<uint64_t, 2> backlog_bytes{};
  for (size_t i = 0; i < ends.size(); ++i) {
    to.role = static_cast<End>(i) == End::kSubsea ? link::Role::kVehicle : link::Role::kVessel;
    auto t = link::Transport::Open(to, Seconds(0));
    assert(t.ok() && "memory only, with the caller's tag length");
    ends[i] = std::move(t).value();
    if (Status s = ends[i]->SetModem(Seconds(0), medium.modem().packet_bytes); !s.ok()) {
      TransportRunResult unusable;
      unusable.setup_error = s.message();
      unusable.outcomes.resize(messages.size());
      return unusable;
    }
  }
  auto end_of = [&](End e) -> link::Transport& { return *ends[static_cast<size_t>(e)]; };

  TransportRunResult out;
  out.outcomes.resize(messages.size());
  std::vector<size_t> order(messages.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return messages[a].at_s < messages[b].at_s; });
  // (sending end, transport id) -> index into messages.
  std::map<std::pair<int, uint64_t>, size_t> index;
  out.first_offer_s = order.empty() ? 0 : messages[order.front()].at_s;
  out.last_delivery_s = out.first_offer_s;
  size_t next = 0, settled = 0;
  double next_sample_s = out.first_offer_s;
  Seconds now{out.first_offer_s};
  auto settle = [&](size_t i) {
    if (out.outcomes[i].delivered || out.outcomes[i].expired) return;
    ++settled;
  };
  for (int iter = 0; iter < 50'000'000 && now.count() <= options.until_s; ++iter) {
    while (next < order.size() && messages[order[next]].at_s <= now.count()) {
      const size_t i = order[next++];
      const TransportMessage& m = messages[i];
      auto id = end_of(m.from).Send(now, ClassOfRank(m.rank), m.bytes, m.ttl_s);
      if (id.ok()) {
        index[{static_cast<int>(m.from), *id}] = i;
        backlog_bytes[static_cast<size_t>(m.from)] += m.bytes.size();
      } else {
        settle(i);
        out.outcomes[i].expired = true;
        out.outcomes[i].refused = true;
      }
    }
    for (End e : {End::kSubsea, End::kTopside}) {
      link::Transport& t = end_of(e);
      for (auto& p : medium.TakeArrived(now, e)) (void)t.OnPacket(now, p.bytes);
      for (auto& d : t.TakeDelivered()) {
        const auto it = index.find({static_cast<int>(Other(e)), d.id});
        if (it == index.end()) continue;
        TransportOutcome& o = out.outcomes[it->second];
        if (o.delivered) {
          ++out.duplicates;
          continue;
        }
        settle(it->second);
        o.delivered = true;
        o.expired = false;  // Late, but whole: the ACK was lost, not the message.
        o.delivered_s = d.at.count();
        out.app_bytes += d.bytes.size();
        out.last_delivery_s = std::max(out.last_delivery_s, o.delivered_s);
        uint64_t& backlog = backlog_bytes[static_cast<size_t>(Other(e))];
        backlog -= std::min<uint64_t>(backlog, d.bytes.size());
      }
      for (const link::TransportEvent& ev : t.TakeEvents(now)) {
        const auto it = index.find({static_cast<int>(e), ev.id});
        if (it == index.end() || ev.kind != link::TransportEvent::Kind::kExpired) continue;
        TransportOutcome& o = out.outcomes[it->second];
        if (!o.delivered && !o.expired) {
          settle(it->second);
          uint64_t& backlog = backlog_bytes[static_cast<size_t>(e)];
          backlog -= std::min<uint64_t>(backlog, messages[it->second].bytes.size());
        }
        o.expired = !o.delivered;
      }
    }
    while (options.sample_every_s > 0 && next_sample_s <= now.count()) {
      out.backlog.push_back({next_sample_s, backlog_bytes[0], backlog_bytes[1]});
      next_sample_s += options.sample_every_s;
    }
    if (settled >= messages.size()) break;
    // A packet for each modem whose queue is empty (as a modem asking its host for data).
    for (End e : {End::kSubsea, End::kTopside}) {
      if (medium.queued(e) != 0) continue;
      if (auto p = end_of(e).NextPacket(now)) (void)medium.Offer(now, e, std::move(*p));
    }
    std::optional<Seconds> wake = medium.NextEvent();
    auto take = [&wake](std::optional<Seconds> t) {
      if (t && (!wake || *t < *wake)) wake = t;
    };
    for (End e : {End::kSubsea, End::kTopside}) {
      if (medium.queued(e) == 0) take(end_of(e).NextTimer(now));
    }
    if (next < order.size()) take(Seconds(messages[order[next]].at_s));
    if (options.sample_every_s > 0) take(Seconds(next_sample_s));
    if (!wake) break;
    now = std::max(now, *wake);
  }
  for (const auto& e : ends) {
    out.repair_packets += e->sender()->stats().repair_packets_sent;
    out.fragments_retransmitted += e->sender()->stats().fragments_retransmitted;
    out.fragments_repaired += e->receiver()->stats().fragments_repaired;
  }
  for (End e : {End::kSubsea, End::kTopside}) out.packets_on_air += medium.stats(e).packets_sent;
  return out;
}

}  // namespace fls::link_sim
