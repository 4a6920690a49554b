// The vehicle's logic without sockets or timers: source -> projection -> mosaic -> partial
// mosaics, commands -> acks. SubseaApp drives it from the link and the ping timer; tests drive
// it directly. Everything it wants sent comes back as Envelope bytes, in order.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fls/common/frame_source.h"
#include "fls/common/geo.h"
#include "fls/common/log.h"
#include "fls/common/partial_codec.h"
#include "fls/common/status.h"
#include "fls/common/tile_mosaic.h"
#include "fls/proto/config.pb.h"
#include "fls/proto/wire.pb.h"
#include "fls/sim/simulator.h"
#include "fls/subsea/atr.h"
#include "fls/subsea/mission_executor.h"
#include "fls/subsea/nav_filter.h"
#include "fls/subsea/partial_policy.h"
#include "fls/subsea/projector.h"
#include "fls/subsea/registration.h"

namespace fls {
class ByteReader;
class ByteWriter;
}  // namespace fls

namespace fls::subsea {

// Checks a config before start; the message names the field.
Status ValidateConfig(const config::SubseaConfig& config);

// The detector's options from their config message.
DetectorOptions DetectorOptionsFrom(const config::DetectorConfig& config);

struct VehicleCounters {
  uint64_t frames_processed = 0;
  uint64_t frames_refused = 0;        // Outside the bounds of fls/common/limits.h, or the cell's.
  uint64_t frames_clipped = 0;        // Pings part of which fell beyond the mosaic's tile cap.
  uint64_t partial_mosaics_sent = 0;  // Detail ones included.
  uint64_t partial_bytes_sent = 0;    // Envelope bytes of partial mosaics.
  uint64_t messages_sent = 0;
  uint64_t commands_received = 0;  // Distinct command ids.
  uint64_t commands_duplicate = 0;
  uint64_t commands_accepted = 0;
  uint64_t commands_rejected = 0;
  uint64_t commands_executed = 0;
  uint64_t messages_bad = 0;            // Envelopes that failed to parse or check.
  uint64_t messages_ignored = 0;        // Well-formed but not for this vehicle.
  uint64_t nav_repaired = 0;            // Pings whose position the navigation filter replaced.
  uint64_t registered = 0;              // Pings placed by correlation against the mosaic.
  uint64_t registration_skipped = 0;    // Pings placed by navigation (featureless, weak peak).
  uint64_t partial_summaries_sent = 0;  // Partials sent as a PartialSummary only (count below
                                        // the send threshold, nothing near an expected target).
  uint64_t objects_detected = 0;        // The ATR's count, over every partial published.
  uint64_t detections_sent = 0;         // Detections carried by partial mosaics sent.
  uint64_t partials_adapted = 0;        // Sent smaller than configured to meet the link budget.
  uint64_t partials_over_budget = 0;    // Still late at their smallest (sent so anyway).
};

// How one ping was placed: by navigation or by correlation, and why (the per-frame
// record; offline runs write one JSON line of it per ping).
struct RegistrationRecord {
  uint64_t ping_id = 0;
  std::string method;         // nav_only | ncc | phase | auto: what the config asked.
  std::string mode;           // navigation | correlation: what placed this ping.
  bool attempted = false;     // A correlation was computed (there was mosaic to match).
  double shift_east_m = 0.0;  // The correlation's shift (whether used or not).
  double shift_north_m = 0.0;
  double peak = 0.0, distinctness = 0.0, texture = 0.0;  // As RegistrationResult.
  double offset_east_m = 0.0;  // Accumulated correction applied to navigation, after this ping.
  double offset_north_m = 0.0;
  std::string why;  // Why navigation was kept; empty when correlation placed it.
};

// One JSON object of a record (keys as the fields' names).
nlohmann::json RegistrationRecordJson(const RegistrationRecord& record);

class Vehicle {
 public:
  using Outbox = std::vector<std::vector<uint8_t>>;

  // `config` must have passed ValidateConfig.
  static Result<std::unique_ptr<Vehicle>> Create(const config::SubseaConfig& config);

  // Makes and mosaics the next ping at mission time `now_s`; appends what is to be sent
  // (partial mosaics when due, acks of commands this ping executed). False when the planned
  // pings are all done (the vehicle keeps answering commands).
  bool Ping(double now_s, Outbox* out);

  // Handles one Envelope's bytes from the link. Bad input is counted, logged and answered
  // with nothing; it never throws.
  void HandleMessage(std::span<const uint8_t> bytes, double now_s, Outbox* out);

  // What the link still holds to send, in bytes, as its owner measures it: replaces the link
  // budget's model of it (link_budget).
  void SetLinkBacklog(double now_s, uint64_t bytes);
  // The link budget's estimate of the bytes still queued at `now_s`.
  double link_backlog_bytes(double now_s) const;

  // A VehicleStatus envelope. `backlog_bytes` is what the link still has to send.
  std::vector<uint8_t> MakeStatus(double now_s, uint64_t backlog_bytes, uint32_t backlog_messages);

  bool mission_complete() const { return source_done_; }
  const VehicleCounters& counters() const { return counters_; }
  const TileMosaic& mosaic() const { return mosaic_; }
  // The simulator when it is the source (it can fly a GO BACK), else null.
  const sim::Simulator* simulator() const { return sim_; }
  // The mission's state and its GO BACKs.
  const MissionExecutor& executor() const { return executor_; }
  double ping_interval_s() const;
  double range_m() const { return range_m_; }
  double tilt_deg() const { return tilt_deg_; }
  // The navigation estimate of the last ping, in the local frame.
  Eigen::Vector2d position() const;
  // The position the last ping was mosaicked at: navigation plus the registration's correction.
  Eigen::Vector2d corrected_position() const { return last_pose_.head<2>() + offset_m_; }
  // How the last ping was placed, for logs and benches.
  const RegistrationRecord& last_registration() const { return last_record_; }
  // Whether the source's frames carry navigation (judged on the first frame).
  bool has_nav() const { return has_nav_; }
  double source_progress() const { return source_->Progress(); }

  // The vehicle's state, for ResumableVehicle's snapshot: all that the config and the source's
  // first frame do not decide (the source's progress, the navigation filter, the correction,
  // both mosaics, the partial being gathered, ids, acks, settings, counters); log rate limits
  // and caches are not kept. IoError or Corruption if a spilled tile cannot be read.
  Status SaveState(ByteWriter& w) const;
  // Restores SaveState's bytes into a vehicle just made by Create from the same config, before
  // its first ping. Corruption saying what does not decode or fit; the vehicle is then unusable.
  Status LoadState(ByteReader& r);
  const Status& source_status() const { return source_->status(); }

 private:
  Vehicle(const config::SubseaConfig& config, geo::LocalFrame frame,
          std::unique_ptr<FrameSource> source, sim::Simulator* sim, std::optional<SonarFrame> first,
          double cell_m);
  // The local pose (x, y, heading) a frame was taken from, through the navigation filter; the
  // origin heading north without nav.
  Eigen::Vector3d LocalPose(const SonarFrame& frame);
  void PublishPartial(double now_s, Outbox* out);
  // The link budget's model: `bytes` handed to the link at `now_s`.
  void NoteSent(double now_s, const Outbox& out, size_t first);
  // Encodes the partial to meet the link budget (or as configured without one).
  Status EncodeWithinBudget(const cv::Mat& values, const cv::Mat& alpha, const CellBox& box,
                            const std::vector<wire::Detection>& detections, double now_s,
                            wire::PartialMosaic* pm, std::string* note);
  // How partials are compressed: the config's codec and fill, at `quality`, on cells `scale`
  // times the mosaic's.
  PartialEncodeOptions EncodeOptions(int quality, int scale) const;
  // The ATR on `image` (a rendered mosaic): detections as wire messages (local and lat/lon),
  // best first, and whether one lies near an expected target (its broadside in view for
  // cylinders).
  // `sonar_en`: where the image was seen from (grid), for the shadow check and the broadside
  // constraint; empty when unknown.
  std::vector<wire::Detection> DetectOn(const AtrImage& image,
                                        std::span<const Eigen::Vector2d> sonar_en,
                                        bool* near_expected);
  // Correlates `raster` against the mosaic around it; true (with the correction in metres,
  // east and north) when the method says to use it.
  bool Register(const GridRaster& raster, Eigen::Vector2d* shift_m);
  void NoteNavigationStep(const Eigen::Vector2d& position);
  // The registration options from the mosaic config (the search radius as configured).
  RegistrationOptions MakeRegistrationOptions() const;
  // Places `frame` seen from `pose` (navigation plus the correction so far): registers it when
  // the method asks, updates the correction and the ping's record, and returns the frame
  // projected where it goes. With a patch, only the patch is projected to register, and the
  // frame once, at the corrected pose.
  GridRaster Place(const SonarFrame& frame, const SonarPose2d& pose);
  // The accumulated correction after this ping: `shift_m` (null if correlation did not place
  // it) taken in by the method's rules for the navigation `nav` came from.
  void UpdateCorrection(const std::optional<NavSample>& nav, const Eigen::Vector2d* shift_m);
  void HandleEnvelope(std::span<const uint8_t> bytes, double now_s, Outbox* out);
  // The partial policy afresh from config_.partials(), with `every_frames` when given.
  void RebuildPolicy(std::optional<uint32_t> every_frames = std::nullopt);
  void HandleCommand(const wire::Command& command, double now_s, Outbox* out);
  wire::CommandAck Decide(const wire::Command& command, double now_s, Outbox* out);
  void SendAck(const wire::CommandAck& ack, double now_s, Outbox* out);
  // Marks command `id`'s ack executed and sends it.
  void SendExecuted(uint64_t id, double now_s, Outbox* out);
  // The source is done: the last partial goes out, GO BACK is refused from now on.
  void FinishMission(double now_s, Outbox* out);
  std::vector<uint8_t> Envelope(wire::MessageKind kind, double now_s,
                                const google::protobuf::MessageLite& payload);
  wire::Pose CurrentPose(double now_s) const;

  config::SubseaConfig config_;
  geo::LocalFrame frame_;
  GridZone zone_;
  std::unique_ptr<FrameSource> source_;
  sim::Simulator* sim_;                // source_ when it is the simulator.
  MissionExecutor executor_;           // Steers sim_ when there is one; else refuses GO BACK.
  std::optional<SonarFrame> pending_;  // Read ahead at start to size the mosaic.
  uint64_t source_frames_read_ = 0;    // Frames taken from source_, the read-ahead one included.
  bool source_done_ = false;
  bool has_nav_ = true;
  std::optional<NavFilter> nav_filter_;
  enum class Method { kNavOnly, kNcc, kPhase, kAuto };
  Method method_ = Method::kNavOnly;
  bool ground_range_ = true;  // Project slant ranges to ground ranges from the nav's altitude.
  Eigen::Vector2d offset_m_{0, 0};  // Registration's accumulated correction (east, north).
  bool auto_correlating_ = false;   // kAuto's current mode.
  int auto_streak_ = 0;             // Pings the other way in a row (hysteresis).
  double backlog_bytes_ = 0;        // The link budget's model of the link's queue,
  double backlog_at_s_ = 0;         // at this time.
  bool dead_reckoning_ = false;     // This ping's navigation is not an absolute fix.
  bool jump_shift_ = false;         // This ping's shift is a DGPS jump (auto_jump_cells).
  bool holding_jump_ = false;       // The offset holds a jump's correction across pings,
  double jump_seen_s_ = 0;          // since this frame time.
  // The navigation's last position and smooth motion, to see it step (NoteNavigationStep).
  int nav_pings_ = 0;
  bool nav_stepped_ = false;
  Eigen::Vector2d last_nav_ = Eigen::Vector2d::Zero(), smooth_motion_ = Eigen::Vector2d::Zero();
  // The navigation's last step (east, north) and when it came (-1: none yet).
  Eigen::Vector2d nav_step_m_ = Eigen::Vector2d::Zero();
  double nav_step_s_ = -1;
  double frame_time_s_ = 0;  // This ping's frame time.
  RegistrationRecord last_record_;
  Eigen::Vector3d last_pose_{0, 0, 0};  // x, y, heading of the last ping.
  double range_m_ = 0.0;
  double tilt_deg_ = 0.0;
  FanCut cut_;
  FanProjector projector_;
  TileMosaic mosaic_;   // Everything so far (detail requests are cut from it).
  TileMosaic partial_;  // Frames since the last partial mosaic.
  uint64_t partial_first_frame_ = 0;
  double partial_start_s_ = 0.0;
  uint32_t partial_frames_ = 0;
  uint64_t partial_last_frame_ = 0;
  double partial_end_s_ = 0.0;
  PartialPolicy partial_policy_;
  bool policy_changed_ = false;  // SetPublishing changed every_frames: rebuild after this partial.
  std::vector<Eigen::Vector2d>
      partial_sonar_en_;                  // Sonar positions (grid) of the partial's frames.
  std::unique_ptr<Detector> detector_;    // Null when the ATR is off.
  std::vector<ExpectedTarget> expected_;  // Grid UTM.
  uint32_t send_threshold_ = 1;           // Objects in a partial to send it whole.
  GreyCodec codec_ = GreyCodec::kJpeg;    // What partials are sent as.
  uint32_t quality_ = 85;                 // The codec's quality (SetPublishing can change it).
  uint32_t next_detection_id_ = 1;
  uint64_t last_frame_ = 0;
  double last_frame_s_ = 0.0;
  uint64_t next_message_id_ = 1;
  uint64_t next_partial_id_ = 1;
  std::map<uint64_t, wire::CommandAck> acks_;  // Last ack per command id.
  std::vector<uint64_t> awaiting_next_ping_;   // Settings applied from the next ping.
  VehicleCounters counters_;
  LogLimiter refused_log_{10.0};  // Refused pings, in mission time.
  LogLimiter clipped_log_{10.0};
  // OK if `frame` is within the bounds of fls/common/limits.h and the mosaic's cell suits it.
  Status CheckPing(const SonarFrame& frame) const;
};

}  // namespace fls::subsea
