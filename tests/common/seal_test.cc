// The link's authenticated encryption (issue 8, item 1; seal.h): ChaCha20-Poly1305 against the
// RFC 8439 vector, sealing and opening modem packets, forgeries, replays across restarts, the
// state file, and key files that others could read.
#include "fls/common/link/seal.h"

#include <gtest/gtest.h>
#include <sodium.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "fls/common/link/key_store.h"
#include "fls/common/link/packet.h"
#include "fls/testing/test_support.h"

namespace fls::link {
namespace {

std::vector<uint8_t> Hex(const std::string& hex) {
  std::vector<uint8_t> out;
  for (size_t i = 0; i + 1 < hex.size(); i += 2) {
    out.push_back(static_cast<uint8_t>(std::stoi(hex.substr(i, 2), nullptr, 16)));
  }
  return out;
}

LinkKey TestKey(uint8_t seed) {
  LinkKey k{};
  for (size_t i = 0; i < k.size(); ++i) k[i] = static_cast<uint8_t>(seed * 31 + i);
  return k;
}

std::unique_ptr<Sealer> Make(const LinkKey& key, Role role, size_t tag_bytes = kMaxTagBytes,
                             SealState initial = {}, Sealer::Persist persist = nullptr) {
  auto s = Sealer::Create(key, {.self = role, .tag_bytes = tag_bytes}, initial, std::move(persist));
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return std::move(s).value();
}

std::vector<uint8_t> SamplePacket(uint64_t id, size_t payload_bytes, uint8_t rank = 3) {
  std::mt19937 rng(static_cast<uint32_t>(id));
  std::vector<uint8_t> payload(payload_bytes);
  for (auto& b : payload) b = static_cast<uint8_t>(rng());
  return EncodePacket(DataPacket{.message_id = id,
                                 .fragment_index = 2,
                                 .fragment_count = 5,
                                 .poll_id = 7,
                                 .payload = payload,
                                 .rank = rank});
}

// RFC 8439, section 2.8.2: the AEAD test vector.
TEST(Seal, ChaCha20Poly1305MatchesTheRfc8439Vector) {
  const std::vector<uint8_t> key =
      Hex("808182838485868788898a8b8c8d8e8f909192939495969798999a9b9c9d9e9f");
  const std::vector<uint8_t> nonce = Hex("070000004041424344454647");
  const std::vector<uint8_t> ad = Hex("50515253c0c1c2c3c4c5c6c7");
  const std::string text =
      "Ladies and Gentlemen of the class of '99: If I could offer you only one tip for the "
      "future, sunscreen would be it.";
  const std::vector<uint8_t> want_ct = Hex(
      "d31a8d34648e60db7b86afbc53ef7ec2a4aded51296e08fea9e2b5a736ee62d63dbea45e8ca9671282fafb69da"
      "92728b1a71de0a9e060b2905d6a5b67ecd3b3692ddbd7f2d778b8c9803aee328091b58fab324e4fad675945585"
      "808b4831d7bc3ff4def08e4b7a9de576d26586cec64b6116");
  const std::vector<uint8_t> want_tag = Hex("1ae10b594f09e26a7e902ecbd0600691");
  ASSERT_EQ(sodium_init() >= 0, true);
  std::vector<uint8_t> ct(text.size());
  std::array<uint8_t, 16> tag{};
  unsigned long long tag_len = 0;  // NOLINT(runtime/int)
  crypto_aead_chacha20poly1305_ietf_encrypt_detached(
      ct.data(), tag.data(), &tag_len, reinterpret_cast<const uint8_t*>(text.data()), text.size(),
      ad.data(), ad.size(), nullptr, nonce.data(), key.data());
  EXPECT_EQ(ct, want_ct);
  EXPECT_EQ(std::vector<uint8_t>(tag.begin(), tag.end()), want_tag);
  // Our own tag (the one Open checks, which allows a truncated tag) is the same.
  const auto ours = AeadTag(std::span<const uint8_t, 32>(key.data(), 32),
                            std::span<const uint8_t, 12>(nonce.data(), 12), ad, want_ct);
  EXPECT_EQ(std::vector<uint8_t>(ours.begin(), ours.end()), want_tag);
}

TEST(Seal, APacketOpensAtTheOtherEndToTheSamePlainPacketWithItsHeaderReadable) {
  auto vehicle = Make(TestKey(1), Role::kVehicle);
  auto vessel = Make(TestKey(1), Role::kVessel);
  for (size_t n : {0u, 1u, 100u, 2000u}) {
    const std::vector<uint8_t> plain = SamplePacket(1000 + n, n);
    auto sealed = vehicle->SealPacket(plain);
    ASSERT_TRUE(sealed.ok()) << sealed.status().ToString();
    // The encrypted bytes do not contain the payload in the clear.
    if (n >= 100) {
      EXPECT_EQ(std::search(sealed->begin(), sealed->end(), plain.end() - 4 - 32, plain.end() - 4),
                sealed->end());
    }
    EXPECT_LE(sealed->size(), plain.size() + vehicle->overhead_bytes());
    // Byte 0 still says what the modem needs: kind and rank.
    auto peek = PeekPacketHeader(*sealed);
    ASSERT_TRUE(peek.has_value());
    EXPECT_TRUE(peek->sealed);
    EXPECT_EQ(peek->kind, PacketHeader::Kind::kData);
    EXPECT_EQ(peek->rank, 3);
    auto opened = vessel->OpenPacket(*sealed);
    ASSERT_TRUE(opened.ok()) << opened.status().ToString();
    EXPECT_EQ(*opened, plain);
    EXPECT_TRUE(DecodePacket(*opened).ok());
  }
  // The full tag costs 16 bytes and the counter 1 to 3, less the CRC's 4.
  EXPECT_EQ(vehicle->overhead_bytes(), 15u);
  EXPECT_EQ(vessel->stats().opened, 4u);
}

TEST(Seal, EverySingleBitFlipIsRefusedAndLeavesTheWindowAsItWas) {
  auto vehicle = Make(TestKey(2), Role::kVehicle);
  auto vessel = Make(TestKey(2), Role::kVessel);
  const std::vector<uint8_t> plain = SamplePacket(77, 60);
  auto sealed = vehicle->SealPacket(plain);
  ASSERT_TRUE(sealed.ok());
  for (size_t bit = 0; bit < sealed->size() * 8; ++bit) {
    std::vector<uint8_t> bad = *sealed;
    bad[bit / 8] ^= static_cast<uint8_t>(1u << (bit % 8));
    EXPECT_FALSE(vessel->OpenPacket(bad).ok()) << "bit " << bit;
  }
  EXPECT_EQ(vessel->stats().opened, 0u);
  EXPECT_GT(vessel->stats().refused_forged, 0u);
  // None of the forgeries moved the window: the genuine packet still opens.
  auto opened = vessel->OpenPacket(*sealed);
  ASSERT_TRUE(opened.ok()) << opened.status().ToString();
  EXPECT_EQ(*opened, plain);
}

TEST(Seal, AReplayIsRefusedAndOutOfOrderPacketsWithinTheWindowAreNot) {
  auto vehicle = Make(TestKey(3), Role::kVehicle);
  auto vessel = Make(TestKey(3), Role::kVessel);
  std::vector<std::vector<uint8_t>> sealed;
  for (uint64_t i = 0; i < kReplayWindow + 20; ++i) {
    sealed.push_back(vehicle->SealPacket(SamplePacket(i, 10)).value());
  }
  // Delivered out of order: the last first, then 200 back, then the rest but one.
  ASSERT_TRUE(vessel->OpenPacket(sealed.back()).ok());
  ASSERT_TRUE(vessel->OpenPacket(sealed[sealed.size() - 200]).ok());
  EXPECT_FALSE(vessel->OpenPacket(sealed.back()).ok());
  EXPECT_FALSE(vessel->OpenPacket(sealed[sealed.size() - 200]).ok());
  EXPECT_EQ(vessel->stats().refused_replayed, 2u);
  // More than the window below the highest: refused even though never seen.
  auto old = vessel->OpenPacket(sealed[0]);
  ASSERT_FALSE(old.ok());
  EXPECT_NE(old.status().message().find("below the window"), std::string::npos);
  for (size_t i = sealed.size() - kReplayWindow + 1; i + 1 < sealed.size(); ++i) {
    if (i == sealed.size() - 200) continue;
    EXPECT_TRUE(vessel->OpenPacket(sealed[i]).ok()) << i;
  }
  EXPECT_EQ(vessel->stats().refused_replayed, 3u);
}

TEST(Seal, APacketFromTheWrongDirectionOrKeyOrInPlaintextIsRefused) {
  auto vehicle = Make(TestKey(4), Role::kVehicle);
  const std::vector<uint8_t> plain = SamplePacket(5, 40);
  const std::vector<uint8_t> sealed = vehicle->SealPacket(plain).value();
  // Reflected back to a vehicle: the other direction's key.
  auto other_vehicle = Make(TestKey(4), Role::kVehicle);
  EXPECT_FALSE(other_vehicle->OpenPacket(sealed).ok());
  EXPECT_EQ(other_vehicle->stats().refused_forged, 1u);
  // Another vehicle's key.
  auto stranger = Make(TestKey(5), Role::kVessel);
  EXPECT_FALSE(stranger->OpenPacket(sealed).ok());
  // A well-formed plaintext packet, checksum and all.
  auto vessel = Make(TestKey(4), Role::kVessel);
  auto refused = vessel->OpenPacket(plain);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("not sealed"), std::string::npos);
  EXPECT_EQ(vessel->stats().refused_plain, 1u);
  // A packet sealed as a whole message does not open as a packet, nor the other way round.
  const std::vector<uint8_t> message = vehicle->SealMessage(plain).value();
  EXPECT_FALSE(vessel->OpenPacket(message).ok());
  EXPECT_FALSE(vessel->OpenMessage(sealed).ok());
  EXPECT_EQ(vessel->OpenMessage(message).value(), plain);
}

TEST(Seal, AnEightByteTagSavesEightBytesAndStillRefusesForgeries) {
  auto vehicle = Make(TestKey(6), Role::kVehicle, 8);
  auto vessel = Make(TestKey(6), Role::kVessel, 8);
  auto full = Make(TestKey(6), Role::kVehicle, 16);
  const std::vector<uint8_t> plain = SamplePacket(9, 20);
  const std::vector<uint8_t> short_tag = vehicle->SealPacket(plain).value();
  EXPECT_EQ(short_tag.size() + 8, full->SealPacket(plain).value().size());
  EXPECT_EQ(vehicle->overhead_bytes(), 7u);
  for (size_t byte = 0; byte < short_tag.size(); ++byte) {
    std::vector<uint8_t> bad = short_tag;
    bad[byte] ^= 0x40;
    EXPECT_FALSE(vessel->OpenPacket(bad).ok()) << byte;
  }
  EXPECT_EQ(vessel->OpenPacket(short_tag).value(), plain);
  // Ends that disagree on the tag length open nothing.
  auto mismatched = Make(TestKey(6), Role::kVessel, 16);
  EXPECT_FALSE(mismatched->OpenPacket(short_tag).ok());
  EXPECT_FALSE(
      Sealer::Create(TestKey(6), {.self = Role::kVessel, .tag_bytes = 4}, {}, nullptr).ok());
}

TEST(Seal, CountersAndTheWindowSurviveARestartThroughTheStateFile) {
  const std::string dir = test::TempDir("seal_restart");
  const std::string vehicle_path = dir + "/vehicle.state";
  const std::string vessel_path = dir + "/vessel.state";
  auto open_end = [](const std::string& path, Role role, std::unique_ptr<SealStateFile>* file) {
    *file = SealStateFile::Open(path, true).value();
    SealStateFile* f = file->get();
    return Make(TestKey(7), role, kMaxTagBytes, f->initial(),
                [f](const SealState& s) { return f->Write(s); });
  };
  std::unique_ptr<SealStateFile> vf, sf;
  auto vehicle = open_end(vehicle_path, Role::kVehicle, &vf);
  auto vessel = open_end(vessel_path, Role::kVessel, &sf);
  std::vector<std::vector<uint8_t>> before;
  for (uint64_t i = 0; i < 10; ++i)
    before.push_back(vehicle->SealPacket(SamplePacket(i, 8)).value());
  for (const auto& p : before) ASSERT_TRUE(vessel->OpenPacket(p).ok());
  const uint64_t last_counter = vehicle->state().send_reserved;  // Reserved, not all used.

  // Both ends restart (a crash: whatever was written is what is left).
  vehicle.reset();
  vessel.reset();
  vehicle = open_end(vehicle_path, Role::kVehicle, &vf);
  vessel = open_end(vessel_path, Role::kVessel, &sf);
  // The receiver refuses every packet from before its restart.
  for (const auto& p : before) EXPECT_FALSE(vessel->OpenPacket(p).ok());
  EXPECT_EQ(vessel->stats().refused_replayed, before.size());
  // The sender's counters continue above its reservation: no nonce is used twice, and what it
  // seals now is accepted.
  const std::vector<uint8_t> after = vehicle->SealPacket(SamplePacket(99, 8)).value();
  EXPECT_GE(vehicle->state().send_reserved, last_counter + kCounterReserveBlock);
  EXPECT_TRUE(vessel->OpenPacket(after).ok());
  for (const auto& p : before)
    EXPECT_NE(std::vector(p.begin() + 1, p.begin() + 3),
              std::vector(after.begin() + 1, after.begin() + 3));
}

TEST(Seal, NothingIsUsedOrActedOnThatCouldNotBePersisted) {
  bool fail = true;
  auto persist = [&fail](const SealState&) {
    return fail ? Status::IoError("disk full") : Status::Ok();
  };
  auto vehicle = Make(TestKey(8), Role::kVehicle, kMaxTagBytes, {}, persist);
  auto sealed = vehicle->SealPacket(SamplePacket(1, 8));
  ASSERT_FALSE(sealed.ok());
  EXPECT_EQ(sealed.status().code(), Status::Code::kIoError);
  EXPECT_NE(sealed.status().message().find("disk full"), std::string::npos);
  fail = false;
  const std::vector<uint8_t> good = vehicle->SealPacket(SamplePacket(1, 8)).value();

  fail = true;
  auto vessel = Make(TestKey(8), Role::kVessel, kMaxTagBytes, {}, persist);
  EXPECT_EQ(vessel->OpenPacket(good).status().code(), Status::Code::kIoError);
  EXPECT_EQ(vessel->stats().persist_errors, 1u);
  fail = false;  // The far end sends it again: it is not taken for a replay.
  EXPECT_TRUE(vessel->OpenPacket(good).ok());
}

TEST(SealStateFile, ATornSlotFallsBackToTheOtherAndNoValidSlotRefusesToStart) {
  const std::string dir = test::TempDir("seal_state_file");
  const std::string path = dir + "/seal.state";
  {
    auto f = SealStateFile::Open(path, true).value();
    EXPECT_EQ(f->initial().send_reserved, 1u);
    ASSERT_TRUE(
        f->Write(SealState{.send_reserved = 1025, .recv_highest = 5, .recv_seen = {}}).ok());
    ASSERT_TRUE(
        f->Write(SealState{.send_reserved = 2049, .recv_highest = 9, .recv_seen = {}}).ok());
  }
  EXPECT_EQ(SealStateFile::Open(path, true).value()->initial().send_reserved, 2049u);
  // Tear the newer slot (sequence 2 is in slot 0): the older one is used.
  {
    std::fstream io(path, std::ios::in | std::ios::out | std::ios::binary);
    io.seekp(10);
    io.put('\x7f');
  }
  auto f = SealStateFile::Open(path, true).value();
  EXPECT_EQ(f->initial().send_reserved, 1025u);
  EXPECT_EQ(f->initial().recv_highest, 5u);
  f.reset();
  {
    std::fstream io(path, std::ios::in | std::ios::out | std::ios::binary);
    io.seekp(64 + 10);
    io.put('\x7f');
  }
  auto refused = SealStateFile::Open(path, true);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), Status::Code::kCorruption);
  EXPECT_NE(refused.status().message().find(path), std::string::npos);
  EXPECT_NE(refused.status().message().find("new key"), std::string::npos);
}

TEST(KeyFile, AKeyOthersCouldReadIsRefusedNamingTheFileAndTheFix) {
  const std::string dir = test::TempDir("key_file");
  const std::string path = dir + "/vehicle.key";
  auto created = CreateKeyFile(path);
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  struct stat st {};
  ASSERT_EQ(::stat(path.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  EXPECT_EQ(ReadKeyFile(path).value(), *created);
  EXPECT_FALSE(CreateKeyFile(path).ok());  // Never over an existing key.
  EXPECT_EQ(ReadKeyFile(path).value(), *created);

  ASSERT_EQ(::chmod(path.c_str(), 0640), 0);
  auto refused = ReadKeyFile(path);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find(path), std::string::npos);
  EXPECT_NE(refused.status().message().find("0640"), std::string::npos);
  EXPECT_NE(refused.status().message().find("chmod 600"), std::string::npos);
  ASSERT_EQ(::chmod(path.c_str(), 0604), 0);
  EXPECT_FALSE(ReadKeyFile(path).ok());
  ASSERT_EQ(::chmod(path.c_str(), 0400), 0);
  EXPECT_TRUE(ReadKeyFile(path).ok());

  EXPECT_EQ(ReadKeyFile(dir + "/missing.key").status().code(), Status::Code::kNotFound);
  const std::string link = dir + "/link.key";
  ASSERT_EQ(::symlink(path.c_str(), link.c_str()), 0);
  EXPECT_FALSE(ReadKeyFile(link).ok());
  const std::string bad = dir + "/bad.key";
  { std::ofstream(bad) << "not a key\n"; }
  ASSERT_EQ(::chmod(bad.c_str(), 0600), 0);
  auto not_key = ReadKeyFile(bad);
  ASSERT_FALSE(not_key.ok());
  EXPECT_NE(not_key.status().message().find("64 hex digits"), std::string::npos);
  EXPECT_EQ(not_key.status().message().find("not a key"), std::string::npos);  // Not echoed.
}

TEST(KeyFile, RefusesAllZeroRepeatedAndShortPatternKeysWithoutEchoingThem) {
  auto parse = [](const std::string& text) {
    return ParseKey(std::span(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
  };
  std::string pattern;
  for (int i = 0; i < 8; ++i) pattern += "deadbeef";
  for (const std::string& weak :
       {std::string(64, '0'), std::string(64, 'f'), std::string(64, '7') + "\n", pattern}) {
    const Result<LinkKey> key = parse(weak);
    ASSERT_FALSE(key.ok()) << weak;
    EXPECT_EQ(key.status().code(), Status::Code::kInvalidArgument);
    EXPECT_NE(key.status().message().find("fls-key generate"), std::string::npos)
        << key.status().message();
    EXPECT_EQ(key.status().message().find(weak.substr(0, 16)), std::string::npos)
        << "the key is echoed";
  }
  EXPECT_FALSE(CheckKeyStrength(LinkKey{}).ok());
  // A key from the OS's random source passes (and so does every key fls-key makes).
  for (int i = 0; i < 100; ++i) EXPECT_TRUE(CheckKeyStrength(GenerateKey()).ok());
}

TEST(KeyFile, AnAllZeroKeyFileIsRefusedByTheDaemonsReader) {
  const std::string dir = test::TempDir("seal_zero_key");
  const std::string path = dir + "/zero.key";
  { std::ofstream(path) << std::string(64, '0') << "\n"; }
  ASSERT_EQ(::chmod(path.c_str(), 0600), 0);
  const Result<LinkKey> key = ReadKeyFile(path);
  ASSERT_FALSE(key.ok());
  EXPECT_NE(key.status().message().find(path), std::string::npos) << key.status().message();
  EXPECT_NE(key.status().message().find("not a secret"), std::string::npos)
      << key.status().message();
}

TEST(KeyFile, ParsesHexWithATrailingNewlineAndFingerprintsWithoutTheKey) {
  const LinkKey k = TestKey(9);
  const std::string text = FormatKey(k);
  EXPECT_EQ(ParseKey(std::span(reinterpret_cast<const uint8_t*>(text.data()), text.size())).value(),
            k);
  const std::string upper = "ABCDEF" + text.substr(6);
  EXPECT_TRUE(
      ParseKey(std::span(reinterpret_cast<const uint8_t*>(upper.data()), upper.size())).ok());
  const std::string shorter = text.substr(2);
  EXPECT_FALSE(
      ParseKey(std::span(reinterpret_cast<const uint8_t*>(shorter.data()), shorter.size())).ok());
  EXPECT_EQ(KeyFingerprint(k).size(), 16u);
  EXPECT_EQ(text.find(KeyFingerprint(k)), std::string::npos);
  EXPECT_NE(KeyFingerprint(k), KeyFingerprint(TestKey(10)));
  EXPECT_NE(GenerateKey(), GenerateKey());
}

}  // namespace
}  // namespace fls::link
