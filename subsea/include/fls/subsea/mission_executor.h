// The mission executor: the vehicle flies its planned pattern; a GO BACK interrupts it for a
// second look at a point (a short cross through it or a circle around it), after which the
// plan resumes where it was left. The executor checks each GO BACK, plans the second look's
// waypoints, hands them to the Helm, and tells which command each finished second look
// belongs to. It knows nothing of the simulator: the vehicle's motion is behind the Helm.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "fls/common/geo.h"
#include "fls/common/status.h"
#include "fls/proto/config.pb.h"
#include "fls/proto/wire.pb.h"
#include "fls/subsea/helm.h"

namespace fls {
class ByteReader;
class ByteWriter;
}  // namespace fls

namespace fls::subsea {

enum class SecondLookPattern { kCross, kCircle };

// "cross" | "circle"; anything else is InvalidArgument naming the value and the valid ones.
Result<SecondLookPattern> ParseSecondLookPattern(std::string_view name);
std::string_view SecondLookPatternName(SecondLookPattern pattern);

// What a GO BACK leaves unset (config second_look).
struct SecondLookOptions {
  SecondLookPattern pattern = SecondLookPattern::kCross;
  double radius_m = 15.0;  // For a GoBack with radius_m 0.
  int circle_laps = 1;
};

// OK, or InvalidArgument naming the field ("second_look.radius_m ...").
Status ValidateSecondLookConfig(const config::SecondLookConfig& config);
// The options of a config that passed ValidateSecondLookConfig.
SecondLookOptions SecondLookOptionsFrom(const config::SecondLookConfig& config);

// The waypoints of a second look at `centre` (local frame, metres):
//   cross: west to east, then south to north, each pass from radius_m before the centre to
//          radius_m after it;
//   circle: a polygon circumscribed about the circle of radius_m, clockwise, entered at the
//          corner nearest `from` and closed there after `laps` laps. Its corners are close
//          enough (at most kCirclePathTolM outside the circle, and a fly-by fillet within 0.5 m
//          of each corner) that a vehicle turning at `turn_radius_m` <= radius_m flies by each
//          one without overshooting: its path stays within [radius_m, radius_m +
//          kCirclePathTolM] of the centre from the first corner to the last.
std::vector<Eigen::Vector2d> PlanSecondLook(SecondLookPattern pattern, Eigen::Vector2d centre,
                                            double radius_m, int laps, Eigen::Vector2d from,
                                            double turn_radius_m);
inline constexpr double kCirclePathTolM = 0.25;

// Where the mission is.
enum class MissionPhase {
  kSurveying,   // On the planned pattern.
  kSecondLook,  // Flying a GO BACK's waypoints (more may be queued behind).
  kReturning,   // Every second look flown; on the way back to where the plan was left.
  kComplete,    // The planned mission is over; GO BACK is refused.
};
std::string_view MissionPhaseName(MissionPhase phase);

// Not thread-safe; the vehicle's one thread calls it.
class MissionExecutor {
 public:
  static constexpr double kMaxDistanceM = 5000.0;  // From the vehicle to a GO BACK's point.
  static constexpr double kMaxRadiusM = 500.0;

  // `frame` converts a GO BACK's lat/lon to the local frame the helm flies in.
  MissionExecutor(std::unique_ptr<Helm> helm, geo::LocalFrame frame, SecondLookOptions options);
  MissionExecutor(const MissionExecutor&) = delete;
  MissionExecutor& operator=(const MissionExecutor&) = delete;

  // A GO BACK, command `command_id`: checked, its second look planned and handed to the helm.
  // Accepted: a note for the ack ("second look: circle of 20 m at 130 m"). Rejected (the helm
  // cannot steer, the mission is complete, an unknown target, a point not finite or farther
  // than kMaxDistanceM, a radius outside (0, kMaxRadiusM], a circle tighter than the vehicle
  // turns, an unknown pattern): a Status whose message is the reason, naming the numbers.
  Result<std::string> GoBack(uint64_t command_id, const wire::GoBack& go_back);

  // A detection the vehicle reported (its Detection.id and local position), so that a GO BACK
  // can name it by target_id. A repeated id moves the target.
  void NoteReportedTarget(uint32_t id, Eigen::Vector2d xy_m);

  // Collects the helm's finished detours: the command ids whose second look has now been flown,
  // in order, each once over the executor's life. Call after each step of the vehicle.
  std::vector<uint64_t> Poll();

  // The planned mission is over (no pings left): GO BACK is refused from now on.
  void Complete() { complete_ = true; }

  // As of the last Poll().
  MissionPhase phase() const;
  // Second looks accepted and not yet flown.
  size_t second_looks_pending() const { return detour_to_command_.size(); }
  const Helm& helm() const { return *helm_; }

  // The executor's state (targets, second looks in flight, completion), for the vehicle's
  // snapshot; the helm's is its vehicle's. LoadState restores it, false with r's error set when
  // the bytes do not decode.
  void SaveState(ByteWriter& w) const;
  bool LoadState(ByteReader& r);

 private:
  std::unique_ptr<Helm> helm_;
  geo::LocalFrame frame_;
  SecondLookOptions options_;
  bool complete_ = false;
  std::map<uint32_t, Eigen::Vector2d> targets_;     // Reported detections, local frame.
  std::map<uint64_t, uint64_t> detour_to_command_;  // Helm detour id -> command id.
};

}  // namespace fls::subsea
