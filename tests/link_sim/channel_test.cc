#include "fls/link_sim/channel.h"

#include <gtest/gtest.h>

#include "fls/common/clock.h"

namespace fls::link_sim {
namespace {

constexpr double kThrottleTolerance = 0.05;  // The 5 %.

// Advances `clock` in small steps until the channel delivers; returns the mission time then.
double TimeOfFirstArrival(ChannelDirection& ch, ManualClock& clock, double step_s) {
  for (int i = 0; i < 10'000'000; ++i) {
    if (!ch.TakeArrived(clock.Now()).empty()) return clock.Now().count();
    clock.Advance(Seconds(step_s));
  }
  return -1;
}

TEST(ChannelDirection, NBytesAtBBpsTakeEightNOverBSeconds) {
  for (const auto& [bytes, bps] : {std::pair{1000u, 5400.0}, std::pair{20000u, 200000.0},
                                   std::pair{32u, 80.0}, std::pair{2048u, 5461.0}}) {
    ManualClock clock;
    ChannelDirection ch(bps, Seconds(0), 100);
    ASSERT_TRUE(ch.Offer(clock.Now(), std::vector<uint8_t>(bytes, 1)));
    const double expected_s = bytes * 8.0 / bps;
    const double got_s = TimeOfFirstArrival(ch, clock, expected_s / 1000);
    EXPECT_NEAR(got_s, expected_s, kThrottleTolerance * expected_s) << bytes << " B at " << bps;
  }
}

TEST(ChannelDirection, AddsTheOneWayDelayAfterTheLastBit) {
  ManualClock clock;
  ChannelDirection ch(8000, Seconds(0.667), 100);       // 1 kB/s.
  ch.Offer(clock.Now(), std::vector<uint8_t>(500, 0));  // 0.5 s on air.
  clock.Set(Seconds(1.166));
  EXPECT_TRUE(ch.TakeArrived(clock.Now()).empty());
  clock.Set(Seconds(1.168));
  EXPECT_EQ(ch.TakeArrived(clock.Now()).size(), 1u);
}

TEST(ChannelDirection, FramesQueueBehindEachOtherInOrder) {
  ManualClock clock;
  ChannelDirection ch(8000, Seconds(0), 100);
  for (uint8_t i = 0; i < 3; ++i)
    ch.Offer(clock.Now(), std::vector<uint8_t>(1000, i));  // 1 s each.
  clock.Set(Seconds(2.5));
  auto got = ch.TakeArrived(clock.Now());
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0][0], 0);
  EXPECT_EQ(got[1][0], 1);
  ASSERT_TRUE(ch.NextArrival().has_value());
  EXPECT_DOUBLE_EQ(ch.NextArrival()->count(), 3.0);
}

TEST(ChannelDirection, TransmitterIdleTimeIsNotBanked) {
  ManualClock clock;
  ChannelDirection ch(8000, Seconds(0), 100);
  ch.Offer(clock.Now(), std::vector<uint8_t>(1000, 0));
  clock.Set(Seconds(10));
  ch.TakeArrived(clock.Now());
  ch.Offer(clock.Now(), std::vector<uint8_t>(1000, 0));
  EXPECT_DOUBLE_EQ(ch.NextArrival()->count(), 11.0);  // Not 2.0: a quiet link saves nothing.
}

TEST(ChannelDirection, OverheadBytesCostAirTimeAndAreCounted) {
  ManualClock clock;
  ChannelDirection ch(8000, Seconds(0), 100, 16);
  ch.Offer(clock.Now(), std::vector<uint8_t>(984, 0));
  EXPECT_DOUBLE_EQ(ch.NextArrival()->count(), 1.0);
  EXPECT_EQ(ch.stats().bytes_offered, 1000u);
}

TEST(ChannelDirection, DropsWhenTheTransmitQueueIsFull) {
  ManualClock clock;
  ChannelDirection ch(80, Seconds(0), 2);
  EXPECT_TRUE(ch.Offer(clock.Now(), std::vector<uint8_t>(10, 0)));  // On air at once.
  EXPECT_TRUE(ch.Offer(clock.Now(), std::vector<uint8_t>(10, 0)));
  EXPECT_TRUE(ch.Offer(clock.Now(), std::vector<uint8_t>(10, 0)));
  EXPECT_FALSE(ch.Offer(clock.Now(), std::vector<uint8_t>(10, 0)));
  EXPECT_EQ(ch.stats().frames_dropped, 1u);
}

}  // namespace
}  // namespace fls::link_sim
