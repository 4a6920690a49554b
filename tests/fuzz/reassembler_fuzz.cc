// The receiving end of the reliable transport (common/link/arq.h): an ArqReceiver, and the
// Reassembler inside it, fed a sequence of modem packets at advancing mission times. The input
// is chunks (fuzz_support.h), each an op byte then a packet: op bits 0-6 advance the clock by
// that many seconds, bit 7 set passes the packet as it is, else its CRC-32C is appended (so
// mutations reach the decoder and the reassembler rather than stop at the checksum).
// Checks: memory stays within the configured limits; every delivered message is made of the
// payloads of data packets of that id (unless repair packets for it came, which rebuild
// fragments the input never held); no id is delivered twice within the dedup window; every ACK
// decodes, fits a modem packet and answers only for what was heard; the counters add up.
#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "fls/common/crc32c.h"
#include "fls/common/link/arq.h"
#include "fls/common/link/packet.h"
#include "fuzz_support.h"

namespace fls::link {
namespace {

constexpr uint8_t kOpSecondsMask = 0x7f;
constexpr uint8_t kOpRaw = 0x80;

// Small limits, so that eviction, expiry and the byte cap are all reachable.
ArqReceiverConfig FuzzConfig() {
  ArqReceiverConfig c;
  c.packet_bytes = 2048;  // An ACK of any message's whole bitmap fits (packet.h).
  c.ack_delay_s = 5.0;
  c.dedup_window = 8;
  c.reassembly.max_messages = 4;
  c.reassembly.max_bytes = 4096;
  c.reassembly.expiry_s = 40.0;
  c.reassembly.completed_window = 4;
  return c;
}

// The data payloads seen for each message id, by (fragment_count, fragment_index).
using Seen =
    std::map<uint64_t, std::map<std::pair<uint32_t, uint32_t>, std::set<std::vector<uint8_t>>>>;

// True when `message` is payload_0 + ... + payload_{count-1} with payload_i one of those seen
// for (count, i), for some fragment count.
bool MadeOfSeenPayloads(const Seen::mapped_type& seen, const std::vector<uint8_t>& message) {
  std::set<uint32_t> counts;
  for (const auto& [key, payloads] : seen) counts.insert(key.first);
  for (const uint32_t count : counts) {
    // Reachable[i] holds the offsets at which fragment i can start.
    std::set<size_t> starts = {0};
    for (uint32_t i = 0; i < count && !starts.empty(); ++i) {
      std::set<size_t> next;
      const auto it = seen.find({count, i});
      if (it == seen.end()) break;
      for (const size_t at : starts) {
        for (const auto& p : it->second) {
          if (p.size() <= message.size() - at &&
              std::equal(p.begin(), p.end(), message.begin() + static_cast<std::ptrdiff_t>(at))) {
            next.insert(at + p.size());
          }
        }
      }
      starts = std::move(next);
      if (i + 1 == count && starts.contains(message.size())) return true;
    }
  }
  return false;
}

}  // namespace
}  // namespace fls::link

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fls::link;
  const ArqReceiverConfig config = FuzzConfig();
  ArqReceiver receiver(config);
  Seen seen;
  std::set<uint64_t> repaired;  // Ids some repair packet named.
  std::set<uint64_t> heard;     // Ids of good data and repair packets.
  std::deque<uint64_t> recent;  // The last dedup_window ids delivered.
  fls::Seconds now{0};
  uint64_t packets = 0;
  std::vector<uint8_t> packet;

  for (const std::span<const uint8_t> chunk : fls::fuzz::SplitChunks({data, size})) {
    if (chunk.empty()) continue;
    const uint8_t op = chunk[0];
    now += fls::Seconds(op & kOpSecondsMask);
    packet.assign(chunk.begin() + 1, chunk.end());
    if ((op & kOpRaw) == 0) {
      const uint32_t crc = fls::Crc32c(packet);
      for (int i = 0; i < 4; ++i) packet.push_back(static_cast<uint8_t>(crc >> (8 * i)));
    }
    if (auto decoded = DecodePacket(packet); decoded.ok()) {
      if (const auto* d = std::get_if<DataPacket>(&decoded.value())) {
        seen[d->message_id][{d->fragment_count, d->fragment_index}].insert(d->payload);
        heard.insert(d->message_id);
      } else if (const auto* r = std::get_if<RepairPacket>(&decoded.value())) {
        repaired.insert(r->message_id);
        heard.insert(r->message_id);
      }
    }
    const fls::Status status = receiver.OnPacket(now, packet);
    ++packets;
    FLS_FUZZ_CHECK(status.ok() || !status.message().empty(), "an error without a reason");

    const Reassembler& r = receiver.reassembler();
    FLS_FUZZ_CHECK(r.bytes_held() <= config.reassembly.max_bytes, "max_bytes exceeded");
    FLS_FUZZ_CHECK(r.messages_in_progress() <= config.reassembly.max_messages,
                   "max_messages exceeded");

    for (const DeliveredMessage& m : receiver.TakeDelivered()) {
      FLS_FUZZ_CHECK(std::find(recent.begin(), recent.end(), m.id) == recent.end(),
                     "message " + std::to_string(m.id) + " delivered twice");
      recent.push_back(m.id);
      if (recent.size() > config.dedup_window) recent.pop_front();
      FLS_FUZZ_CHECK(m.at == now, "delivered at another time");
      if (!repaired.contains(m.id)) {
        FLS_FUZZ_CHECK(MadeOfSeenPayloads(seen[m.id], m.bytes),
                       "message " + std::to_string(m.id) + " is not made of its fragments");
      }
    }

    while (auto ack_bytes = receiver.NextPacket(now)) {
      FLS_FUZZ_CHECK(ack_bytes->size() <= config.packet_bytes, "an ACK larger than a packet");
      auto ack = DecodePacket(*ack_bytes);
      FLS_FUZZ_CHECK(ack.ok(), "an ACK that does not decode: " + ack.status().message());
      const auto* a = std::get_if<AckPacket>(&ack.value());
      FLS_FUZZ_CHECK(a != nullptr, "the receiver sent something other than an ACK");
      std::set<uint64_t> ids;
      for (const AckEntry& e : a->entries) {
        FLS_FUZZ_CHECK(heard.contains(e.message_id),
                       "an ACK for message " + std::to_string(e.message_id) + ", never heard");
        FLS_FUZZ_CHECK(ids.insert(e.message_id).second, "an ACK names a message twice");
      }
      if (!a->more) break;
    }
  }
  const ArqReceiverStats& stats = receiver.stats();
  FLS_FUZZ_CHECK(stats.packets_received == packets, "packets_received");
  FLS_FUZZ_CHECK(stats.packets_refused <= stats.packets_received, "packets_refused");
  FLS_FUZZ_CHECK(stats.polls_received <= stats.packets_received, "polls_received");
  return 0;
}
