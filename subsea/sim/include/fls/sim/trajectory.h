// The simulated vehicle's true motion: the survey patterns of the paper's missions (lawnmower
// surveys, circling a target, the ROV's cross pattern, straight transects, a sonar fixed to a
// pier) flown at constant speed with a bounded turn rate, and GO BACK detours that interrupt the
// plan for a second look at a point and then resume it where it was left. Deterministic: no
// randomness here (navigation errors live in nav_errors.h).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <string_view>
#include <vector>

#include "fls/common/byte_codec.h"
#include "fls/common/status.h"

namespace fls::sim {

enum class Pattern { kLawnmower, kCircle, kCross, kTransect, kStatic };

// "lawnmower" | "circle" | "cross" | "transect" | "static"; anything else is InvalidArgument
// naming the bad value and listing the valid ones.
Result<Pattern> ParsePattern(std::string_view name);
// The name ParsePattern accepts for `pattern`.
std::string_view PatternName(Pattern pattern);

// What the vehicle is asked to fly. Local frame: x east, y north, metres; headings in degrees
// clockwise from north. The defaults are a small ASV lawnmower survey.
struct TrajectoryConfig {
  Pattern pattern = Pattern::kLawnmower;
  double speed_mps = 1.5;             // Constant along the route; ignored for kStatic.
  double max_turn_rate_deg_s = 10.0;  // Never exceeded; turns are planned at 80 % of it.
  // Where the vehicle is at t = 0: the first lane's start (lawnmower), the transect's start,
  // the fixed pose (static); for circle and cross it transits from here to the pattern.
  double start_x_m = 0.0;
  double start_y_m = 0.0;
  // The point a circle orbits and a cross passes over (the target).
  double centre_x_m = 0.0;
  double centre_y_m = 0.0;
  // Direction of the first lane, of the transect, of the cross's first pass, the static pose's
  // heading, and the heading at t = 0.
  double heading_deg = 0.0;
  double lane_length_m = 100.0;  // Each lawnmower lane; also the transect's length.
  double lane_spacing_m = 30.0;  // Lawnmower lanes are stacked to starboard of the first one.
  int lanes = 4;
  double circle_radius_m = 25.0;  // Orbited clockwise (target to starboard).
  int circle_laps = 1;
  double cross_arm_m = 30.0;  // Each pass runs from centre - arm to centre + arm.
  double depth_m = 0.0;       // Of the navigation reference point; 0 for a surface vehicle.
  double altitude_m = 10.0;   // Above the seabed.

  // OK, or InvalidArgument naming the first bad field, its value and what would be valid
  // (e.g. a circle tighter than the vehicle can turn at this speed).
  Status Validate() const;
};

// The vehicle's true state at mission time t_s.
struct TruePose {
  double t_s = 0.0;
  double x_m = 0.0;
  double y_m = 0.0;
  double heading_deg = 0.0;  // In [0, 360).
  double speed_mps = 0.0;    // 0 when static or once the plan is finished.
  double depth_m = 0.0;
  double altitude_m = 0.0;
};

namespace internal {

// Implementation detail of Trajectory: a route of straight lines and constant-radius arcs that
// join with continuous heading, parametrised by distance along it.
struct PathSegment {
  double x0_m = 0.0;
  double y0_m = 0.0;
  double theta0_rad = 0.0;  // Direction of travel at the start, counter-clockwise from east.
  int turn = 0;             // 0: straight; +1: arc turning to port; -1: to starboard.
  double radius_m = 0.0;
  double length_m = 0.0;
};

struct PathPoint {
  double x_m = 0.0;
  double y_m = 0.0;
  double theta_rad = 0.0;  // Direction of travel, counter-clockwise from east.
};

class Path {
 public:
  void Append(const PathSegment& segment);  // Zero-length segments are dropped.
  double length_m() const { return ends_m_.empty() ? 0.0 : ends_m_.back(); }
  bool empty() const { return segments_.empty(); }
  // The point at distance s_m along the route, clamped to [0, length_m()]; `start` is
  // returned for an empty path.
  PathPoint At(double s_m, const PathPoint& start) const;

  // The segments, to `w`; LoadState replaces this path with what SaveState wrote, or fails
  // (r's error set) on short bytes or a segment that is not finite, of length <= 0 or of an
  // unknown turn.
  void SaveState(ByteWriter& w) const;
  bool LoadState(ByteReader& r);

 private:
  std::vector<PathSegment> segments_;
  std::vector<double> ends_m_;  // Cumulative length at the end of each segment.
};

}  // namespace internal

// A waypoint follower at constant speed with a bounded turn rate. The route is planned up front
// as straight legs joined by shortest turn-limited curves (Dubins paths) of radius
// turn_radius_m(), and flown exactly: the heading is continuous, the turn rate is at most 80 %
// of max_turn_rate_deg_s (the circle's orbit excepted: it turns at speed / circle_radius_m), and
// the vehicle passes through every waypoint of the plan.
//   lawnmower: `lanes` lanes of lane_length_m, boustrophedon, stacked to starboard;
//   circle: transit from the start to the nearest point of the orbit, then circle_laps clockwise
//           laps at circle_radius_m around the centre, heading tangent;
//   cross: transit, a pass along heading_deg through the centre, then a perpendicular pass
//          (heading_deg + 90) through the centre (the paper's Fig. 14);
//   transect: one straight leg of lane_length_m; static: a fixed pose, speed 0, never finished.
// Copyable; not thread-safe.
class Trajectory {
 public:
  // `config` must pass Validate() (asserted).
  explicit Trajectory(const TrajectoryConfig& config);

  // Advances mission time by dt_s >= 0 and returns the new pose. Once the plan is finished the
  // vehicle holds its last pose at speed 0 while time goes on.
  const TruePose& Step(double dt_s);
  const TruePose& pose() const { return pose_; }

  // Length of the planned route (without detours), metres.
  double planned_length_m() const { return planned_.length_m(); }
  // Distance flown along the planned route so far; it stands still during a detour.
  double planned_progress_m() const { return s_m_; }
  // The radius of planned turns: speed / (80 % of the maximum turn rate).
  double turn_radius_m() const { return turn_radius_m_; }
  // The planned route is done (detours included). A static pattern never finishes.
  bool finished() const;

  // Interrupts the plan to visit `waypoints` in order, then flies back to the point and heading
  // where the plan was interrupted and resumes it from there. Consecutive waypoints are flown as
  // straight legs; at a gentle corner (where a turn_radius_m() fillet passes within 0.5 m of the
  // waypoint) the vehicle flies by, at a sharper one it flies over the waypoint and turns back
  // onto the next leg through it, so each leg is straight end to end, as a sonar pass needs.
  // While a detour's waypoints are being visited further detours queue behind it; during its
  // return flight a new detour starts at once (and returns to the same interruption point).
  // An empty list, or a static vehicle (which cannot move), completes at once without motion.
  // Returns the detour's id (1, 2, ... in order of insertion).
  uint64_t InsertDetour(std::vector<Eigen::Vector2d> waypoints);
  // Ids of detours whose waypoints have all been visited since the last call, in order.
  std::vector<uint64_t> TakeCompletedDetours();
  // True from InsertDetour until the vehicle is back on the planned route.
  bool on_detour() const { return mode_ != Mode::kPlanned; }

  // A short second-look cross around `centre`: two perpendicular passes through it, west to
  // east then south to north, each from centre - radius_m to centre + radius_m.
  static std::vector<Eigen::Vector2d> SecondLookCross(Eigen::Vector2d centre, double radius_m);

  // Appends the state the config does not determine (the pose, progress along the plan, the
  // detour being flown, the queued ones, the completed ids not yet taken, the next id) to `w`.
  void SaveState(ByteWriter& w) const;
  // Restores what SaveState wrote, into a trajectory made from the same config. False with r's
  // error set when the bytes do not decode or do not fit this trajectory (another planned
  // route, progress off it); this trajectory is then left in an unspecified state.
  bool LoadState(ByteReader& r);

 private:
  enum class Mode { kPlanned, kDetourVisit, kDetourReturn };
  struct PendingDetour {
    uint64_t id = 0;
    std::vector<Eigen::Vector2d> waypoints;
  };

  internal::PathPoint Current() const;
  void StartDetour(PendingDetour detour);  // From the current pose.
  void OnActivePathDone();
  void UpdatePose();

  TrajectoryConfig config_;
  double turn_radius_m_ = 0.0;
  internal::PathPoint start_;
  internal::Path planned_;
  double s_m_ = 0.0;  // Progress along planned_.

  Mode mode_ = Mode::kPlanned;
  internal::Path active_;  // The detour being flown (visit or return).
  double active_s_m_ = 0.0;
  internal::PathPoint active_start_;
  uint64_t active_id_ = 0;
  double resume_s_m_ = 0.0;  // Where on planned_ the current detour interrupted it.
  std::deque<PendingDetour> queue_;
  std::vector<uint64_t> completed_;
  uint64_t next_id_ = 1;

  TruePose pose_;
};

}  // namespace fls::sim
