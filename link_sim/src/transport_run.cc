#include "fls/link_sim/transport_run.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <optional>
#include <variant>

#include "fls/common/link/arq.h"

namespace fls::link_sim {
namespace {

struct Station {
  Station(size_t packet_bytes, const TransportRunOptions& o)
      : sender(link::ArqSenderConfig{.packet_bytes = packet_bytes,
                                     .batch_packets = o.batch_packets,
                                     .initial_rto_s = 30.0,
                                     .min_rto_s = 4.0,
                                     .max_rto_s = 600.0,
                                     .clock_granularity_s = 0.1,
                                     .max_backoff = 4.0,
                                     .max_messages = 4096}),
        receiver(link::ArqReceiverConfig{.packet_bytes = packet_bytes,
                                         .ack_delay_s = o.ack_delay_s,
                                         .dedup_window = 1 << 16,
                                         .reassembly = link::ReassemblerConfig{}}) {}
  link::ArqSender sender;
  link::ArqReceiver receiver;
  bool ack_turn = true;
  uint64_t backlog_bytes = 0;
};

// A packet from the far end: its ACKs go to the sender, its data to the receiver.
void Receive(Station& at, Seconds now, const std::vector<uint8_t>& bytes) {
  auto packet = link::DecodePacket(bytes);
  if (packet.ok() && std::holds_alternative<link::AckPacket>(*packet)) {
    (void)at.sender.OnPacket(now, bytes);
  } else {
    (void)at.receiver.OnPacket(now, bytes);  // Garbled ones are counted there as refused.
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
  const size_t packet_bytes = medium.modem().packet_bytes;
  Station subsea(packet_bytes, options), topside(packet_bytes, options);
  auto station = [&](End e) -> Station& { return e == End::kSubsea ? subsea : topside; };
  TransportRunResult out;
  out.outcomes.resize(messages.size());
  std::vector<size_t> order(messages.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return messages[a].at_s < messages[b].at_s; });
  // (sending end, id) -> index.
  std::map<std::pair<int, uint64_t>, size_t> index;
  for (size_t i = 0; i < messages.size(); ++i) {
    index[{static_cast<int>(messages[i].from), messages[i].id}] = i;
  }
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
      Station& s = station(m.from);
      if (s.sender.Send(now, m.id, m.bytes, m.ttl_s, m.rank).ok()) {
        s.backlog_bytes += m.bytes.size();
      } else {
        settle(i);
        out.outcomes[i].expired = true;
        out.outcomes[i].refused = true;
      }
    }
    for (End e : {End::kSubsea, End::kTopside}) {
      Station& s = station(e);
      for (auto& p : medium.TakeArrived(now, e)) Receive(s, now, p.bytes);
      for (auto& d : s.receiver.TakeDelivered()) {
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
        Station& from = station(Other(e));
        from.backlog_bytes -= std::min<uint64_t>(from.backlog_bytes, d.bytes.size());
      }
      for (const link::ArqEvent& ev : s.sender.TakeEvents()) {
        const auto it = index.find({static_cast<int>(e), ev.message_id});
        if (it == index.end() || ev.kind != link::ArqEvent::Kind::kExpired) continue;
        TransportOutcome& o = out.outcomes[it->second];
        if (!o.delivered && !o.expired) {
          settle(it->second);
          s.backlog_bytes -= std::min<uint64_t>(s.backlog_bytes, messages[it->second].bytes.size());
        }
        o.expired = !o.delivered;
      }
    }
    while (options.sample_every_s > 0 && next_sample_s <= now.count()) {
      out.backlog.push_back({next_sample_s, subsea.backlog_bytes, topside.backlog_bytes});
      next_sample_s += options.sample_every_s;
    }
    if (settled >= messages.size()) break;
    for (End e : {End::kSubsea, End::kTopside}) {
      if (medium.queued(e) != 0) continue;
      Station& s = station(e);
      std::optional<std::vector<uint8_t>> p;
      if (s.ack_turn) {
        p = s.receiver.NextPacket(now);
        if (!p) p = s.sender.NextPacket(now);
      } else {
        p = s.sender.NextPacket(now);
        if (!p) p = s.receiver.NextPacket(now);
      }
      if (p) {
        s.ack_turn = !s.ack_turn;
        (void)medium.Offer(now, e, std::move(*p));
      }
    }
    std::optional<Seconds> wake = medium.NextEvent();
    auto take = [&wake](std::optional<Seconds> t) {
      if (t && (!wake || *t < *wake)) wake = t;
    };
    for (End e : {End::kSubsea, End::kTopside}) {
      if (medium.queued(e) != 0) continue;
      take(station(e).sender.NextTimer(now));
      take(station(e).receiver.NextTimer());
    }
    if (next < order.size()) take(Seconds(messages[order[next]].at_s));
    if (options.sample_every_s > 0) take(Seconds(next_sample_s));
    if (!wake) break;
    now = std::max(now, *wake);
  }
  return out;
}

}  // namespace fls::link_sim
