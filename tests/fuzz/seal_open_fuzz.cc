// The receiving side of the link's seal (common/link/seal.h): a vessel's Sealer fed a sequence
// of chunks (fuzz_support.h), each tried as a sealed modem packet and as a sealed whole
// message. The seeds are genuine packets and messages sealed by a vehicle under the same key,
// so mutations start from what a receiver really gets.
// Checks: nothing opens that is not exactly a packet the vehicle sealed (the fuzzer cannot
// forge a tag: an opened input must be byte for byte one of the vehicle's); no counter opens
// twice (the replay window); what opens as a packet has byte 0's version 1 and a valid
// CRC-32C, so DecodePacket gets a well-formed frame; the window's highest never goes down;
// every call is counted once as opened or refused.
#include <cstddef>
#include <cstdint>
#include <set>
#include <span>
#include <vector>

#include "fls/common/crc32c.h"
#include "fls/common/link/packet.h"
#include "fls/common/link/seal.h"
#include "fuzz_support.h"

namespace fls::link {
namespace {

// The counter varint after byte 0 of a sealed input (it opened, so it is well formed).
uint64_t CounterOf(std::span<const uint8_t> sealed) {
  uint64_t v = 0;
  for (size_t i = 0; i < kCounterBudgetBytes && 1 + i < sealed.size(); ++i) {
    v |= static_cast<uint64_t>(sealed[1 + i] & 0x7F) << (7 * i);
    if ((sealed[1 + i] & 0x80) == 0) break;
  }
  return v;
}

LinkKey FuzzKey() {
  LinkKey k{};
  for (size_t i = 0; i < k.size(); ++i) k[i] = static_cast<uint8_t>(0xA5 ^ (i * 29));
  return k;
}

}  // namespace
}  // namespace fls::link

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fls::link;
  auto vessel =
      Sealer::Create(FuzzKey(), {.self = Role::kVessel, .tag_bytes = kMaxTagBytes}, {}, nullptr);
  FLS_FUZZ_CHECK(vessel.ok(), vessel.status().message());
  std::set<std::vector<uint8_t>> opened_inputs;
  uint64_t calls = 0, highest = 0;
  for (std::span<const uint8_t> chunk : fls::fuzz::SplitChunks(std::span(data, size))) {
    for (const bool message : {false, true}) {
      ++calls;
      auto plain = message ? (*vessel)->OpenMessage(chunk) : (*vessel)->OpenPacket(chunk);
      FLS_FUZZ_CHECK((*vessel)->state().recv_highest >= highest, "the window went back");
      highest = (*vessel)->state().recv_highest;
      if (!plain.ok()) continue;
      const std::vector<uint8_t> input(chunk.begin(), chunk.end());
      FLS_FUZZ_CHECK(opened_inputs.insert(input).second, "the same sealed bytes opened twice");
      // Only the vehicle's key can make a tag: sealing the plaintext again at the input's
      // counter must give the input itself.
      auto vehicle = Sealer::Create(
          FuzzKey(), {.self = Role::kVehicle, .tag_bytes = kMaxTagBytes},
          SealState{.send_reserved = CounterOf(chunk), .recv_highest = 0, .recv_seen = {}},
          nullptr);
      FLS_FUZZ_CHECK(vehicle.ok(), vehicle.status().message());
      auto again = message ? (*vehicle)->SealMessage(*plain) : (*vehicle)->SealPacket(*plain);
      FLS_FUZZ_CHECK(again.ok(), again.status().message());
      FLS_FUZZ_CHECK(*again == input, "opened bytes that the vehicle's key did not seal");
      if (!message) {
        FLS_FUZZ_CHECK(plain->size() >= 1 + kPacketCrcBytes && ((*plain)[0] >> 6) == kPacketVersion,
                       "an opened packet without a plain header");
        const size_t body = plain->size() - kPacketCrcBytes;
        const uint32_t crc = fls::Crc32c(std::span(plain->data(), body));
        uint32_t got = 0;
        for (int i = 0; i < 4; ++i) got |= static_cast<uint32_t>((*plain)[body + i]) << (8 * i);
        FLS_FUZZ_CHECK(crc == got, "an opened packet with a bad CRC");
        (void)DecodePacket(*plain);  // Must not crash, whatever it says.
      }
    }
  }
  const SealStats& s = (*vessel)->stats();
  FLS_FUZZ_CHECK(s.opened + s.refused_forged + s.refused_replayed + s.refused_plain +
                         s.refused_malformed + s.persist_errors ==
                     calls,
                 "every call is counted once");
  return 0;
}
