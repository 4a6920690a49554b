#include "fls/topside/command_tracker.h"

#include <gtest/gtest.h>

#include "fls/testing/test_support.h"

namespace fls::topside {
namespace {

wire::Command Range(double r, uint64_t id = 0) {
  wire::Command c;
  c.set_id(id);
  c.mutable_set_range()->set_range_m(r);
  return c;
}

wire::CommandAck Ack(uint64_t id, bool accepted, bool executed) {
  wire::CommandAck a;
  a.set_command_id(id);
  a.set_result(accepted ? wire::CommandAck::ACCEPTED : wire::CommandAck::REJECTED);
  a.set_executed(executed);
  return a;
}

TEST(CommandTracker, NumbersCommandsAndRefusesEmptyOrRepeatedIds) {
  CommandTracker t(30);
  auto a = t.Add(Range(10));
  auto b = t.Add(Range(20, 8));
  auto c = t.Add(Range(30));
  ASSERT_OK(a);
  ASSERT_OK(b);
  ASSERT_OK(c);
  EXPECT_EQ(a.value(), 1u);
  EXPECT_EQ(c.value(), 9u);
  EXPECT_FALSE(t.Add(Range(5, 8)).ok());
  EXPECT_FALSE(t.Add(wire::Command()).ok());
}

TEST(CommandTracker, MovesFromQueuedToSentToAcceptedToExecuted) {
  CommandTracker t(30);
  const uint64_t id = t.Add(Range(10)).value();
  EXPECT_EQ(t.commands().at(id).state, CommandState::kQueued);
  EXPECT_EQ(t.DueAt(0).size(), 1u);
  EXPECT_EQ(t.commands().at(id).state, CommandState::kSent);
  EXPECT_FALSE(t.AllAnswered());
  EXPECT_TRUE(t.OnAck(Ack(id, true, false), 2));
  EXPECT_EQ(t.commands().at(id).state, CommandState::kAccepted);
  EXPECT_TRUE(t.AllAnswered());
  EXPECT_TRUE(t.OnAck(Ack(id, true, true), 3));
  EXPECT_EQ(t.commands().at(id).state, CommandState::kExecuted);
  EXPECT_DOUBLE_EQ(t.commands().at(id).acked_s, 2);  // The first answer.
  EXPECT_EQ(t.executed(), 1u);
}

TEST(CommandTracker, ResendsOnlyAfterTheRetryIntervalAndStopsWhenAnswered) {
  CommandTracker t(30);
  const uint64_t id = t.Add(Range(10)).value();
  EXPECT_EQ(t.DueAt(0).size(), 1u);
  EXPECT_TRUE(t.DueAt(29.9).empty());
  EXPECT_EQ(t.DueAt(30).size(), 1u);
  EXPECT_EQ(t.commands().at(id).sends, 2);
  t.OnAck(Ack(id, false, false), 31);
  EXPECT_TRUE(t.DueAt(100).empty());
  EXPECT_EQ(t.rejected(), 1u);
  EXPECT_EQ(t.acked(), 1u);
}

TEST(CommandTracker, AckForAnUnknownCommandIsRefused) {
  CommandTracker t(30);
  EXPECT_FALSE(t.OnAck(Ack(42, true, true), 0));
}

}  // namespace
}  // namespace fls::topside
