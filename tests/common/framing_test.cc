#include "fls/common/framing.h"

#include <gtest/gtest.h>

#include <random>

#include "fls/common/crc32c.h"

namespace fls {
namespace {

constexpr size_t kMax = 1 << 20;

std::vector<uint8_t> Bytes(const std::string& s) { return {s.begin(), s.end()}; }

TEST(Framing, RoundTripsPayloads) {
  for (const std::string& text : {std::string(), std::string("x"), std::string(5000, 'q')}) {
    const auto frame = EncodeFrame(Bytes(text));
    ASSERT_EQ(frame.size(), kFrameHeaderBytes + text.size());
    const FrameDecode d = DecodeFrame(frame, kMax);
    ASSERT_EQ(d.kind, FrameDecode::Kind::kFrame) << d.error;
    EXPECT_EQ(d.consumed, frame.size());
    EXPECT_EQ(std::string(d.payload.begin(), d.payload.end()), text);
  }
}

TEST(Framing, EveryPrefixOfAFrameNeedsMore) {
  const auto frame = EncodeFrame(Bytes("partial mosaic"));
  for (size_t n = 0; n < frame.size(); ++n) {
    const FrameDecode d = DecodeFrame(std::span(frame.data(), n), kMax);
    EXPECT_EQ(d.kind, FrameDecode::Kind::kNeedMore) << "prefix of " << n << " bytes";
    EXPECT_EQ(d.consumed, 0u);
  }
}

TEST(Framing, RefusesBadMagicAndSkipsToTheNextCandidate) {
  auto bytes = Bytes("garbage");
  const auto frame = EncodeFrame(Bytes("ok"));
  bytes.insert(bytes.end(), frame.begin(), frame.end());
  const FrameDecode d = DecodeFrame(bytes, kMax);
  ASSERT_EQ(d.kind, FrameDecode::Kind::kBad);
  EXPECT_NE(d.error.find("magic"), std::string::npos);
  EXPECT_EQ(d.consumed, 7u);  // Straight to the 'F' of the real frame.
}

TEST(Framing, RefusesCorruptedHeader) {
  auto frame = EncodeFrame(Bytes("hello"));
  frame[5] ^= 0x01;  // The length.
  const FrameDecode d = DecodeFrame(frame, kMax);
  ASSERT_EQ(d.kind, FrameDecode::Kind::kBad);
  EXPECT_NE(d.error.find("header checksum"), std::string::npos) << d.error;
}

TEST(Framing, RefusesCorruptedPayloadAndDropsTheWholeFrame) {
  auto frame = EncodeFrame(Bytes("hello world"));
  frame[kFrameHeaderBytes + 3] ^= 0x40;
  const FrameDecode d = DecodeFrame(frame, kMax);
  ASSERT_EQ(d.kind, FrameDecode::Kind::kBad);
  EXPECT_NE(d.error.find("payload checksum"), std::string::npos) << d.error;
  EXPECT_EQ(d.consumed, frame.size());
}

TEST(Framing, RefusesOversizedFrameBeforeWaitingForIt) {
  const auto frame = EncodeFrame(std::vector<uint8_t>(2000, 7));
  // Only the header is here: a receiver with a 1,000-byte limit must not wait for the rest.
  const FrameDecode d = DecodeFrame(std::span(frame.data(), kFrameHeaderBytes), 1000);
  ASSERT_EQ(d.kind, FrameDecode::Kind::kBad);
  EXPECT_NE(d.error.find("oversized"), std::string::npos) << d.error;
  EXPECT_NE(d.error.find("2000"), std::string::npos) << d.error;
}

TEST(Framing, RefusesUnknownVersion) {
  auto frame = EncodeFrame(Bytes("v"));
  frame[2] = 9;
  // Recompute the header checksum so that only the version is wrong.
  const uint32_t crc = Crc32c(std::span<const uint8_t>(frame.data(), 12));
  for (int i = 0; i < 4; ++i) frame[12 + i] = static_cast<uint8_t>(crc >> (8 * i));
  const FrameDecode d = DecodeFrame(frame, kMax);
  ASSERT_EQ(d.kind, FrameDecode::Kind::kBad);
  EXPECT_NE(d.error.find("version 9"), std::string::npos) << d.error;
}

TEST(Crc32c, MatchesTheStandardCheckValue) {
  // The CRC-32C check value of "123456789" (RFC 3720, iSCSI).
  const auto b = Bytes("123456789");
  EXPECT_EQ(Crc32c(b), 0xE3069283u);
}

TEST(FrameStream, DeliversFramesSplitAtEveryByte) {
  std::vector<uint8_t> stream;
  for (int i = 0; i < 5; ++i) {
    const auto f = EncodeFrame(Bytes("frame " + std::to_string(i)));
    stream.insert(stream.end(), f.begin(), f.end());
  }
  FrameStream fs(kMax);
  std::vector<std::string> got;
  FrameStream::Event e;
  for (uint8_t b : stream) {
    fs.Append(std::span(&b, 1));
    while (fs.Next(&e)) {
      ASSERT_TRUE(e.ok) << e.error;
      got.emplace_back(e.payload.begin(), e.payload.end());
    }
  }
  ASSERT_EQ(got.size(), 5u);
  EXPECT_EQ(got[4], "frame 4");
  EXPECT_EQ(fs.buffered(), 0u);
}

TEST(FrameStream, ResynchronisesAfterGarbageAndNamesTheOffset) {
  std::vector<uint8_t> stream = EncodeFrame(Bytes("first"));
  const auto garbage = Bytes("FLxx not a frame at all");
  stream.insert(stream.end(), garbage.begin(), garbage.end());
  const auto second = EncodeFrame(Bytes("second"));
  stream.insert(stream.end(), second.begin(), second.end());
  FrameStream fs(kMax);
  fs.Append(stream);
  std::vector<std::string> good;
  std::vector<std::string> errors;
  FrameStream::Event e;
  while (fs.Next(&e)) {
    if (e.ok) {
      good.emplace_back(e.payload.begin(), e.payload.end());
    } else {
      errors.push_back(e.error);
    }
  }
  ASSERT_EQ(good.size(), 2u);
  EXPECT_EQ(good[1], "second");
  ASSERT_FALSE(errors.empty());
  EXPECT_NE(errors[0].find("stream offset 21"), std::string::npos) << errors[0];
  EXPECT_EQ(fs.frames_bad(), errors.size());
}

TEST(FrameStream, RandomBytesNeverCrashAndAFrameAfterThemIsFound) {
  std::mt19937 rng(42);
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<uint8_t> stream(rng() % 3000);
    for (auto& b : stream) b = static_cast<uint8_t>(rng());
    // A long enough run of zeros ends any frame the garbage may seem to start.
    stream.insert(stream.end(), 4096, 0);
    const auto good = EncodeFrame(Bytes("survivor"));
    stream.insert(stream.end(), good.begin(), good.end());
    FrameStream fs(4096);
    size_t pos = 0;
    bool found = false;
    FrameStream::Event e;
    while (pos < stream.size()) {
      const size_t n = std::min<size_t>(1 + rng() % 700, stream.size() - pos);
      fs.Append(std::span(stream.data() + pos, n));
      pos += n;
      while (fs.Next(&e)) {
        if (e.ok && std::string(e.payload.begin(), e.payload.end()) == "survivor") found = true;
      }
    }
    EXPECT_TRUE(found) << "trial " << trial;
  }
}

}  // namespace
}  // namespace fls
