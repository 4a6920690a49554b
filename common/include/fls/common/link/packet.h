// Modem packets of the reliable transport (issue 6, items 5 and 6): a compact bit-packed header
// in DCCL's spirit, varint fields, and a CRC-32C per packet. Pure functions over bytes.
//
// Layout (varints are unsigned LEB128, minimal length; a longer encoding is refused):
//   byte 0        bits 7-6 version (kPacketVersion), bits 5-4 kind (0 data, 1 ack, 2 repair),
//                 bit 0 a flag (data and repair: poll = "answer with an ACK now"; ack: more =
//                 "another ACK for the same poll follows"), bits 3-1: data and repair, the
//                 message's rank (0 command .. 4 detail mosaic; arq.h), readable by the modem
//                 for its per-class statistics at no cost in bytes; ack, zero.
//   data:         varint message_id, varint fragment_index, varint fragment_count,
//                 [varint poll_id, 1..kMaxPollId, only when poll], payload bytes.
//   ack:          varint echo_poll_id (0: not an answer to a poll), varint hold_ms (how long
//                 the receiver held the poll before answering), varint entry count, then per
//                 entry: varint message_id, varint n; n = 0 means "message complete", else n is
//                 the fragment count followed by ceil(n / 8) bitmap bytes, fragment i at bit
//                 i % 8 of byte i / 8, padding bits zero.
//   repair:       varint message_id, varint first_index, varint group_size, varint
//                 fragment_count, varint last_bytes, [varint poll_id, only when poll], payload:
//                 the XOR of fragments [first_index, first_index + group_size), each padded
//                 with zeros to the longest; last_bytes is the payload length of the message's
//                 last fragment when the group holds it (else 0), so that fragment can be
//                 rebuilt to its length. One lost fragment of the group is rebuilt from it.
//   last 4 bytes  CRC-32C of every byte before it, little-endian.
// A data packet of a message with id < 16,384 and fewer than 128 fragments has 1 + 2 + 1 + 1
// header bytes, 1 more on the poll packet, and the 4-byte CRC: 9 to 10 bytes in all.
//
// The checksum is a full CRC-32C rather than a CRC-16: both detect every 1 to 3 bit error in a
// 2,048-byte packet, but a CRC-16 lets 1 in 65,536 badly garbled packets through, which a long
// mission with a noisy channel would reach; 2 more bytes in 2,048 cost 0.1 %.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <variant>
#include <vector>

#include "fls/common/status.h"

namespace fls::link {

inline constexpr uint8_t kPacketVersion = 1;
inline constexpr size_t kPacketCrcBytes = 4;
// Fragments per message: an ACK bitmap of a whole message (512 bytes) fits one modem packet of
// 2,048 bytes; smaller modems limit it further (see MaxFragmentCount).
inline constexpr uint32_t kMaxFragmentCount = 4096;
// Poll ids wrap within 1..127 so that they take one varint byte.
inline constexpr uint32_t kMaxPollId = 127;
inline constexpr uint8_t kMaxPacketRank = 7;  // 3 bits.

struct DataPacket {
  uint64_t message_id = 0;
  uint32_t fragment_index = 0;  // < fragment_count.
  uint32_t fragment_count = 1;  // 1..kMaxFragmentCount.
  uint32_t poll_id = 0;         // 0: no poll; else 1..kMaxPollId.
  std::vector<uint8_t> payload;
  uint8_t rank = 0;  // The message's rank, 0..kMaxPacketRank.
};

struct AckEntry {
  uint64_t message_id = 0;
  bool complete = false;       // The whole message arrived (received is then empty).
  std::vector<bool> received;  // When !complete: one per fragment, size = fragment count >= 1.
};

struct AckPacket {
  uint32_t echo_poll_id = 0;  // The poll this answers, 0 for an unsolicited ACK.
  uint32_t hold_ms = 0;       // Time between the poll's arrival and this ACK's hand-out.
  bool more = false;          // Another ACK for the same poll follows (the entries did not fit).
  std::vector<AckEntry> entries;
};

// An erasure-coded repair packet: the XOR of a group of a message's fragments (issue 6, item 10).
struct RepairPacket {
  uint64_t message_id = 0;
  uint32_t first_index = 0;     // The group is [first_index, first_index + group_size).
  uint32_t group_size = 1;      // >= 1, and the group within fragment_count.
  uint32_t fragment_count = 1;  // The message's.
  uint32_t last_bytes = 0;      // Payload bytes of fragment fragment_count - 1 if in the group.
  uint32_t poll_id = 0;
  std::vector<uint8_t> payload;
  uint8_t rank = 0;
};
// A repair packet's header is at most this many bytes longer than the data packet of the
// group's last fragment, so fragments cut this much shorter leave room for it.
inline constexpr size_t kRepairExtraBytes = 3;

using Packet = std::variant<DataPacket, AckPacket, RepairPacket>;

// Bytes of an unsigned LEB128 varint of `value` (1 to 10).
size_t VarintBytes(uint64_t value);

// Header plus CRC bytes of a data packet (everything but the payload).
size_t DataOverheadBytes(const DataPacket& packet);
// Encoded size of one ACK entry, and of an ACK with `entry_count` entries of `entry_bytes` total.
size_t AckEntryBytes(const AckEntry& entry);
size_t AckBytes(uint32_t echo_poll_id, uint32_t hold_ms, size_t entry_count, size_t entry_bytes);

// The packet's bytes. The packet must be valid (indices in range, poll id in range, each entry's
// received non-empty unless complete, at most kMaxFragmentCount); a bad one is a bug (asserts).
std::vector<uint8_t> EncodePacket(const Packet& packet);

// What byte 0 says (of a plain packet or a sealed one), read without checking the rest (no
// checksum, no copy): for routing a packet to the ARQ sender or receiver, and for a modem's
// per-class statistics. nullopt if the packet is too short or of another version. The full
// DecodePacket still judges it.
struct PacketHeader {
  enum class Kind { kData, kAck, kRepair, kUnknown };
  Kind kind = Kind::kUnknown;
  uint8_t rank = 0;     // Data and repair packets: the message's rank.
  bool sealed = false;  // Authenticated and encrypted (seal.h): byte 0 is still readable.
};
std::optional<PacketHeader> PeekPacketHeader(std::span<const uint8_t> bytes);

// Decodes one whole modem packet. Pure: no state, no I/O; safe on any input. Refuses, as
// Corruption with the byte offset and field, a packet too short, with a bad checksum, an unknown
// version or kind, reserved bits set, a truncated or overlong varint, an out-of-range field,
// non-zero bitmap padding, or trailing bytes after an ACK.
Result<Packet> DecodePacket(std::span<const uint8_t> bytes);

}  // namespace fls::link
