// Authenticated encryption of the link (issue 8, item 1): every modem packet, and every whole
// message on a frame channel, is sealed with ChaCha20-Poly1305 (IETF, RFC 8439; libsodium)
// under a key derived from the vehicle's pre-shared key, one for each direction. Pure logic
// over bytes: what must survive a restart (SealState) is handed to a Persist callback before
// a sealed packet is used or an opened one is acted upon.
//
// Sealed layout (varints are unsigned LEB128, minimal length):
//   byte 0       readable, authenticated: bits 7-6 kSealedVersion (2); bits 5-0 as the plain
//                packet's byte 0 (kind, rank, poll/more flag; packet.h), so the modem still
//                reads a packet's kind and class; kind 3 is a whole message (frame mode).
//   varint       the sender's counter, 1 .. 2^21 - 1 (at most 3 bytes): the nonce, and the
//                replay window's key. Readable, authenticated. Two million packets a direction
//                per key (4 GB of 2,048-byte packets; 77 days of an 80 bps modem sending
//                without a pause): a key is for a mission, and then the counters ask for a
//                new one. One byte less than 2^28 would take, which is what lets an 8-byte tag
//                fit the 32-byte packets of an 80 bps FSK modem.
//   ciphertext   the plain packet after byte 0 and without its CRC (or the whole message).
//   tag          the first tag_bytes (8..16, default 16) of the Poly1305 tag over byte 0 and
//                the counter (associated data) and the ciphertext.
// A sealed packet replaces the plain one's 4-byte CRC-32C with the tag (which detects every
// corruption the CRC would, and forgery), so it is tag_bytes + counter bytes - 4 longer:
// 13 to 15 bytes with the full tag, 0.7 % of a 2,048-byte packet.
//
// Keys: crypto_kdf (BLAKE2b) derives the key of each direction from the 32-byte pre-shared key
// (subkey 1: vehicle to vessel, 2: vessel to vehicle), so a packet reflected back to its
// sender does not authenticate. Nonce: 4 zero bytes, then the counter (8 bytes,
// little-endian). A counter is never used twice under a key: the sender reserves counters in
// blocks of kCounterReserveBlock and persists the reservation before using one; a restart
// continues above the last reservation.
//
// Replay: the receiver accepts a counter above the highest it has accepted, or within
// kReplayWindow below it and not yet seen; the window is persisted before the packet is acted
// upon, so a replay is refused across restarts too. A tag is checked before the window is
// touched, so a forgery cannot move it.
#pragma once

#include <array>
#include <bitset>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "fls/common/status.h"

namespace fls::link {

inline constexpr size_t kKeyBytes = 32;
inline constexpr uint8_t kSealedVersion = 2;
inline constexpr uint8_t kSealedMessageKind = 3;  // Byte 0's kind bits for a whole message.
inline constexpr size_t kMinTagBytes = 8;
inline constexpr size_t kMaxTagBytes = 16;
inline constexpr size_t kCounterBudgetBytes = 3;  // Varint bytes of the largest counter.
inline constexpr uint64_t kMaxCounter = (uint64_t{1} << 21) - 1;
inline constexpr uint64_t kCounterReserveBlock = 1024;
inline constexpr size_t kReplayWindow = 256;
inline constexpr size_t kSealStateBytes = 64;  // One encoded SealState record.

using LinkKey = std::array<uint8_t, kKeyBytes>;

// A key file's text: 64 hex digits, then optional whitespace. InvalidArgument otherwise
// (the message says what was found, never the key), and for a weak key (CheckKeyStrength).
Result<LinkKey> ParseKey(std::span<const uint8_t> text);
// Fewer distinct byte values than this in a key is no random key (32 random bytes take fewer
// than 8 values with probability below 1e-35): all zeros, a repeated byte, a short pattern.
inline constexpr size_t kMinKeyDistinctBytes = 8;
// InvalidArgument, saying how many distinct values it has (not the key), for a weak key.
Status CheckKeyStrength(const LinkKey& key);
std::string FormatKey(const LinkKey& key);  // 64 lower-case hex digits and a newline.
LinkKey GenerateKey();                      // From the OS's random source (libsodium).
// A short public name of a key (16 hex digits of its BLAKE2b hash), for logs and statistics.
std::string KeyFingerprint(const LinkKey& key);

// Which end seals: each direction has its own key.
enum class Role { kVehicle, kVessel };
const char* RoleName(Role role);

// The receiver's window over one sender's counters.
class ReplayWindow {
 public:
  enum class Verdict { kFresh, kReplayed, kTooOld };
  Verdict Check(uint64_t counter) const;
  void Accept(uint64_t counter);  // Check must have said kFresh.
  uint64_t highest() const { return highest_; }
  // Bit i: counter highest - i was accepted.
  const std::bitset<kReplayWindow>& seen() const { return seen_; }
  void Restore(uint64_t highest, const std::bitset<kReplayWindow>& seen);

 private:
  uint64_t highest_ = 0;  // 0: nothing accepted yet (counters start at 1).
  std::bitset<kReplayWindow> seen_;
};

// What must survive a restart.
struct SealState {
  uint64_t send_reserved = 1;  // Counters below this may have been used; the next is here.
  uint64_t recv_highest = 0;
  std::bitset<kReplayWindow> recv_seen;
};

// One record of a SealState with its sequence number: magic "FLSS", sequence, the state, and
// a CRC-32C, in kSealStateBytes. Decode returns Corruption for anything else.
std::array<uint8_t, kSealStateBytes> EncodeSealState(uint64_t sequence, const SealState& state);
struct SealStateRecord {
  uint64_t sequence = 0;
  SealState state;
};
Result<SealStateRecord> DecodeSealState(std::span<const uint8_t> bytes);

struct SealStats {
  uint64_t sealed = 0;             // Packets and messages sealed.
  uint64_t opened = 0;             // Authenticated and accepted.
  uint64_t refused_forged = 0;     // The tag did not verify: forged, corrupted, or another key.
  uint64_t refused_replayed = 0;   // An authentic counter seen before, or below the window.
  uint64_t refused_plain = 0;      // Not sealed at all (a plaintext packet on a secured link).
  uint64_t refused_malformed = 0;  // Too short, a bad counter, or the wrong kind.
  uint64_t persist_errors = 0;     // The state could not be made durable (nothing was used).
};

// The Poly1305 tag of ChaCha20-Poly1305 (RFC 8439, section 2.8) over `ad` and `ciphertext`,
// whole (16 bytes). Exposed for its test against the RFC's vector.
std::array<uint8_t, 16> AeadTag(std::span<const uint8_t, kKeyBytes> key,
                                std::span<const uint8_t, 12> nonce, std::span<const uint8_t> ad,
                                std::span<const uint8_t> ciphertext);

class Sealer {
 public:
  // Makes `state` durable (called before a new counter block is used and before an opened
  // packet is acted upon). A failure refuses that packet; nothing is used unpersisted.
  using Persist = std::function<Status(const SealState& state)>;
  struct Options {
    Role self = Role::kVehicle;
    size_t tag_bytes = kMaxTagBytes;  // kMinTagBytes..kMaxTagBytes; both ends the same.
  };
  // InvalidArgument for a tag length out of range or a state with no counters left.
  static Result<std::unique_ptr<Sealer>> Create(const LinkKey& psk, Options options,
                                                SealState initial, Persist persist);
  ~Sealer();
  Sealer(const Sealer&) = delete;
  Sealer& operator=(const Sealer&) = delete;

  // How many bytes a sealed packet may have more than its plain packet.
  size_t overhead_bytes() const { return tag_bytes() + kCounterBudgetBytes - 4; }
  size_t tag_bytes() const { return options_.tag_bytes; }

  // A plain modem packet (packet.h, with its CRC) to its sealed bytes. IoError if the counter
  // reservation could not be persisted, Unavailable when the counters are exhausted (re-key),
  // InvalidArgument for a packet that is not a plain packet.
  Result<std::vector<uint8_t>> SealPacket(std::span<const uint8_t> plain_packet);
  // A sealed packet to the plain packet (a fresh CRC appended, for DecodePacket). Corruption
  // naming the reason (forged, replayed, plaintext, malformed), counted in stats(); IoError if
  // the window could not be persisted (the packet is refused; the far end sends it again).
  Result<std::vector<uint8_t>> OpenPacket(std::span<const uint8_t> sealed);
  // The same for a whole message (frame mode).
  Result<std::vector<uint8_t>> SealMessage(std::span<const uint8_t> message);
  Result<std::vector<uint8_t>> OpenMessage(std::span<const uint8_t> sealed);

  const SealStats& stats() const { return stats_; }
  const SealState& state() const { return state_; }

 private:
  Sealer(Options options, SealState initial, Persist persist);
  Result<std::vector<uint8_t>> Seal(uint8_t byte0, std::span<const uint8_t> body);
  // Opens a sealed packet or message whose byte 0 kind must (packet) or must not (message)
  // be kSealedMessageKind; returns byte 0's low bits and the plaintext.
  Result<std::vector<uint8_t>> Open(std::span<const uint8_t> sealed, bool message);

  Options options_;
  std::array<uint8_t, kKeyBytes> send_key_{};
  std::array<uint8_t, kKeyBytes> recv_key_{};
  SealState state_;
  uint64_t next_counter_;
  ReplayWindow window_;
  Persist persist_;
  SealStats stats_;
};

}  // namespace fls::link
