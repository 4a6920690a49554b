// When the vehicle publishes a partial mosaic (the paper's sections 2.2 and 5.3): every N frames,
// before the heading span of the frames gathered would exceed a limit (circular missions), and
// between geographic start/stop gates (lawnmower transects). The policies combine; whichever
// fires first publishes. A pure state machine over the poses, so it is tested without a vehicle.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

namespace fls {
class ByteReader;
class ByteWriter;
}  // namespace fls

namespace fls::subsea {

struct PartialGateLocal {
  double start_x_m = 0, start_y_m = 0;  // Local frame (x east, y north).
  double stop_x_m = 0, stop_y_m = 0;
  double radius_m = 10.0;
};

struct PartialPolicyConfig {
  uint32_t every_frames = 10;       // 0: no frame limit.
  double max_heading_span_deg = 0;  // 0: off.
  std::vector<PartialGateLocal> gates;
};

class PartialPolicy {
 public:
  // In order: publish what is gathered, add the frame, publish again.
  struct Action {
    bool publish_before = false;  // The partial is complete without this frame.
    bool add = false;             // False outside every gate: the full mosaic only.
    bool publish_after = false;   // The partial is complete with it.
    bool operator==(const Action&) const = default;
  };

  explicit PartialPolicy(PartialPolicyConfig config);

  // What to do with the next frame, taken at (x, y) heading `heading_deg`. Updates the state as
  // if the caller does it.
  Action OnFrame(double x_m, double y_m, double heading_deg);
  // The caller published the partial for another reason (end of mission): start afresh.
  void Reset();

  uint32_t frames_in_partial() const { return frames_; }
  uint32_t every_frames() const { return config_.every_frames; }
  // The gate whose transect is open, if any.
  std::optional<size_t> open_gate() const { return open_gate_; }

  // The policy's progress (not its config), for the vehicle's snapshot; LoadState restores it
  // into a policy of the same config, false with r's error set when the bytes do not decode.
  void SaveState(ByteWriter& w) const;
  bool LoadState(ByteReader& r);

 private:
  void StartPartial(double heading_deg);
  void AddHeading(double heading_deg);

  PartialPolicyConfig config_;
  uint32_t frames_ = 0;
  double last_unwrapped_deg_ = 0;  // This frame's heading, unwrapped across north.
  double min_deg_ = 0, max_deg_ = 0;
  std::optional<size_t> open_gate_;
};

}  // namespace fls::subsea
