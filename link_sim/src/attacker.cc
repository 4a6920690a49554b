#include "fls/link_sim/attacker.h"

#include <cmath>
#include <string>

#include "fls/common/crc32c.h"
#include "fls/common/envelope.h"
#include "fls/common/link/packet.h"
#include "fls/common/link/seal.h"
#include "fls/proto/wire.pb.h"

namespace fls::link_sim {
namespace {

constexpr size_t kHeardKept = 512;
// Forged commands carry ids from here up, so a soak can tell them from the vessel's.
constexpr uint64_t kForgedCommandIdBase = uint64_t{0xF0} << 56;

size_t Index(End e) { return static_cast<size_t>(e); }

bool Sealed(std::span<const uint8_t> p) {
  return !p.empty() && (p[0] >> 6) == link::kSealedVersion;
}

// The counter varint of a sealed packet and its length, or nullopt.
std::optional<std::pair<uint64_t, size_t>> Counter(std::span<const uint8_t> p) {
  uint64_t v = 0;
  for (size_t i = 0; i < link::kCounterBudgetBytes && 1 + i < p.size(); ++i) {
    v |= static_cast<uint64_t>(p[1 + i] & 0x7F) << (7 * i);
    if ((p[1 + i] & 0x80) == 0) return std::pair(v, i + 1);
  }
  return std::nullopt;
}

void PutVarint(std::vector<uint8_t>* out, uint64_t v) {
  while (v >= 0x80) {
    out->push_back(static_cast<uint8_t>(v | 0x80));
    v >>= 7;
  }
  out->push_back(static_cast<uint8_t>(v));
}

void FixCrc(std::vector<uint8_t>* p) {
  if (p->size() < 1 + link::kPacketCrcBytes) return;
  const size_t body = p->size() - link::kPacketCrcBytes;
  const uint32_t crc = Crc32c(std::span(p->data(), body));
  for (int i = 0; i < 4; ++i) (*p)[body + i] = static_cast<uint8_t>(crc >> (8 * i));
}

bool IsCommandPacket(std::span<const uint8_t> p) {
  auto h = link::PeekPacketHeader(p);
  return h && h->kind == link::PacketHeader::Kind::kData && h->rank == 0;
}

}  // namespace

Status ParseInjectSpec(const std::string& text, config::LinkSimConfig::Attack* attack) {
  const size_t colon = text.find(':');
  const std::string kind = text.substr(0, colon);
  const std::string arg = colon == std::string::npos ? "" : text.substr(colon + 1);
  auto number = [&](double* out) {
    if (arg.empty()) return true;
    try {
      size_t used = 0;
      *out = std::stod(arg, &used);
      return used == arg.size() && std::isfinite(*out) && *out >= 0;
    } catch (const std::exception&) {
      return false;
    }
  };
  double v = 0;
  if (kind == "forged" || kind == "replay") {
    v = 100;
    if (!number(&v) || v != std::floor(v) || v > 1e6) {
      return Status::InvalidArgument("'" + text + "': " + kind +
                                     ":N takes a whole number of packets, 0..1000000");
    }
    if (kind == "forged") {
      attack->set_forged(static_cast<uint32_t>(v));
    } else {
      attack->set_replayed(static_cast<uint32_t>(v));
    }
    return Status::Ok();
  }
  if (kind == "corrupt") {
    v = 0.05;
    if (!number(&v) || v > 1) {
      return Status::InvalidArgument("'" + text + "': corrupt:P takes a fraction in [0, 1]");
    }
    attack->set_corrupt_probability(v);
    return Status::Ok();
  }
  return Status::InvalidArgument("unknown attack '" + kind +
                                 "'; valid: forged[:N], replay[:N], corrupt[:P]");
}

bool AttackRequested(const config::LinkSimConfig& c) {
  return c.has_inject() && (c.inject().forged() > 0 || c.inject().replayed() > 0 ||
                            c.inject().corrupt_probability() > 0);
}

Status ValidateAttackConfig(const config::LinkSimConfig::Attack& a) {
  auto bad = [](const std::string& field, const std::string& want, double got) {
    return Status::InvalidArgument("inject." + field + " must be " + want + " (got " +
                                   std::to_string(got) + ")");
  };
  if (!(a.corrupt_probability() >= 0 && a.corrupt_probability() <= 1)) {
    return bad("corrupt_probability", "in [0, 1]", a.corrupt_probability());
  }
  if (!(a.start_s() >= 0) || !std::isfinite(a.start_s()))
    return bad("start_s", ">= 0", a.start_s());
  if (!(a.interval_s() > 0) || !std::isfinite(a.interval_s())) {
    return bad("interval_s", "> 0", a.interval_s());
  }
  return Status::Ok();
}

Attacker::Attacker(const config::LinkSimConfig::Attack& attack, uint64_t seed)
    : attack_(attack), rng_(MixSeed(seed, 0xA77AC4, 0, 0)) {}

bool Attacker::OnPacket(End from, std::vector<uint8_t>* bytes) {
  ++stats_.captured;
  if (Sealed(*bytes)) {
    if (auto c = Counter(*bytes)) {
      highest_counter_seen_[Index(from)] = std::max(highest_counter_seen_[Index(from)], c->first);
    }
  }
  const bool corrupt = attack_.corrupt_probability() > 0 && !bytes->empty() &&
                       rng_.NextUniform() < attack_.corrupt_probability();
  if (!corrupt) {
    // Kept for replay only as it arrives: a replay of a packet this attacker spoiled would be
    // its first intact copy, which the receiver rightly takes.
    auto& heard = heard_[Index(from)];
    heard.push_back(*bytes);
    if (heard.size() > kHeardKept) heard.pop_front();
    return false;
  }
  const int flips = 1 + static_cast<int>(rng_.NextU64() % 8);
  for (int i = 0; i < flips; ++i) {
    const uint64_t bit = rng_.NextU64() % (bytes->size() * 8);
    (*bytes)[bit / 8] ^= static_cast<uint8_t>(1u << (bit % 8));
  }
  if (!Sealed(*bytes)) FixCrc(bytes);  // Past the checksum: only a MAC can tell.
  ++stats_.corrupted;
  return true;
}

std::optional<Attacker::Injection> Attacker::Forge(size_t packet_bytes) {
  const uint64_t k = forged_;
  if (k % 2 == 0) {
    // A GO BACK to a point of the attacker's choosing, as a plaintext packet the vehicle would
    // take if it did not insist on a seal.
    wire::Command command;
    command.set_id(kForgedCommandIdBase + k);
    wire::GoBack* go = command.mutable_go_back();
    go->set_lat_deg(43.0 + 0.001 * static_cast<double>(k % 50));
    go->set_lon_deg(5.0);
    go->set_radius_m(15.0);
    const std::vector<uint8_t> envelope =
        MakeEnvelope(kVesselId, 1, kForgedCommandIdBase + k, wire::KIND_COMMAND, 0.0, command);
    std::vector<uint8_t> packet =
        link::EncodePacket(link::DataPacket{.message_id = kForgedCommandIdBase + k,
                                            .fragment_index = 0,
                                            .fragment_count = 1,
                                            .poll_id = 1,
                                            .payload = envelope,
                                            .rank = 0});
    if (packet.size() <= packet_bytes) return Injection{End::kSubsea, std::move(packet)};
  }
  // A captured command of the vessel's, its ciphertext altered, under a counter above any
  // seen (so that no replay window stops it): only the tag can.
  const auto& heard = heard_[Index(End::kTopside)];
  std::vector<uint8_t> base;
  for (auto it = heard.rbegin(); it != heard.rend(); ++it) {
    if (Sealed(*it) && IsCommandPacket(*it)) {
      base = *it;
      break;
    }
  }
  std::vector<uint8_t> out;
  uint64_t counter = highest_counter_seen_[Index(End::kTopside)] + 1 + k;
  if (auto c = base.empty() ? std::nullopt : Counter(base)) {
    out.push_back(base[0]);
    PutVarint(&out, counter);
    out.insert(out.end(), base.begin() + 1 + static_cast<std::ptrdiff_t>(c->second), base.end());
  } else {
    out.push_back(static_cast<uint8_t>(link::kSealedVersion << 6));
    PutVarint(&out, counter);
    for (int i = 0; i < 48; ++i) out.push_back(static_cast<uint8_t>(rng_.NextU64()));
  }
  const size_t at = std::min(out.size() - 1, size_t{8} + k % 8);
  out[at] ^= static_cast<uint8_t>(1u << (k % 8));
  if (out.size() > packet_bytes) out.resize(packet_bytes);
  return Injection{End::kSubsea, std::move(out)};
}

std::optional<Attacker::Injection> Attacker::Replay() {
  // The vessel's packets (commands among them) to the vehicle, else the vehicle's to the vessel.
  for (End from : {End::kTopside, End::kSubsea}) {
    const auto& heard = heard_[Index(from)];
    if (heard.empty()) continue;
    const std::vector<uint8_t>& p = heard[static_cast<size_t>(rng_.NextU64() % heard.size())];
    return Injection{Other(from), p};
  }
  return std::nullopt;
}

std::vector<Attacker::Injection> Attacker::Due(Seconds now, size_t packet_bytes) {
  std::vector<Injection> out;
  while (!done() &&
         now.count() >= attack_.start_s() + static_cast<double>(ticks_) * attack_.interval_s()) {
    ++ticks_;
    if (forged_ < attack_.forged()) {
      if (auto f = Forge(packet_bytes)) {
        out.push_back(std::move(*f));
        ++forged_;
        ++stats_.forged_sent;
      }
    }
    if (replayed_ < attack_.replayed()) {
      if (auto r = Replay()) {
        out.push_back(std::move(*r));
        ++replayed_;
        ++stats_.replayed_sent;
      }
    }
  }
  return out;
}

std::optional<Seconds> Attacker::NextEvent() const {
  if (done()) return std::nullopt;
  return Seconds(attack_.start_s() + static_cast<double>(ticks_) * attack_.interval_s());
}

bool Attacker::done() const {
  return forged_ >= attack_.forged() && replayed_ >= attack_.replayed();
}

nlohmann::json Attacker::StatsJson() const {
  return {{"forged_sent", stats_.forged_sent},
          {"replayed_sent", stats_.replayed_sent},
          {"corrupted", stats_.corrupted},
          {"captured", stats_.captured},
          {"forged_planned", attack_.forged()},
          {"replayed_planned", attack_.replayed()},
          {"corrupt_probability", attack_.corrupt_probability()}};
}

}  // namespace fls::link_sim
