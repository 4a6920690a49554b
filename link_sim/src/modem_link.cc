#include "fls/link_sim/modem_link.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <sstream>

#include "fls/common/link/arq.h"
#include "fls/common/link/packet.h"
#include "fls/common/log.h"

namespace fls::link_sim {

namespace {

template <typename T>
Status Bad(const std::string& field, const char* rule, T got) {
  std::ostringstream msg;
  msg << field << " must be " << rule << " (got " << got << ")";
  return Status::InvalidArgument(msg.str());
}

bool IsProbability(double v) { return v >= 0.0 && v <= 1.0; }

// A Gilbert-Elliott block that can lose nothing is no model: --print-config fills the block
// with its defaults (p_good_to_bad = 0, loss_good = 0), and that must read back as no loss.
bool GilbertElliottActive(const config::LinkSimConfig::Impairments& imp) {
  return imp.has_gilbert_elliott() &&
         (imp.gilbert_elliott().p_good_to_bad() != 0.0 || imp.gilbert_elliott().loss_good() != 0.0);
}

// The loss model of `imp`, or InvalidArgument naming the config field.
Result<LossModel> LossFromConfig(const config::LinkSimConfig::Impairments& imp) {
  std::vector<std::string> set;
  if (imp.has_loss_probability()) set.push_back("impairments.loss_probability");
  if (imp.has_bit_error_rate()) set.push_back("impairments.bit_error_rate");
  if (GilbertElliottActive(imp)) set.push_back("impairments.gilbert_elliott");
  if (imp.range_table_size() > 0) set.push_back("impairments.range_table");
  if (set.size() > 1) {
    return Status::InvalidArgument("at most one loss model may be set, got " + set[0] + " and " +
                                   set[1]);
  }
  if (imp.has_loss_probability()) {
    if (!IsProbability(imp.loss_probability()))
      return Bad("impairments.loss_probability", "in [0, 1]", imp.loss_probability());
    return LossModel(IidLoss{.loss_probability = imp.loss_probability()});
  }
  if (imp.has_bit_error_rate()) {
    if (!IsProbability(imp.bit_error_rate()))
      return Bad("impairments.bit_error_rate", "in [0, 1]", imp.bit_error_rate());
    return LossModel(BitErrorLoss{.bit_error_rate = imp.bit_error_rate()});
  }
  if (imp.has_gilbert_elliott()) {  // Checked even when it can lose nothing.
    const auto& g = imp.gilbert_elliott();
    const std::string at = "impairments.gilbert_elliott.";
    if (!IsProbability(g.p_good_to_bad()))
      return Bad(at + "p_good_to_bad", "in [0, 1]", g.p_good_to_bad());
    if (!(g.p_bad_to_good() > 0.0 && g.p_bad_to_good() <= 1.0))
      return Bad(at + "p_bad_to_good", "in (0, 1]", g.p_bad_to_good());
    if (!IsProbability(g.loss_good())) return Bad(at + "loss_good", "in [0, 1]", g.loss_good());
    if (!IsProbability(g.loss_bad())) return Bad(at + "loss_bad", "in [0, 1]", g.loss_bad());
    if (GilbertElliottActive(imp))
      return LossModel(GilbertElliottLoss{.p_good_to_bad = g.p_good_to_bad(),
                                          .p_bad_to_good = g.p_bad_to_good(),
                                          .loss_good = g.loss_good(),
                                          .loss_bad = g.loss_bad()});
  }
  if (imp.range_table_size() > 0) {
    RangeTableLoss table;
    for (int i = 0; i < imp.range_table_size(); ++i) {
      const auto& p = imp.range_table(i);
      const std::string at = "impairments.range_table[" + std::to_string(i) + "].";
      if (!std::isfinite(p.range_m()) || p.range_m() < 0.0)
        return Bad(at + "range_m", "finite and >= 0", p.range_m());
      if (i > 0 && !(p.range_m() > imp.range_table(i - 1).range_m()))
        return Bad(at + "range_m", "greater than the previous point's", p.range_m());
      if (!IsProbability(p.success_probability()))
        return Bad(at + "success_probability", "in [0, 1]", p.success_probability());
      table.table.push_back(
          {.range_m = p.range_m(), .success_probability = p.success_probability()});
    }
    return LossModel(std::move(table));
  }
  return LossModel(NoLoss{});
}

}  // namespace

bool UsesModemFields(const config::LinkSimConfig& c) {
  const auto& imp = c.impairments();
  return imp.has_loss_probability() || imp.has_bit_error_rate() || GilbertElliottActive(imp) ||
         imp.range_table_size() > 0 || imp.outage_size() > 0 ||
         imp.corruption_probability() != 0.0 || imp.duplicate_probability() != 0.0 ||
         imp.reorder_probability() != 0.0 || c.has_full_duplex() || c.has_modem_bitrate_bps() ||
         c.has_modem_distance_m() || c.has_modem_sound_speed_mps();
}

Result<MediumSettings> MediumSettingsFromConfig(const config::LinkSimConfig& c) {
  Result<ModemConfig> preset = ModemPreset(c.modem());
  if (!preset.ok()) return Status::InvalidArgument("modem: " + preset.status().message());
  MediumSettings s;
  s.preset = c.modem();
  s.modem = *preset;
  s.seed = c.seed();
  if (c.has_delay_ms()) {
    return Status::InvalidArgument(
        "delay_ms does not apply with modem set: the delay comes from distance_m and "
        "sound_speed_mps (or the preset's)");
  }
  if (c.has_modem_bitrate_bps()) {
    if (!(c.modem_bitrate_bps() > 0.0) || !std::isfinite(c.modem_bitrate_bps()))
      return Bad("modem_bitrate_bps", "finite and > 0", c.modem_bitrate_bps());
    s.modem.bitrate_bps = c.modem_bitrate_bps();
  }
  if (c.has_modem_distance_m()) {
    if (!(c.modem_distance_m() >= 0.0) || !std::isfinite(c.modem_distance_m()))
      return Bad("modem_distance_m", "finite and >= 0", c.modem_distance_m());
    s.modem.distance_m = c.modem_distance_m();
  }
  if (c.has_modem_sound_speed_mps()) {
    if (!(c.modem_sound_speed_mps() > 0.0) || !std::isfinite(c.modem_sound_speed_mps()))
      return Bad("modem_sound_speed_mps", "finite and > 0", c.modem_sound_speed_mps());
    s.modem.propagation_speed_mps = c.modem_sound_speed_mps();
  }
  if (c.has_full_duplex()) s.modem.full_duplex = c.full_duplex();
  if (Status st = ValidateModemConfig(s.modem); !st.ok()) return st;

  const auto& imp = c.impairments();
  Result<LossModel> loss = LossFromConfig(imp);
  if (!loss.ok()) return loss.status();
  s.impairments.loss = std::move(*loss);
  for (int i = 0; i < imp.outage_size(); ++i) {
    const auto& o = imp.outage(i);
    const std::string at = "impairments.outage[" + std::to_string(i) + "].";
    if (!std::isfinite(o.start_s()) || o.start_s() < 0.0)
      return Bad(at + "start_s", "finite and >= 0", o.start_s());
    if (!std::isfinite(o.end_s()) || !(o.end_s() > o.start_s()))
      return Bad(at + "end_s", "finite and > start_s", o.end_s());
    s.impairments.outages.push_back({.start_s = o.start_s(), .end_s = o.end_s()});
  }
  for (const auto& [value, name] :
       {std::pair{imp.corruption_probability(), "impairments.corruption_probability"},
        std::pair{imp.duplicate_probability(), "impairments.duplicate_probability"},
        std::pair{imp.reorder_probability(), "impairments.reorder_probability"}}) {
    if (!IsProbability(value)) return Bad(name, "in [0, 1]", value);
  }
  if (!std::isfinite(imp.reorder_delay_s()) || imp.reorder_delay_s() < 0.0)
    return Bad("impairments.reorder_delay_s", "finite and >= 0", imp.reorder_delay_s());
  s.impairments.corruption_probability = imp.corruption_probability();
  s.impairments.duplicate_probability = imp.duplicate_probability();
  s.impairments.reorder_probability = imp.reorder_probability();
  s.impairments.reorder_delay_s = imp.reorder_delay_s();
  // A backstop: the medium's own rules (the names above are the config's).
  if (Status st = ValidateImpairmentConfig(s.impairments); !st.ok()) return st;
  return s;
}

Result<ModemLink> ModemLink::Create(const MediumSettings& settings, size_t max_frame_bytes,
                                    size_t max_queued_packets) {
  Result<Medium> medium = Medium::Create(settings.modem, settings.impairments, settings.seed);
  if (!medium.ok()) return medium.status();
  if (max_queued_packets < 1) return Status::InvalidArgument("max_queued_frames must be >= 1");
  return ModemLink(std::move(*medium), max_frame_bytes, max_queued_packets);
}

ModemLink::ModemLink(Medium medium, size_t max_frame_bytes, size_t max_queued_packets)
    : medium_(std::move(medium)),
      max_queued_packets_(max_queued_packets),
      decoders_{FrameStream(max_frame_bytes), FrameStream(max_frame_bytes)} {}

bool ModemLink::OfferFrame(Seconds now, End from, std::span<const uint8_t> payload) {
  ChannelStats& stats = frames_[Index(from)];
  const std::vector<uint8_t> frame = EncodeFrame(payload);
  ++stats.frames_offered;
  stats.bytes_offered += frame.size();
  const size_t packet_bytes = medium_.modem().packet_bytes;
  const size_t packets = (frame.size() + packet_bytes - 1) / packet_bytes;
  medium_.Advance(now);
  if (medium_.queued(from) + packets > max_queued_packets_) {
    ++stats.frames_dropped;
    return false;
  }
  for (size_t at = 0; at < frame.size(); at += packet_bytes) {
    const size_t n = std::min(packet_bytes, frame.size() - at);
    Result<uint64_t> sequence =
        medium_.Offer(now, from,
                      std::vector<uint8_t>(frame.begin() + static_cast<std::ptrdiff_t>(at),
                                           frame.begin() + static_cast<std::ptrdiff_t>(at + n)));
    // Sizes are within packet_bytes and the queue was checked above.
    assert(sequence.ok());
    (void)sequence;
  }
  return true;
}

const char* ModemLink::ClassName(size_t index) {
  static constexpr const char* kNames[kClassCount] = {
      "command", "ack", "status", "partial_mosaic", "detail_mosaic", "arq_ack", "other"};
  return index < kClassCount ? kNames[index] : "other";
}

namespace {

// The class index of a transport packet, from its readable header.
uint8_t ClassOfPacket(std::span<const uint8_t> bytes) {
  constexpr uint8_t kArqAck = 5, kOther = 6;
  const std::optional<link::PacketHeader> h = link::PeekPacketHeader(bytes);
  if (!h || h->kind == link::PacketHeader::Kind::kUnknown) return kOther;
  if (h->kind == link::PacketHeader::Kind::kAck) return kArqAck;
  return h->rank <= link::kRankDetailMosaic ? h->rank : kOther;
}

}  // namespace

void ModemLink::SettleLost(End from) {
  auto& by_seq = class_of_sequence_[Index(from)];
  for (uint64_t seq : medium_.TakeLost(from)) {
    const auto it = by_seq.find(seq);
    if (it == by_seq.end()) continue;
    ++classes_[Index(from)][it->second].packets_lost;
    by_seq.erase(it);
  }
}

Status ModemLink::OfferPacket(Seconds now, End from, std::vector<uint8_t> packet) {
  ChannelStats& stats = frames_[Index(from)];
  ++stats.frames_offered;
  stats.bytes_offered += packet.size();
  sends_packets_[Index(from)] = true;
  medium_.Advance(now);
  if (medium_.queued(from) >= max_queued_packets_) {
    ++stats.frames_dropped;
    return Status::Unavailable("the modem's transmit queue is full (" +
                               std::to_string(max_queued_packets_) + " packets)");
  }
  const uint8_t c = ClassOfPacket(packet);
  ClassStats& cs = classes_[Index(from)][c];
  ++cs.packets_offered;
  cs.bytes_offered += packet.size();
  Result<uint64_t> sequence = medium_.Offer(now, from, std::move(packet));
  if (!sequence.ok()) {
    ++stats.frames_dropped;
    return sequence.status();
  }
  class_of_sequence_[Index(from)][*sequence] = c;
  return Status::Ok();
}

std::vector<ModemLink::Arrival> ModemLink::TakeFrames(Seconds now, End at) {
  ChannelStats& stats = frames_[Index(Other(at))];
  FrameStream& decoder = decoders_[Index(at)];
  std::vector<Arrival> out;
  const End from = Other(at);
  auto arrived = medium_.TakeArrived(now, at);
  SettleLost(from);
  for (ArrivedPacket& packet : arrived) {
    if (sends_packets_[Index(from)]) {
      auto& by_seq = class_of_sequence_[Index(from)];
      if (const auto it = by_seq.find(packet.sequence); it != by_seq.end() && !packet.duplicate) {
        ClassStats& cs = classes_[Index(from)][it->second];
        if (packet.corrupted) {
          ++cs.packets_corrupted;
        } else {
          ++cs.packets_delivered;
          cs.bytes_delivered += packet.bytes.size();
          cs.latency_s.push_back((packet.arrival - packet.offered).count());
        }
        by_seq.erase(it);
      }
      ++stats.frames_delivered;
      stats.bytes_delivered += packet.bytes.size();
      stats.max_latency_s =
          std::max(stats.max_latency_s, (packet.arrival - packet.offered).count());
      out.push_back({kFrameModemPacket, std::move(packet.bytes)});
      continue;
    }
    decoder.Append(packet.bytes);
    FrameStream::Event event;
    while (decoder.Next(&event)) {
      if (event.ok) {
        ++stats.frames_delivered;
        stats.bytes_delivered += event.payload.size() + kFrameHeaderBytes;
        // The frame is complete with this packet, offered with the rest of the frame.
        stats.max_latency_s =
            std::max(stats.max_latency_s, (packet.arrival - packet.offered).count());
        out.push_back({0, std::move(event.payload)});
      } else {
        ++stats.frames_bad;
        spdlog::debug("{} -> {}: bad frame from the modem: {}", EndName(Other(at)), EndName(at),
                      event.error);
      }
    }
  }
  return out;
}

ChannelStats ModemLink::frame_stats(End from) const {
  ChannelStats s = frames_[Index(from)];
  s.busy_s = medium_.stats(from).busy_s;
  return s;
}

nlohmann::json ModemLink::ClassesJson(End from) {
  SettleLost(from);
  nlohmann::json out = nlohmann::json::object();
  for (size_t c = 0; c < kClassCount; ++c) {
    const ClassStats& s = classes_[Index(from)][c];
    if (s.packets_offered == 0) continue;
    const LatencySummary l = SummariseLatency(s.latency_s);
    out[ClassName(c)] = {{"packets_offered", s.packets_offered},
                         {"bytes_offered", s.bytes_offered},
                         {"packets_lost", s.packets_lost},
                         {"packets_corrupted", s.packets_corrupted},
                         {"packets_delivered", s.packets_delivered},
                         {"bytes_delivered", s.bytes_delivered},
                         {"latency_p50_s", l.p50_s},
                         {"latency_p95_s", l.p95_s},
                         {"latency_max_s", l.max_s}};
  }
  return out;
}

nlohmann::json ModemLink::MediumJson(Seconds now, End from) {
  const DirectionReport r = medium_.Report(now, from);
  const DirectionStats& s = r.stats;
  return nlohmann::json{
      {"packets_offered", s.packets_offered},
      {"packets_refused", s.packets_refused},
      {"packets_on_air", s.packets_sent},
      {"bytes_on_air", s.bytes_sent},
      {"packets_lost", s.packets_lost},
      {"packets_lost_outage", s.packets_lost_outage},
      {"packets_delivered", s.packets_delivered},
      {"bytes_delivered", s.bytes_delivered},
      {"packets_corrupted", s.packets_corrupted},
      {"packets_duplicated", s.packets_duplicated},
      {"packets_reordered", s.packets_reordered},
      {"packets_queued", medium_.queued(from)},
      {"packets_in_flight", medium_.in_flight(from)},
      {"utilisation", r.utilisation},
      {"queueing_delay_mean_s", r.mean_queueing_delay_s},
      {"queueing_delay_max_s", s.queueing_delay_max_s},
      {"latency_p50_s", r.latency.p50_s},
      {"latency_p95_s", r.latency.p95_s},
      {"latency_max_s", r.latency.max_s},
      {"classes", ClassesJson(from)},
  };
}

}  // namespace fls::link_sim
