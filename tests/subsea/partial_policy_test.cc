#include "fls/subsea/partial_policy.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

namespace fls::subsea {
namespace {

using Action = PartialPolicy::Action;

// Frames of each published partial, in order, from the actions over a sequence of poses.
struct Pose {
  double x, y, heading;
};
std::vector<std::vector<int>> Partials(PartialPolicy& policy, const std::vector<Pose>& poses) {
  std::vector<std::vector<int>> done;
  std::vector<int> current;
  for (int i = 0; i < static_cast<int>(poses.size()); ++i) {
    const Action a = policy.OnFrame(poses[i].x, poses[i].y, poses[i].heading);
    if (a.publish_before && !current.empty()) done.push_back(std::exchange(current, {}));
    if (a.add) current.push_back(i);
    if (a.publish_after) done.push_back(std::exchange(current, {}));
  }
  return done;
}

TEST(PartialPolicy, PublishesEveryNFrames) {
  PartialPolicy policy({.every_frames = 5, .max_heading_span_deg = 0, .gates = {}});
  const auto partials = Partials(policy, std::vector<Pose>(23, {0, 0, 90}));
  ASSERT_EQ(partials.size(), 4u);  // The 3 left over wait for the end of the mission.
  for (const auto& p : partials) EXPECT_EQ(p.size(), 5u);
  EXPECT_EQ(partials[1].front(), 5);
}

// An orbit turning 3 degrees per frame, across north (359 -> 2 is a 3 degree turn, not 357).
std::vector<Pose> Orbit(int frames, double start_heading_deg) {
  std::vector<Pose> poses;
  for (int i = 0; i < frames; ++i) {
    const double h = std::fmod(start_heading_deg + 3.0 * i, 360.0);
    poses.push_back({50 * std::cos(h * std::numbers::pi / 180), 0, h});
  }
  return poses;
}

TEST(PartialPolicy, CircularMissionPublishesBeforeTheHeadingSpanIsExceeded) {
  PartialPolicy policy({.every_frames = 0, .max_heading_span_deg = 90, .gates = {}});
  const auto partials = Partials(policy, Orbit(121, 300));  // One orbit and a frame.
  // 31 frames span exactly 90 degrees; the 32nd would make it 93.
  ASSERT_EQ(partials.size(), 3u);
  for (const auto& p : partials) EXPECT_EQ(p.size(), 31u);
  EXPECT_EQ(partials[1].front(), 31);
}

TEST(PartialPolicy, FrameLimitAndHeadingSpanCombineWhicheverComesFirst) {
  PartialPolicy policy({.every_frames = 20, .max_heading_span_deg = 90, .gates = {}});
  const auto partials = Partials(policy, Orbit(60, 0));
  ASSERT_EQ(partials.size(), 3u);
  for (const auto& p : partials) EXPECT_EQ(p.size(), 20u);  // 20 frames span only 57 degrees.
}

TEST(PartialPolicy, GatesKeepOnlyTheTransectBetweenStartAndStop) {
  PartialPolicy policy(
      {.every_frames = 0, .max_heading_span_deg = 0, .gates = {{0, 0, 100, 0, 5}}});
  std::vector<Pose> line;
  for (int i = 0; i <= 200; ++i) line.push_back({-50.0 + i, 0, 90});  // x = -50 .. 150.
  const auto partials = Partials(policy, line);
  ASSERT_EQ(partials.size(), 1u);
  EXPECT_EQ(partials[0].front(), 45);  // x = -5: inside the start gate.
  EXPECT_EQ(partials[0].back(), 145);  // x = 95: inside the stop gate.
  EXPECT_FALSE(policy.open_gate().has_value());
}

TEST(PartialPolicy, GatedTransectIsSplitByTheFrameLimitToo) {
  PartialPolicy policy(
      {.every_frames = 40, .max_heading_span_deg = 0, .gates = {{0, 0, 100, 0, 5}}});
  std::vector<Pose> line;
  for (int i = 0; i <= 200; ++i) line.push_back({-50.0 + i, 0, 90});
  const auto partials = Partials(policy, line);
  ASSERT_EQ(partials.size(), 3u);  // 101 frames: 40 + 40 + 21, the last closed by the gate.
  EXPECT_EQ(partials[2].size(), 21u);
  EXPECT_EQ(partials[2].back(), 145);
}

TEST(PartialPolicy, SecondGateOpensOnlyAfterTheFirstCloses) {
  // A lawnmower: east along y = 0, back west along y = 30.
  PartialPolicy policy({.every_frames = 0,
                        .max_heading_span_deg = 0,
                        .gates = {{0, 0, 100, 0, 3}, {100, 30, 0, 30, 3}}});
  std::vector<Pose> track;
  for (int x = -10; x <= 110; ++x) track.push_back({double(x), 0, 90});
  for (int y = 0; y <= 30; y += 5) track.push_back({110, double(y), 0});
  for (int x = 110; x >= -10; --x) track.push_back({double(x), 30, 270});
  const auto partials = Partials(policy, track);
  ASSERT_EQ(partials.size(), 2u);
  EXPECT_EQ(track[partials[0].front()].x, -3);
  EXPECT_EQ(track[partials[0].back()].x, 97);
  EXPECT_EQ(track[partials[1].front()].x, 103);
  EXPECT_EQ(track[partials[1].back()].x, 3);
}

}  // namespace
}  // namespace fls::subsea
