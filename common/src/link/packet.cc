#include "fls/common/link/packet.h"

#include <cassert>
#include <optional>
#include <string>

#include "fls/common/crc32c.h"

namespace fls::link {
namespace {

constexpr uint8_t kKindData = 0;
constexpr uint8_t kKindAck = 1;
constexpr uint8_t kKindRepair = 2;
constexpr uint8_t kFlagBit = 0x01;
constexpr uint8_t kReservedBits = 0x0e;  // ACKs; data and repair packets carry the rank there.
constexpr int kRankShift = 1;

void PutVarint(std::vector<uint8_t>* out, uint64_t value) {
  while (value >= 0x80) {
    out->push_back(static_cast<uint8_t>(value | 0x80));
    value >>= 7;
  }
  out->push_back(static_cast<uint8_t>(value));
}

// Reads varints from a bounded body, remembering the first error.
class Reader {
 public:
  Reader(std::span<const uint8_t> body, size_t start) : body_(body), pos_(start) {}

  // The varint named `field` at the current offset, at most `max`; nullopt after an error.
  std::optional<uint64_t> Varint(const char* field, uint64_t max) {
    const size_t start = pos_;
    uint64_t value = 0;
    for (int shift = 0;; shift += 7) {
      if (pos_ >= body_.size()) {
        return Fail(start, std::string("varint ") + field + " runs past the end of the packet");
      }
      const uint8_t b = body_[pos_++];
      if (shift == 63 && b > 1) {
        return Fail(start, std::string("varint ") + field + " overflows 64 bits");
      }
      value |= static_cast<uint64_t>(b & 0x7f) << shift;
      if ((b & 0x80) == 0) {
        if (b == 0 && shift > 0) {
          return Fail(start, std::string("varint ") + field + " is not minimally encoded");
        }
        break;
      }
    }
    if (value > max) {
      return Fail(start, std::string(field) + " = " + std::to_string(value) +
                             " is out of range (at most " + std::to_string(max) + ")");
    }
    return value;
  }

  std::nullopt_t Fail(size_t offset, std::string what) {
    if (error_.empty()) error_ = "byte " + std::to_string(offset) + ": " + std::move(what);
    return std::nullopt;
  }

  size_t pos() const { return pos_; }
  size_t remaining() const { return body_.size() - pos_; }
  std::span<const uint8_t> Take(size_t n) {
    auto s = body_.subspan(pos_, n);
    pos_ += n;
    return s;
  }
  Status Error() const { return Status::Corruption("link packet: " + error_); }

 private:
  std::span<const uint8_t> body_;
  size_t pos_;
  std::string error_;
};

// The poll id that follows when the poll flag is set (0 without it); nullopt, with the error
// in `r`, when it is missing, 0 or out of range.
std::optional<uint64_t> ReadPoll(Reader& r, bool flag) {
  if (!flag) return 0;
  const size_t at = r.pos();
  const auto p = r.Varint("poll_id", kMaxPollId);
  if (!p) return std::nullopt;
  if (*p == 0) return r.Fail(at, "poll flag set with poll_id 0");
  return p;
}

}  // namespace

size_t VarintBytes(uint64_t value) {
  size_t n = 1;
  while (value >= 0x80) {
    value >>= 7;
    ++n;
  }
  return n;
}

size_t DataOverheadBytes(const DataPacket& p) {
  return 1 + VarintBytes(p.message_id) + VarintBytes(p.fragment_index) +
         VarintBytes(p.fragment_count) + (p.poll_id != 0 ? VarintBytes(p.poll_id) : 0) +
         kPacketCrcBytes;
}

size_t AckEntryBytes(const AckEntry& e) {
  const size_t n = e.complete ? 0 : e.received.size();
  return VarintBytes(e.message_id) + VarintBytes(n) + (n + 7) / 8;
}

size_t AckBytes(uint32_t echo_poll_id, uint32_t hold_ms, size_t entry_count, size_t entry_bytes) {
  return 1 + VarintBytes(echo_poll_id) + VarintBytes(hold_ms) + VarintBytes(entry_count) +
         entry_bytes + kPacketCrcBytes;
}

std::vector<uint8_t> EncodePacket(const Packet& packet) {
  std::vector<uint8_t> out;
  if (const auto* d = std::get_if<DataPacket>(&packet)) {
    assert(d->fragment_count >= 1 && d->fragment_count <= kMaxFragmentCount);
    assert(d->fragment_index < d->fragment_count);
    assert(d->poll_id <= kMaxPollId);
    out.reserve(DataOverheadBytes(*d) + d->payload.size());
    assert(d->rank <= kMaxPacketRank);
    out.push_back(static_cast<uint8_t>(kPacketVersion << 6 | kKindData << 4 |
                                       d->rank << kRankShift | (d->poll_id != 0 ? kFlagBit : 0)));
    PutVarint(&out, d->message_id);
    PutVarint(&out, d->fragment_index);
    PutVarint(&out, d->fragment_count);
    if (d->poll_id != 0) PutVarint(&out, d->poll_id);
    out.insert(out.end(), d->payload.begin(), d->payload.end());
  } else if (const auto* f = std::get_if<RepairPacket>(&packet)) {
    assert(f->group_size >= 1 && f->fragment_count <= kMaxFragmentCount);
    assert(f->first_index + f->group_size <= f->fragment_count);
    assert(f->poll_id <= kMaxPollId);
    assert(f->rank <= kMaxPacketRank);
    out.push_back(static_cast<uint8_t>(kPacketVersion << 6 | kKindRepair << 4 |
                                       f->rank << kRankShift | (f->poll_id != 0 ? kFlagBit : 0)));
    PutVarint(&out, f->message_id);
    PutVarint(&out, f->first_index);
    PutVarint(&out, f->group_size);
    PutVarint(&out, f->fragment_count);
    PutVarint(&out, f->last_bytes);
    if (f->poll_id != 0) PutVarint(&out, f->poll_id);
    out.insert(out.end(), f->payload.begin(), f->payload.end());
  } else {
    const auto& a = std::get<AckPacket>(packet);
    out.push_back(
        static_cast<uint8_t>(kPacketVersion << 6 | kKindAck << 4 | (a.more ? kFlagBit : 0)));
    PutVarint(&out, a.echo_poll_id);
    PutVarint(&out, a.hold_ms);
    PutVarint(&out, a.entries.size());
    for (const AckEntry& e : a.entries) {
      PutVarint(&out, e.message_id);
      if (e.complete) {
        PutVarint(&out, 0);
        continue;
      }
      assert(!e.received.empty() && e.received.size() <= kMaxFragmentCount);
      PutVarint(&out, e.received.size());
      const size_t first = out.size();
      out.resize(first + (e.received.size() + 7) / 8, 0);
      for (size_t i = 0; i < e.received.size(); ++i) {
        if (e.received[i]) out[first + i / 8] |= static_cast<uint8_t>(1u << (i % 8));
      }
    }
  }
  const uint32_t crc = Crc32c(out);
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<uint8_t>(crc >> (8 * i)));
  return out;
}

std::optional<PacketHeader> PeekPacketHeader(std::span<const uint8_t> bytes) {
  // A sealed packet (seal.h, version 2) keeps byte 0's other bits readable.
  const uint8_t version = bytes.empty() ? 0 : bytes[0] >> 6;
  if (bytes.size() < 1 + kPacketCrcBytes || (version != kPacketVersion && version != 2)) {
    return std::nullopt;
  }
  PacketHeader h;
  h.sealed = version == 2;
  switch ((bytes[0] >> 4) & 0x3) {
    case kKindData:
      h.kind = PacketHeader::Kind::kData;
      break;
    case kKindAck:
      h.kind = PacketHeader::Kind::kAck;
      break;
    case kKindRepair:
      h.kind = PacketHeader::Kind::kRepair;
      break;
    default:
      h.kind = PacketHeader::Kind::kUnknown;
  }
  if (h.kind != PacketHeader::Kind::kAck) {
    h.rank = static_cast<uint8_t>((bytes[0] & kReservedBits) >> kRankShift);
  }
  return h;
}

Result<Packet> DecodePacket(std::span<const uint8_t> bytes) {
  if (bytes.size() < 1 + kPacketCrcBytes) {
    return Status::Corruption("link packet: " + std::to_string(bytes.size()) +
                              " bytes is shorter than the smallest packet (" +
                              std::to_string(1 + kPacketCrcBytes) + " bytes)");
  }
  const auto body = bytes.first(bytes.size() - kPacketCrcBytes);
  uint32_t stored = 0;
  for (size_t i = 0; i < 4; ++i) stored |= static_cast<uint32_t>(bytes[body.size() + i]) << (8 * i);
  const uint32_t computed = Crc32c(body);
  if (stored != computed) {
    return Status::Corruption("link packet of " + std::to_string(bytes.size()) +
                              " bytes: checksum mismatch at byte " + std::to_string(body.size()) +
                              " (stored " + std::to_string(stored) + ", computed " +
                              std::to_string(computed) + "): garbled or truncated, drop it");
  }
  const uint8_t b0 = body[0];
  if ((b0 >> 6) != kPacketVersion) {
    return Status::Corruption("link packet: byte 0: version " + std::to_string(b0 >> 6) +
                              " is not " + std::to_string(kPacketVersion));
  }
  const uint8_t kind = (b0 >> 4) & 0x3;
  const uint8_t rank = static_cast<uint8_t>((b0 & kReservedBits) >> kRankShift);
  if (kind == kKindAck && rank != 0) {
    return Status::Corruption("link packet: byte 0: reserved bits set");
  }
  const bool flag = (b0 & kFlagBit) != 0;
  Reader r(body, 1);
  auto fail = [&r]() -> Result<Packet> { return r.Error(); };
  if (kind == kKindData) {
    const auto id = r.Varint("message_id", UINT64_MAX);
    const auto count_limit = kMaxFragmentCount;
    const auto index = r.Varint("fragment_index", count_limit - 1);
    const auto count = r.Varint("fragment_count", count_limit);
    if (!id || !index || !count) return fail();
    if (*count == 0) return Status::Corruption("link packet: fragment_count is 0");
    if (*index >= *count) {
      return Status::Corruption("link packet: fragment_index " + std::to_string(*index) +
                                " is not below fragment_count " + std::to_string(*count));
    }
    const std::optional<uint64_t> poll = ReadPoll(r, flag);
    if (!poll) return r.Error();
    const auto payload = r.Take(r.remaining());
    return Packet(DataPacket{.message_id = *id,
                             .fragment_index = static_cast<uint32_t>(*index),
                             .fragment_count = static_cast<uint32_t>(*count),
                             .poll_id = static_cast<uint32_t>(*poll),
                             .payload = {payload.begin(), payload.end()},
                             .rank = rank});
  }
  if (kind == kKindRepair) {
    const auto id = r.Varint("message_id", UINT64_MAX);
    const auto first = r.Varint("first_index", kMaxFragmentCount - 1);
    const auto size = r.Varint("group_size", kMaxFragmentCount);
    const auto count = r.Varint("fragment_count", kMaxFragmentCount);
    const auto last = r.Varint("last_bytes", UINT32_MAX);
    if (!id || !first || !size || !count || !last) return fail();
    if (*size == 0) return Status::Corruption("link packet: repair group_size is 0");
    if (*first + *size > *count) {
      return Status::Corruption("link packet: repair group [" + std::to_string(*first) + ", " +
                                std::to_string(*first + *size) + ") is not within " +
                                std::to_string(*count) + " fragments");
    }
    if (*first + *size < *count && *last != 0) {
      return Status::Corruption(
          "link packet: repair last_bytes set for a group without the "
          "message's last fragment");
    }
    const std::optional<uint64_t> poll = ReadPoll(r, flag);
    if (!poll) return r.Error();
    const auto payload = r.Take(r.remaining());
    if (*first + *size == *count && *last > payload.size()) {
      return Status::Corruption("link packet: repair last_bytes " + std::to_string(*last) +
                                " exceeds its " + std::to_string(payload.size()) + "-byte payload");
    }
    return Packet(RepairPacket{.message_id = *id,
                               .first_index = static_cast<uint32_t>(*first),
                               .group_size = static_cast<uint32_t>(*size),
                               .fragment_count = static_cast<uint32_t>(*count),
                               .last_bytes = static_cast<uint32_t>(*last),
                               .poll_id = static_cast<uint32_t>(*poll),
                               .payload = {payload.begin(), payload.end()},
                               .rank = rank});
  }
  if (kind != kKindAck) {
    return Status::Corruption("link packet: byte 0: unknown kind " + std::to_string(kind));
  }
  const auto echo = r.Varint("echo_poll_id", kMaxPollId);
  const auto hold = r.Varint("hold_ms", UINT32_MAX);
  const auto n_entries = r.Varint("entry_count", UINT32_MAX);
  if (!echo || !hold || !n_entries) return fail();
  // Each entry takes at least 2 bytes: refuse counts the packet cannot hold before allocating.
  if (*n_entries > r.remaining() / 2) {
    return Status::Corruption("link packet: entry_count " + std::to_string(*n_entries) +
                              " does not fit the " + std::to_string(r.remaining()) + " bytes left");
  }
  AckPacket ack{.echo_poll_id = static_cast<uint32_t>(*echo),
                .hold_ms = static_cast<uint32_t>(*hold),
                .more = flag,
                .entries = {}};
  ack.entries.reserve(*n_entries);
  for (uint64_t k = 0; k < *n_entries; ++k) {
    const auto id = r.Varint("entry message_id", UINT64_MAX);
    const auto n = r.Varint("entry fragment_count", kMaxFragmentCount);
    if (!id || !n) return fail();
    AckEntry e{.message_id = *id, .complete = *n == 0, .received = {}};
    if (*n > 0) {
      const size_t map_bytes = (*n + 7) / 8;
      if (r.remaining() < map_bytes) {
        r.Fail(r.pos(), "bitmap of " + std::to_string(*n) + " fragments runs past the end");
        return fail();
      }
      const size_t at = r.pos();
      const auto map = r.Take(map_bytes);
      const unsigned used = static_cast<unsigned>(*n % 8);
      if (used != 0 && (map.back() >> used) != 0) {
        return Status::Corruption("link packet: byte " + std::to_string(at + map_bytes - 1) +
                                  ": bitmap padding bits set");
      }
      e.received.resize(*n);
      for (size_t i = 0; i < *n; ++i) e.received[i] = (map[i / 8] >> (i % 8)) & 1;
    }
    ack.entries.push_back(std::move(e));
  }
  if (r.remaining() != 0) {
    return Status::Corruption("link packet: " + std::to_string(r.remaining()) +
                              " trailing bytes after the ACK entries");
  }
  return Packet(std::move(ack));
}

}  // namespace fls::link
