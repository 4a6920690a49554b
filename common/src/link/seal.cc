#include "fls/common/link/seal.h"

#include <sodium.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <optional>

#include "fls/common/crc32c.h"
#include "fls/common/link/packet.h"

namespace fls::link {
namespace {

constexpr char kKdfContext[crypto_kdf_CONTEXTBYTES + 1] = "fls-link";
constexpr uint64_t kSubkeyVehicleToVessel = 1;
constexpr uint64_t kSubkeyVesselToVehicle = 2;
constexpr uint8_t kStateMagic[4] = {'F', 'L', 'S', 'S'};
constexpr size_t kNonceBytes = crypto_aead_chacha20poly1305_ietf_NPUBBYTES;
static_assert(kNonceBytes == 12);
static_assert(crypto_aead_chacha20poly1305_ietf_KEYBYTES == kKeyBytes);
static_assert(crypto_aead_chacha20poly1305_ietf_ABYTES == kMaxTagBytes);

void InitSodium() {
  // Idempotent and thread-safe; fails only without an entropy source, which nothing here
  // could work around.
  [[maybe_unused]] static const int kInit = sodium_init();
}

std::array<uint8_t, kNonceBytes> NonceOf(uint64_t counter) {
  std::array<uint8_t, kNonceBytes> n{};
  for (int i = 0; i < 8; ++i) n[4 + i] = static_cast<uint8_t>(counter >> (8 * i));
  return n;
}

void PutU64(uint8_t* p, uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
uint64_t GetU64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<uint64_t>(p[i]) << (8 * i);
  return v;
}

void PutVarint(std::vector<uint8_t>* out, uint64_t v) {
  while (v >= 0x80) {
    out->push_back(static_cast<uint8_t>(v | 0x80));
    v >>= 7;
  }
  out->push_back(static_cast<uint8_t>(v));
}

// The counter varint at bytes[1..]: its value and length, or nullopt if truncated, overlong,
// longer than kCounterBudgetBytes or out of range.
std::optional<std::pair<uint64_t, size_t>> GetCounter(std::span<const uint8_t> bytes) {
  uint64_t v = 0;
  for (size_t i = 0; i < kCounterBudgetBytes; ++i) {
    if (1 + i >= bytes.size()) return std::nullopt;
    const uint8_t b = bytes[1 + i];
    v |= static_cast<uint64_t>(b & 0x7F) << (7 * i);
    if ((b & 0x80) == 0) {
      if (i > 0 && b == 0) return std::nullopt;  // Overlong.
      if (v == 0 || v > kMaxCounter) return std::nullopt;
      return std::pair(v, i + 1);
    }
  }
  return std::nullopt;
}

void Pad16(crypto_onetimeauth_poly1305_state* st, size_t n) {
  static constexpr uint8_t kZeros[16] = {};
  if (n % 16 != 0) crypto_onetimeauth_poly1305_update(st, kZeros, 16 - n % 16);
}

}  // namespace

Result<LinkKey> ParseKey(std::span<const uint8_t> text) {
  size_t end = text.size();
  while (end > 0 && std::isspace(text[end - 1])) --end;
  if (end != 2 * kKeyBytes) {
    return Status::InvalidArgument("a key is 64 hex digits (got " + std::to_string(end) +
                                   " characters)");
  }
  LinkKey key{};
  for (size_t i = 0; i < end; ++i) {
    const int c = std::tolower(text[i]);
    int v = -1;
    if (c >= '0' && c <= '9') v = c - '0';
    if (c >= 'a' && c <= 'f') v = c - 'a' + 10;
    if (v < 0) {
      return Status::InvalidArgument("a key is 64 hex digits (character " + std::to_string(i + 1) +
                                     " is not one)");
    }
    key[i / 2] = static_cast<uint8_t>(key[i / 2] | (v << (i % 2 == 0 ? 4 : 0)));
  }
  if (Status s = CheckKeyStrength(key); !s.ok()) return s;
  return key;
}

Status CheckKeyStrength(const LinkKey& key) {
  std::array<bool, 256> seen{};
  size_t distinct = 0;
  for (uint8_t b : key) {
    if (!seen[b]) ++distinct;
    seen[b] = true;
  }
  if (distinct < kMinKeyDistinctBytes) {
    return Status::InvalidArgument(
        "the key is not a secret: its " + std::to_string(kKeyBytes) + " bytes take only " +
        std::to_string(distinct) +
        " distinct value(s) (all zeros, one byte repeated, or a short "
        "pattern), where a random key takes about 30; make a key with fls-key generate");
  }
  return Status::Ok();
}

std::string FormatKey(const LinkKey& key) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string s;
  for (uint8_t b : key) {
    s += kHex[b >> 4];
    s += kHex[b & 0xF];
  }
  return s + "\n";
}

LinkKey GenerateKey() {
  InitSodium();
  LinkKey key;
  randombytes_buf(key.data(), key.size());
  return key;
}

std::string KeyFingerprint(const LinkKey& key) {
  InitSodium();
  std::array<uint8_t, 8> h{};
  crypto_generichash(h.data(), h.size(), key.data(), key.size(), nullptr, 0);
  static constexpr char kHex[] = "0123456789abcdef";
  std::string s;
  for (uint8_t b : h) {
    s += kHex[b >> 4];
    s += kHex[b & 0xF];
  }
  return s;
}

const char* RoleName(Role role) { return role == Role::kVehicle ? "vehicle" : "vessel"; }

ReplayWindow::Verdict ReplayWindow::Check(uint64_t counter) const {
  if (counter > highest_) return Verdict::kFresh;
  const uint64_t back = highest_ - counter;
  if (back >= kReplayWindow) return Verdict::kTooOld;
  return seen_.test(back) ? Verdict::kReplayed : Verdict::kFresh;
}

void ReplayWindow::Accept(uint64_t counter) {
  if (counter > highest_) {
    const uint64_t shift = counter - highest_;
    seen_ = shift >= kReplayWindow ? std::bitset<kReplayWindow>() : seen_ << shift;
    highest_ = counter;
    seen_.set(0);
  } else {
    seen_.set(highest_ - counter);
  }
}

void ReplayWindow::Restore(uint64_t highest, const std::bitset<kReplayWindow>& seen) {
  highest_ = highest;
  seen_ = seen;
}

std::array<uint8_t, kSealStateBytes> EncodeSealState(uint64_t sequence, const SealState& state) {
  std::array<uint8_t, kSealStateBytes> out{};
  std::memcpy(out.data(), kStateMagic, 4);
  PutU64(&out[4], sequence);
  PutU64(&out[12], state.send_reserved);
  PutU64(&out[20], state.recv_highest);
  for (size_t i = 0; i < kReplayWindow; ++i) {
    if (state.recv_seen.test(i)) out[28 + i / 8] |= static_cast<uint8_t>(1u << (i % 8));
  }
  static_assert(28 + kReplayWindow / 8 + 4 == kSealStateBytes);
  const uint32_t crc = Crc32c(std::span(out.data(), kSealStateBytes - 4));
  for (int i = 0; i < 4; ++i) out[kSealStateBytes - 4 + i] = static_cast<uint8_t>(crc >> (8 * i));
  return out;
}

Result<SealStateRecord> DecodeSealState(std::span<const uint8_t> bytes) {
  if (bytes.size() != kSealStateBytes) {
    return Status::Corruption("seal state: " + std::to_string(bytes.size()) + " bytes, not " +
                              std::to_string(kSealStateBytes));
  }
  if (std::memcmp(bytes.data(), kStateMagic, 4) != 0) {
    return Status::Corruption("seal state: no FLSS magic");
  }
  uint32_t crc = 0;
  for (int i = 0; i < 4; ++i)
    crc |= static_cast<uint32_t>(bytes[kSealStateBytes - 4 + i]) << (8 * i);
  if (crc != Crc32c(bytes.first(kSealStateBytes - 4))) {
    return Status::Corruption("seal state: bad checksum");
  }
  SealStateRecord r;
  r.sequence = GetU64(&bytes[4]);
  r.state.send_reserved = GetU64(&bytes[12]);
  r.state.recv_highest = GetU64(&bytes[20]);
  for (size_t i = 0; i < kReplayWindow; ++i) {
    if (bytes[28 + i / 8] & (1u << (i % 8))) r.state.recv_seen.set(i);
  }
  if (r.state.send_reserved < 1 || r.state.send_reserved > kMaxCounter + kCounterReserveBlock ||
      r.state.recv_highest > kMaxCounter) {
    return Status::Corruption("seal state: counters out of range");
  }
  return r;
}

std::array<uint8_t, 16> AeadTag(std::span<const uint8_t, kKeyBytes> key,
                                std::span<const uint8_t, 12> nonce, std::span<const uint8_t> ad,
                                std::span<const uint8_t> ciphertext) {
  InitSodium();
  // RFC 8439 2.6: the one-time key is the first 32 bytes of ChaCha20's block 0.
  std::array<uint8_t, crypto_onetimeauth_poly1305_KEYBYTES> otk{};
  crypto_stream_chacha20_ietf(otk.data(), otk.size(), nonce.data(), key.data());
  crypto_onetimeauth_poly1305_state st;
  crypto_onetimeauth_poly1305_init(&st, otk.data());
  crypto_onetimeauth_poly1305_update(&st, ad.data(), ad.size());
  Pad16(&st, ad.size());
  crypto_onetimeauth_poly1305_update(&st, ciphertext.data(), ciphertext.size());
  Pad16(&st, ciphertext.size());
  uint8_t lengths[16];
  PutU64(&lengths[0], ad.size());
  PutU64(&lengths[8], ciphertext.size());
  crypto_onetimeauth_poly1305_update(&st, lengths, sizeof lengths);
  std::array<uint8_t, 16> tag{};
  crypto_onetimeauth_poly1305_final(&st, tag.data());
  sodium_memzero(otk.data(), otk.size());
  return tag;
}

Sealer::Sealer(Options options, SealState initial, Persist persist)
    : options_(options),
      state_(initial),
      next_counter_(initial.send_reserved),
      persist_(std::move(persist)) {
  window_.Restore(initial.recv_highest, initial.recv_seen);
}

Sealer::~Sealer() {
  sodium_memzero(send_key_.data(), send_key_.size());
  sodium_memzero(recv_key_.data(), recv_key_.size());
}

Result<std::unique_ptr<Sealer>> Sealer::Create(const LinkKey& psk, Options options,
                                               SealState initial, Persist persist) {
  InitSodium();
  if (options.tag_bytes < kMinTagBytes || options.tag_bytes > kMaxTagBytes) {
    return Status::InvalidArgument("tag_bytes " + std::to_string(options.tag_bytes) +
                                   " is outside " + std::to_string(kMinTagBytes) + ".." +
                                   std::to_string(kMaxTagBytes));
  }
  if (initial.send_reserved < 1 || initial.send_reserved > kMaxCounter) {
    return Status::InvalidArgument("the link's counters are used up (" +
                                   std::to_string(initial.send_reserved) +
                                   "): generate a new key and clear the state directory");
  }
  auto s = std::unique_ptr<Sealer>(new Sealer(options, initial, std::move(persist)));
  const bool vehicle = options.self == Role::kVehicle;
  crypto_kdf_derive_from_key(s->send_key_.data(), kKeyBytes,
                             vehicle ? kSubkeyVehicleToVessel : kSubkeyVesselToVehicle, kKdfContext,
                             psk.data());
  crypto_kdf_derive_from_key(s->recv_key_.data(), kKeyBytes,
                             vehicle ? kSubkeyVesselToVehicle : kSubkeyVehicleToVessel, kKdfContext,
                             psk.data());
  return s;
}

Result<std::vector<uint8_t>> Sealer::Seal(uint8_t byte0, std::span<const uint8_t> body) {
  if (next_counter_ > kMaxCounter) {
    return Status::Unavailable("the link's counters are used up: generate a new key");
  }
  if (next_counter_ >= state_.send_reserved) {
    SealState next = state_;
    next.send_reserved = next_counter_ + kCounterReserveBlock;
    if (persist_) {
      if (Status s = persist_(next); !s.ok()) {
        ++stats_.persist_errors;
        return Status::IoError("sealing: " + s.message());
      }
    }
    state_ = next;
  }
  const uint64_t counter = next_counter_++;
  std::vector<uint8_t> out;
  out.reserve(1 + kCounterBudgetBytes + body.size() + kMaxTagBytes);
  out.push_back(static_cast<uint8_t>((kSealedVersion << 6) | (byte0 & 0x3F)));
  PutVarint(&out, counter);
  const size_t ad_bytes = out.size();
  out.resize(ad_bytes + body.size());
  const std::array<uint8_t, kNonceBytes> nonce = NonceOf(counter);
  std::array<uint8_t, kMaxTagBytes> tag{};
  unsigned long long tag_len = 0;  // NOLINT(runtime/int): libsodium's type.
  crypto_aead_chacha20poly1305_ietf_encrypt_detached(out.data() + ad_bytes, tag.data(), &tag_len,
                                                     body.data(), body.size(), out.data(), ad_bytes,
                                                     nullptr, nonce.data(), send_key_.data());
  out.insert(out.end(), tag.begin(), tag.begin() + static_cast<std::ptrdiff_t>(options_.tag_bytes));
  ++stats_.sealed;
  return out;
}

Result<std::vector<uint8_t>> Sealer::SealPacket(std::span<const uint8_t> plain_packet) {
  if (plain_packet.size() < 1 + kPacketCrcBytes || (plain_packet[0] >> 6) != kPacketVersion ||
      ((plain_packet[0] >> 4) & 0x3) == kSealedMessageKind) {
    return Status::InvalidArgument("sealing: not a plain modem packet");
  }
  return Seal(plain_packet[0], plain_packet.subspan(1, plain_packet.size() - 1 - kPacketCrcBytes));
}

Result<std::vector<uint8_t>> Sealer::SealMessage(std::span<const uint8_t> message) {
  return Seal(static_cast<uint8_t>(kSealedMessageKind << 4), message);
}

Result<std::vector<uint8_t>> Sealer::Open(std::span<const uint8_t> sealed, bool message) {
  const char* what = message ? "sealed message" : "sealed packet";
  if (sealed.empty()) {
    ++stats_.refused_malformed;
    return Status::Corruption(std::string(what) + ": empty");
  }
  if ((sealed[0] >> 6) != kSealedVersion) {
    ++stats_.refused_plain;
    return Status::Corruption(std::string(what) +
                              ": not sealed (a plaintext packet on an authenticated link)");
  }
  if ((((sealed[0] >> 4) & 0x3) == kSealedMessageKind) != message) {
    ++stats_.refused_malformed;
    return Status::Corruption(std::string(what) + ": the wrong kind in byte 0");
  }
  const auto counter = GetCounter(sealed);
  if (!counter || sealed.size() < 1 + counter->second + options_.tag_bytes) {
    ++stats_.refused_malformed;
    return Status::Corruption(std::string(what) + ": too short or a bad counter");
  }
  const size_t ad_bytes = 1 + counter->second;
  const std::span<const uint8_t> ad = sealed.first(ad_bytes);
  const std::span<const uint8_t> ct =
      sealed.subspan(ad_bytes, sealed.size() - ad_bytes - options_.tag_bytes);
  const std::span<const uint8_t> tag = sealed.last(options_.tag_bytes);
  const std::array<uint8_t, kNonceBytes> nonce = NonceOf(counter->first);
  // Verify first, so that neither the window nor the plaintext sees a forgery.
  const std::array<uint8_t, 16> expected = AeadTag(recv_key_, nonce, ad, ct);
  if (sodium_memcmp(expected.data(), tag.data(), options_.tag_bytes) != 0) {
    ++stats_.refused_forged;
    return Status::Corruption(std::string(what) +
                              ": authentication failed (forged, corrupted, or another key)");
  }
  const ReplayWindow::Verdict v = window_.Check(counter->first);
  if (v != ReplayWindow::Verdict::kFresh) {
    ++stats_.refused_replayed;
    return Status::Corruption(
        std::string(what) + ": counter " + std::to_string(counter->first) +
        (v == ReplayWindow::Verdict::kReplayed ? " was seen before" : " is below the window") +
        " (a replay; highest " + std::to_string(window_.highest()) + ")");
  }
  ReplayWindow next = window_;
  next.Accept(counter->first);
  if (persist_) {
    SealState s = state_;
    s.recv_highest = next.highest();
    s.recv_seen = next.seen();
    if (Status st = persist_(s); !st.ok()) {
      ++stats_.persist_errors;
      return Status::IoError(std::string(what) + ": " + st.message());
    }
  }
  window_ = next;
  state_.recv_highest = window_.highest();
  state_.recv_seen = window_.seen();
  std::vector<uint8_t> plain;
  plain.reserve(1 + ct.size() + kPacketCrcBytes);
  if (!message) plain.push_back(static_cast<uint8_t>((kPacketVersion << 6) | (sealed[0] & 0x3F)));
  const size_t at = plain.size();
  plain.resize(at + ct.size());
  crypto_stream_chacha20_ietf_xor_ic(plain.data() + at, ct.data(), ct.size(), nonce.data(), 1,
                                     recv_key_.data());
  if (!message) {
    const uint32_t crc = Crc32c(plain);
    for (int i = 0; i < 4; ++i) plain.push_back(static_cast<uint8_t>(crc >> (8 * i)));
  }
  ++stats_.opened;
  return plain;
}

Result<std::vector<uint8_t>> Sealer::OpenPacket(std::span<const uint8_t> sealed) {
  return Open(sealed, false);
}

Result<std::vector<uint8_t>> Sealer::OpenMessage(std::span<const uint8_t> sealed) {
  return Open(sealed, true);
}

}  // namespace fls::link
