// The snapshot file's codec: what it writes it reads back, and any damage (a cut, a flipped
// byte, a body larger than allowed) is refused with the byte it is at, never decoded into a
// vehicle.
#include "fls/subsea/mission_snapshot.h"

#include <gtest/gtest.h>


#include "fls/testing/test_support.h"

namespace fls::subsea {
namespace {

MissionSnapshot Sample() {
  MissionSnapshot s;
  s.steps = 123;
  s.pings = 4567;
  s.mission_time_s = 456.7;
  s.mission = "mission config bytes";
  for (int i = 0; i < 5000; ++i) s.vehicle.push_back(static_cast<uint8_t>((i * 37) % 251));
  return s;
}

constexpr uint64_t kMax = 1 << 20;

TEST(MissionSnapshot, WhatIsWrittenReadsBackTheSame) {
  const MissionSnapshot s = Sample();
  auto bytes = EncodeMissionSnapshot(s);
  ASSERT_OK(bytes);
  auto back = DecodeMissionSnapshot(*bytes, kMax);
  ASSERT_OK(back);
  EXPECT_EQ(*back, s);
}

TEST(MissionSnapshot, EveryCutAndEveryFlippedByteIsRefused) {
  auto bytes = EncodeMissionSnapshot(Sample());
  ASSERT_OK(bytes);
  for (size_t n = 0; n < bytes->size(); ++n) {
    auto cut = DecodeMissionSnapshot(std::span(bytes->data(), n), kMax);
    ASSERT_FALSE(cut.ok()) << "cut at " << n;
    EXPECT_EQ(cut.status().code(), Status::Code::kCorruption) << "cut at " << n;
  }
  for (size_t i = 0; i < bytes->size(); ++i) {
    std::vector<uint8_t> bad = *bytes;
    bad[i] ^= 0x10;
    auto got = DecodeMissionSnapshot(bad, kMax);
    EXPECT_FALSE(got.ok()) << "byte " << i << " flipped decoded";
  }
}

TEST(MissionSnapshot, ABodyLargerThanAllowedIsRefusedBeforeItIsExpanded) {
  auto bytes = EncodeMissionSnapshot(Sample());
  ASSERT_OK(bytes);
  auto got = DecodeMissionSnapshot(*bytes, 100);
  ASSERT_FALSE(got.ok());
  EXPECT_NE(got.status().message().find("more than the 100 allowed at byte 8"), std::string::npos)
      << got.status().message();
}

TEST(MissionSnapshot, AnotherVersionIsRefusedNamingIt) {
  auto bytes = EncodeMissionSnapshot(Sample());
  ASSERT_OK(bytes);
  (*bytes)[4] = 9;
  auto got = DecodeMissionSnapshot(*bytes, kMax);
  ASSERT_FALSE(got.ok());
  EXPECT_NE(got.status().message().find("snapshot version 9"), std::string::npos)
      << got.status().message();
}

}  // namespace
}  // namespace fls::subsea
