#include "fls/link_sim/medium.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <sstream>
#include <utility>

namespace fls::link_sim {

namespace {
// Lost sequences kept for TakeLost between two calls (a caller that never takes them costs
// at most this much memory).
constexpr size_t kMaxLostKept = 1 << 16;
}  // namespace
namespace {

// Purposes of the random streams: each (purpose, direction, packet) has its own.
enum StreamPurpose : uint64_t {
  kLossStream = 1,
  kCorruptionStream = 2,
  kDuplicateStream = 3,
  kReorderStream = 4,
  kChainStartStream = 5,
};

constexpr int kMaxFlippedBits = 3;

template <typename T>
Status Bad(const std::string& field, const char* rule, T got) {
  std::ostringstream msg;
  msg << field << " must be " << rule << " (got " << got << ")";
  return Status::InvalidArgument(msg.str());
}

bool FiniteAtLeastZero(double v) { return std::isfinite(v) && v >= 0.0; }
bool FinitePositive(double v) { return std::isfinite(v) && v > 0.0; }
bool Probability(double v) { return v >= 0.0 && v <= 1.0; }

// The bitrate that makes a full packet of `packet_bytes` take `packet_s` after `preamble_s`.
double BitrateFor(size_t packet_bytes, double packet_s, double preamble_s) {
  return 8.0 * static_cast<double>(packet_bytes) / (packet_s - preamble_s);
}

struct NamedPreset {
  const char* name;
  ModemConfig modem;
};

const std::vector<NamedPreset>& Presets() {
  constexpr double kAcousticTurnaroundS = 0.5;
  constexpr double kMicromodemProbeS = 0.30;  // PSK probe + null ahead of the data.
  constexpr size_t kUnbounded = std::numeric_limits<size_t>::max();
  static const std::vector<NamedPreset> kPresets = {
      {"micromodem-rate1", ModemConfig{.bitrate_bps = BitrateFor(192, 3.07, kMicromodemProbeS),
                                       .packet_bytes = 192,
                                       .preamble_s = kMicromodemProbeS,
                                       .turnaround_s = kAcousticTurnaroundS,
                                       .full_duplex = false,
                                       .propagation_speed_mps = 1500.0,
                                       .distance_m = 1000.0,
                                       .max_queued_packets = kUnbounded}},
      {"micromodem-rate5", ModemConfig{.bitrate_bps = BitrateFor(2048, 3.0, kMicromodemProbeS),
                                       .packet_bytes = 2048,
                                       .preamble_s = kMicromodemProbeS,
                                       .turnaround_s = kAcousticTurnaroundS,
                                       .full_duplex = false,
                                       .propagation_speed_mps = 1500.0,
                                       .distance_m = 1000.0,
                                       .max_queued_packets = kUnbounded}},
      {"fsk-80bps", ModemConfig{.bitrate_bps = 80.0,
                                .packet_bytes = 32,
                                .preamble_s = 0.0,
                                .turnaround_s = kAcousticTurnaroundS,
                                .full_duplex = false,
                                .propagation_speed_mps = 1500.0,
                                .distance_m = 1000.0,
                                .max_queued_packets = kUnbounded}},
      {"optical", ModemConfig{.bitrate_bps = 10e6,
                              .packet_bytes = 1024,
                              .preamble_s = 100e-6,
                              .turnaround_s = 1e-3,
                              .full_duplex = false,
                              .propagation_speed_mps = 2.25e8,  // c / 1.33 in sea water.
                              .distance_m = 50.0,
                              .max_queued_packets = kUnbounded}},
      {"clean-5400", ModemConfig{.bitrate_bps = 5400.0,
                                 .packet_bytes = 2048,
                                 .preamble_s = 0.0,
                                 .turnaround_s = 0.0,
                                 .full_duplex = false,
                                 .propagation_speed_mps = 1500.0,
                                 .distance_m = 1000.0,
                                 .max_queued_packets = kUnbounded}},
  };
  return kPresets;
}

}  // namespace

std::string_view EndName(End end) { return end == End::kSubsea ? "subsea" : "topside"; }

Status ValidateModemConfig(const ModemConfig& m) {
  if (!FinitePositive(m.bitrate_bps))
    return Bad("modem.bitrate_bps", "finite and > 0", m.bitrate_bps);
  if (m.packet_bytes < 1) return Bad("modem.packet_bytes", ">= 1", m.packet_bytes);
  if (!FiniteAtLeastZero(m.preamble_s))
    return Bad("modem.preamble_s", "finite and >= 0", m.preamble_s);
  if (!FiniteAtLeastZero(m.turnaround_s))
    return Bad("modem.turnaround_s", "finite and >= 0", m.turnaround_s);
  if (!FinitePositive(m.propagation_speed_mps))
    return Bad("modem.propagation_speed_mps", "finite and > 0 (1500 for sound in sea water)",
               m.propagation_speed_mps);
  if (!FiniteAtLeastZero(m.distance_m))
    return Bad("modem.distance_m", "finite and >= 0", m.distance_m);
  if (m.max_queued_packets < 1)
    return Bad("modem.max_queued_packets", ">= 1", m.max_queued_packets);
  return Status::Ok();
}

Seconds AirTime(const ModemConfig& modem, size_t payload_bytes) {
  return Seconds(modem.preamble_s + 8.0 * static_cast<double>(payload_bytes) / modem.bitrate_bps);
}

Seconds PropagationDelay(const ModemConfig& modem, double distance_m) {
  return Seconds(distance_m / modem.propagation_speed_mps);
}

const std::vector<std::string>& ModemPresetNames() {
  static const std::vector<std::string> kNames = [] {
    std::vector<std::string> names;
    for (const NamedPreset& p : Presets()) names.emplace_back(p.name);
    return names;
  }();
  return kNames;
}

Result<ModemConfig> ModemPreset(std::string_view name) {
  for (const NamedPreset& p : Presets())
    if (name == p.name) return p.modem;
  std::string valid;
  for (const std::string& n : ModemPresetNames()) valid += (valid.empty() ? "" : ", ") + n;
  return Status::NotFound("unknown modem preset '" + std::string(name) + "'; valid: " + valid);
}

Status ValidateImpairmentConfig(const ImpairmentConfig& imp, const std::string& field_prefix) {
  Status s = ValidateLossModel(imp.loss, field_prefix + ".loss");
  if (!s.ok()) return s;
  for (size_t i = 0; i < imp.outages.size(); ++i) {
    const Outage& o = imp.outages[i];
    const std::string at = field_prefix + ".outages[" + std::to_string(i) + "]";
    if (!FiniteAtLeastZero(o.start_s)) return Bad(at + ".start_s", "finite and >= 0", o.start_s);
    if (!std::isfinite(o.end_s) || !(o.end_s > o.start_s))
      return Bad(at + ".end_s", "finite and > start_s", o.end_s);
  }
  for (const auto& [value, name] :
       {std::pair{imp.corruption_probability, ".corruption_probability"},
        std::pair{imp.duplicate_probability, ".duplicate_probability"},
        std::pair{imp.reorder_probability, ".reorder_probability"}}) {
    if (!Probability(value)) return Bad(field_prefix + name, "a probability in [0, 1]", value);
  }
  if (!FiniteAtLeastZero(imp.reorder_delay_s))
    return Bad(field_prefix + ".reorder_delay_s", "finite and >= 0", imp.reorder_delay_s);
  return Status::Ok();
}

LatencySummary SummariseLatency(std::vector<double> samples_s) {
  LatencySummary out;
  out.count = samples_s.size();
  if (samples_s.empty()) return out;
  std::sort(samples_s.begin(), samples_s.end());
  const auto rank = [&](double p) {
    const size_t r = static_cast<size_t>(std::ceil(p * static_cast<double>(samples_s.size())));
    return samples_s[std::clamp<size_t>(r, 1, samples_s.size()) - 1];
  };
  double sum = 0.0;
  for (double v : samples_s) sum += v;
  out.mean_s = sum / static_cast<double>(samples_s.size());
  out.p50_s = rank(0.50);
  out.p95_s = rank(0.95);
  out.max_s = samples_s.back();
  return out;
}

Result<Medium> Medium::Create(const ModemConfig& modem, const ImpairmentConfig& impairments,
                              uint64_t seed) {
  Status s = ValidateModemConfig(modem);
  if (!s.ok()) return s;
  s = ValidateImpairmentConfig(impairments, "impairments");
  if (!s.ok()) return s;
  return Medium(modem, impairments, impairments, seed);
}

Result<Medium> Medium::Create(const ModemConfig& modem, const ImpairmentConfig& from_subsea,
                              const ImpairmentConfig& from_topside, uint64_t seed) {
  Status s = ValidateModemConfig(modem);
  if (!s.ok()) return s;
  s = ValidateImpairmentConfig(from_subsea, "from_subsea");
  if (!s.ok()) return s;
  s = ValidateImpairmentConfig(from_topside, "from_topside");
  if (!s.ok()) return s;
  return Medium(modem, from_subsea, from_topside, seed);
}

Medium::Medium(const ModemConfig& modem, const ImpairmentConfig& from_subsea,
               const ImpairmentConfig& from_topside, uint64_t seed)
    : modem_(modem),
      seed_(seed),
      distance_m_(modem.distance_m),
      dirs_{
          Direction(from_subsea, LossProcess(from_subsea.loss,
                                             RandomStream(MixSeed(seed, kChainStartStream, 0)))),
          Direction(from_topside, LossProcess(from_topside.loss,
                                              RandomStream(MixSeed(seed, kChainStartStream, 1))))} {
}

Result<uint64_t> Medium::Offer(Seconds now, End from, std::vector<uint8_t> bytes) {
  Advance(now);
  Direction& d = dir(from);
  ++d.stats.packets_offered;
  d.stats.bytes_offered += bytes.size();
  if (bytes.empty() || bytes.size() > modem_.packet_bytes) {
    ++d.stats.packets_refused;
    return Status::InvalidArgument(
        std::string(EndName(from)) + " offered a packet of " + std::to_string(bytes.size()) +
        " bytes; a modem packet carries 1 to modem.packet_bytes = " +
        std::to_string(modem_.packet_bytes) + " bytes: fragment larger messages");
  }
  if (d.queue.size() >= modem_.max_queued_packets) {
    ++d.stats.packets_refused;
    return Status::Unavailable(std::string(EndName(from)) + " transmit queue full (" +
                               std::to_string(d.queue.size()) +
                               " packets = modem.max_queued_packets): try again later");
  }
  const uint64_t sequence = d.next_sequence++;
  d.queue.push_back(Waiting{.sequence = sequence, .offered = now, .bytes = std::move(bytes)});
  Advance(now);
  return sequence;
}

std::vector<uint64_t> Medium::TakeLost(End from) { return std::exchange(dir(from).lost, {}); }

std::vector<ArrivedPacket> Medium::TakeArrived(Seconds now, End at) {
  Advance(now);
  Direction& d = dir(Other(at));
  std::vector<ArrivedPacket> out;
  while (!d.flying.empty() && d.flying.front().arrival <= now) {
    ArrivedPacket& p = d.flying.front();
    if (p.duplicate) {
      ++d.stats.packets_duplicated;
    } else {
      ++d.stats.packets_delivered;
      d.stats.bytes_delivered += p.bytes.size();
      d.stats.latency_s.push_back((p.arrival - p.offered).count());
      if (p.corrupted) ++d.stats.packets_corrupted;
      if (p.reordered) ++d.stats.packets_reordered;
    }
    out.push_back(std::move(p));
    d.flying.pop_front();
  }
  return out;
}

Seconds Medium::HalfDuplexFreeFor(End from) const {
  if (!last_sender_) return Seconds(0);
  if (from == *last_sender_) return medium_tx_end_;
  return medium_clear_at_ + Seconds(modem_.turnaround_s);
}

std::optional<std::pair<Seconds, End>> Medium::NextHalfDuplexDecision() const {
  const Direction& a = dir(End::kSubsea);
  const Direction& b = dir(End::kTopside);
  if (a.queue.empty() && b.queue.empty()) return std::nullopt;
  Seconds earliest = Seconds(std::numeric_limits<double>::infinity());
  if (!a.queue.empty()) earliest = std::min(earliest, a.queue.front().offered);
  if (!b.queue.empty()) earliest = std::min(earliest, b.queue.front().offered);
  // The medium decides when it frees, or at the first offer after that.
  const Seconds decide = std::max(medium_tx_end_, earliest);
  const bool a_ready = !a.queue.empty() && a.queue.front().offered <= decide;
  const bool b_ready = !b.queue.empty() && b.queue.front().offered <= decide;
  End pick = a_ready ? End::kSubsea : End::kTopside;
  if (a_ready && b_ready) pick = last_sender_ ? Other(*last_sender_) : End::kSubsea;
  return std::pair{decide, pick};
}

void Medium::Advance(Seconds now) {
  assert(now >= last_now_ && "mission time must not go back");
  now = std::max(now, last_now_);
  last_now_ = now;
  if (modem_.full_duplex) {
    for (End from : {End::kSubsea, End::kTopside}) {
      Direction& d = dir(from);
      while (!d.queue.empty()) {
        const Seconds start = std::max(d.queue.front().offered, d.free_at);
        if (start > now) break;
        Transmit(from, start);
      }
    }
    return;
  }
  for (;;) {
    const auto decision = NextHalfDuplexDecision();
    if (!decision || decision->first > now) break;
    const End from = decision->second;
    Transmit(from, std::max(decision->first, HalfDuplexFreeFor(from)));
  }
}

std::optional<Seconds> Medium::NextEvent() const {
  std::optional<Seconds> next;
  const auto consider = [&next](Seconds t) {
    if (!next || t < *next) next = t;
  };
  for (const Direction& d : dirs_) {
    if (!d.flying.empty()) consider(d.flying.front().arrival);
    if (modem_.full_duplex && !d.queue.empty())
      consider(std::max(d.queue.front().offered, d.free_at));
  }
  if (!modem_.full_duplex) {
    if (const auto decision = NextHalfDuplexDecision()) consider(decision->first);
  }
  return next;
}

void Medium::SetDistance(Seconds now, double distance_m) {
  assert(FiniteAtLeastZero(distance_m));
  Advance(now);
  if (FiniteAtLeastZero(distance_m)) distance_m_ = distance_m;
}

DirectionReport Medium::Report(Seconds now, End from) {
  Advance(now);
  now = last_now_;
  const Direction& d = dir(from);
  DirectionReport r;
  r.stats = d.stats;
  // Only the latest transmission can still be (or not yet be) on air at `now`.
  const double not_yet_s = std::clamp((d.last_tx_end - now).count(), 0.0, d.last_air.count());
  if (now.count() > 0.0) r.utilisation = (d.stats.busy_s - not_yet_s) / now.count();
  if (d.stats.packets_sent > 0)
    r.mean_queueing_delay_s =
        d.stats.queueing_delay_sum_s / static_cast<double>(d.stats.packets_sent);
  r.latency = SummariseLatency(d.stats.latency_s);
  return r;
}

void Medium::Transmit(End from, Seconds start) {
  Direction& d = dir(from);
  assert(!d.queue.empty());
  Waiting w = std::move(d.queue.front());
  d.queue.pop_front();

  const Seconds air = AirTime(modem_, w.bytes.size());
  const Seconds tx_end = start + air;
  const Seconds arrival = tx_end + PropagationDelay(modem_, distance_m_);
  DirectionStats& st = d.stats;
  ++st.packets_sent;
  st.bytes_sent += w.bytes.size();
  st.busy_s += air.count();
  const double queued_s = (start - w.offered).count();
  st.queueing_delay_sum_s += queued_s;
  st.queueing_delay_max_s = std::max(st.queueing_delay_max_s, queued_s);
  d.last_tx_end = tx_end;
  d.last_air = air;
  d.free_at = tx_end;
  if (!modem_.full_duplex) {
    last_sender_ = from;
    medium_tx_end_ = tx_end;
    medium_clear_at_ = std::max(medium_clear_at_, arrival);
  }

  const uint64_t e = static_cast<uint64_t>(from);
  const ImpairmentConfig& imp = d.impairments;
  // The chain steps for every packet on air, outages included, so that outages do not shift
  // the loss sequence of the packets around them.
  RandomStream loss_rng(MixSeed(seed_, kLossStream, e, w.sequence));
  const bool lost = d.loss.Lost(w.bytes.size(), distance_m_, loss_rng);
  const bool in_outage = std::any_of(imp.outages.begin(), imp.outages.end(), [&](const Outage& o) {
    return start.count() < o.end_s && tx_end.count() > o.start_s;
  });
  if (in_outage) {
    ++st.packets_lost_outage;
    if (d.lost.size() < kMaxLostKept) d.lost.push_back(w.sequence);
    return;
  }
  if (lost) {
    ++st.packets_lost;
    if (d.lost.size() < kMaxLostKept) d.lost.push_back(w.sequence);
    return;
  }

  ArrivedPacket p{.bytes = std::move(w.bytes),
                  .sequence = w.sequence,
                  .offered = w.offered,
                  .arrival = arrival,
                  .corrupted = false,
                  .duplicate = false,
                  .reordered = false};
  RandomStream corrupt_rng(MixSeed(seed_, kCorruptionStream, e, w.sequence));
  if (corrupt_rng.NextUniform() < imp.corruption_probability) {
    const uint64_t bits = 8 * static_cast<uint64_t>(p.bytes.size());
    const int flips = std::min<int>(1 + static_cast<int>(corrupt_rng.NextU64() % kMaxFlippedBits),
                                    static_cast<int>(std::min<uint64_t>(bits, kMaxFlippedBits)));
    std::array<uint64_t, kMaxFlippedBits> chosen{};
    for (int i = 0; i < flips; ++i) {
      uint64_t bit;
      do {  // Distinct bits, so that two flips never cancel out.
        bit = corrupt_rng.NextU64() % bits;
      } while (std::find(chosen.begin(), chosen.begin() + i, bit) != chosen.begin() + i);
      chosen[static_cast<size_t>(i)] = bit;
      p.bytes[bit / 8] ^= static_cast<uint8_t>(1u << (bit % 8));
    }
    p.corrupted = true;
  }
  RandomStream reorder_rng(MixSeed(seed_, kReorderStream, e, w.sequence));
  if (reorder_rng.NextUniform() < imp.reorder_probability) {
    p.arrival += Seconds(imp.reorder_delay_s);
    p.reordered = true;
  }
  RandomStream duplicate_rng(MixSeed(seed_, kDuplicateStream, e, w.sequence));
  const bool duplicate = duplicate_rng.NextUniform() < imp.duplicate_probability;
  if (duplicate) {
    ArrivedPacket copy = p;
    copy.duplicate = true;
    Deliver(d, std::move(p));
    Deliver(d, std::move(copy));
  } else {
    Deliver(d, std::move(p));
  }
}

void Medium::Deliver(Direction& d, ArrivedPacket packet) {
  // After every packet arriving at or before this one: ties keep send order.
  const auto at = std::upper_bound(d.flying.begin(), d.flying.end(), packet.arrival,
                                   [](Seconds t, const ArrivedPacket& p) { return t < p.arrival; });
  d.flying.insert(at, std::move(packet));
}

}  // namespace fls::link_sim
