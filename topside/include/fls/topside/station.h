// The vessel's logic without sockets or timers: partial mosaics into the global mosaic,
// statuses and acks recorded, commands sent and resent. TopsideApp drives it; tests drive it
// directly. What it wants sent comes back as Envelope bytes.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "fls/common/append_log.h"
#include "fls/common/log.h"
#include "fls/common/status.h"
#include "fls/proto/config.pb.h"
#include "fls/proto/wire.pb.h"
#include "fls/topside/command_tracker.h"
#include "fls/topside/global_mosaic.h"

namespace fls::topside {

// Checks a config before start; the message names the field.
Status ValidateConfig(const config::TopsideConfig& config);

// Parses text-format commands: each string of `config.command` and the file
// `config.commands_file`; errors name the string or file, line and column.
Result<std::vector<wire::Command>> LoadCommands(const config::TopsideConfig& config);

struct StationCounters {
  uint64_t partial_mosaics_received = 0;  // Distinct partials blended.
  uint64_t partial_mosaics_duplicate = 0;
  uint64_t partial_mosaics_bad = 0;
  // Distinct partials refused before decoding: outside the operating area, or too large.
  uint64_t partial_mosaics_refused = 0;
  uint64_t detail_mosaics_received = 0;
  uint64_t partial_summaries_received = 0;  // Partials the vehicle summarised instead of sending.
  uint64_t statuses_received = 0;
  uint64_t acks_received = 0;
  uint64_t messages_bad = 0;
  uint64_t bytes_received = 0;
  uint64_t messages_restored = 0;  // Replayed from the received-messages log at start.
  uint64_t log_errors = 0;         // Messages the log could not keep (a full disk), not used.
};

class Station {
 public:
  using Outbox = std::vector<std::vector<uint8_t>>;

  static Result<std::unique_ptr<Station>> Create(const config::TopsideConfig& config);

  // Handles one Envelope's bytes from the link; bad input is counted and logged, never thrown.
  // With a log (OpenLog), a message is used only once the log holds it: IoError when it could
  // not be appended (a full disk), and then nothing of it is used, so the caller must not
  // acknowledge it (LinkClient::RefuseDelivery) and the vehicle sends it again.
  Status HandleMessage(std::span<const uint8_t> bytes, double now_s, Outbox* out);

  // Keeps every message received from now on in the append-only log at `path` (created if
  // missing), after replaying what it already holds, so a restarted station has its global
  // mosaic, detections, summaries, track and command answers back. IoError naming the file.
  Status OpenLog(const std::string& path);

  // Keeps the commands added with AddCommand in the append-only log at `path`, after adding
  // back those it holds (with their ids), so a restarted station still tracks them. Call after
  // Create and before OpenLog, so the answers replayed find their commands.
  Status OpenCommandLog(const std::string& path);

  // Queues a command from the operator (the console): its id is the next free one. Errors: the
  // tracker's (no action), or the command log's (IoError naming the file; nothing queued).
  Result<uint64_t> AddCommand(wire::Command command);

  // Sends due commands (first sends once a vehicle has been heard, resends when unanswered).
  void Tick(double now_s, Outbox* out);

  // The vehicle said its mission is complete, every partial mosaic it sent is in, refused (out
  // of bounds) or lost (its link gave it up: VehicleStatus.partials_given_up), and every
  // command has an answer.
  bool Complete() const;
  // The partial mosaics the vehicle's link gave up and that never arrived, by id.
  const std::set<uint64_t>& partials_lost() const { return partials_lost_; }

  // Writes into `dir` the GIS exports (docs/gis.md): detections.geojson and track.geojson,
  // and once a partial is in, global_mosaic.png + .pgw, global_mosaic.tif (GeoTIFF, the UTM
  // zone's EPSG code inside) and global_mosaic.kml (a GroundOverlay of the PNG). Each file is
  // replaced atomically; errors name the file.
  Status Export(const std::string& dir) const;

  nlohmann::json StatsJson() const;
  // The ATR's detections received so far, by id, and the last summaries (at most 1,000).
  const std::map<uint32_t, wire::Detection>& detections() const { return detections_; }
  const std::deque<wire::PartialSummary>& summaries() const { return summaries_; }
  const StationCounters& counters() const { return counters_; }
  const CommandTracker& commands() const { return commands_; }
  const GlobalMosaic& mosaic() const { return mosaic_; }
  const std::optional<wire::VehicleStatus>& last_status() const { return last_status_; }
  // The vehicle's poses heard (statuses and partials' poses), in time order, bounded.
  const std::vector<wire::Pose>& track() const { return track_; }
  // The first pose heard (with a fix), and the mission time the vehicle was last heard (not
  // set by a replayed log).
  const std::optional<wire::Pose>& first_pose() const { return first_pose_; }
  std::optional<double> last_heard_s() const { return last_heard_s_; }
  // Mission time from the making of the last message received to its arrival (queueing on
  // the vehicle and the link's delay together).
  std::optional<double> last_message_age_s() const { return last_message_age_s_; }
  static constexpr size_t kMaxTrackPoints = 100000;

 private:
  explicit Station(const config::TopsideConfig& config);
  // A status's given-up partials that are not in are marked lost (once each).
  void NoteGivenUp(const wire::VehicleStatus& status);

  config::TopsideConfig config_;
  GlobalMosaic mosaic_;
  CommandTracker commands_;
  std::map<uint32_t, wire::Detection> detections_;
  std::deque<wire::PartialSummary> summaries_;
  StationCounters counters_;
  std::optional<uint32_t> vehicle_id_;  // The vehicle heard first; commands go to it.
  std::optional<wire::VehicleStatus> last_status_;
  std::set<uint64_t> partials_in_;    // Ids of the partial mosaics blended.
  std::set<uint64_t> partials_lost_;  // Given up by the vehicle's link, and not in.
  std::vector<wire::Pose> track_;     // By timestamp.
  std::unique_ptr<AppendLog> log_;
  std::unique_ptr<AppendLog> command_log_;
  std::optional<wire::Pose> first_pose_;
  std::optional<double> last_heard_s_;
  std::optional<double> last_message_age_s_;
  // The scripted GO BACK to the first detection (config go_back_first_detection_radius_m).
  bool first_detection_go_back_done_ = false;
  void MaybeGoBackToFirstDetection(const wire::Detection& detection);
  bool replaying_ = false;
  void NoteTrack(const wire::Pose& pose);
  // The operating area's centre (UTM of the global mosaic's zone) once the first partial is in.
  std::optional<Eigen::Vector2d> area_centre_;
  std::set<std::pair<uint32_t, uint64_t>> refused_partials_;  // (vehicle, partial id).
  LogLimiter refused_log_{10.0};
  LogLimiter log_error_log_{10.0};
  // The operating area's centre this partial is checked against if it is within the bounds of
  // fls/common/limits.h and the operating area; else why not, naming the partial.
  Result<Eigen::Vector2d> CheckPartialPlace(const wire::PartialMosaic& partial) const;
  uint64_t next_message_id_ = 1;
};

}  // namespace fls::topside
