// A Vehicle that resumes its mission after a kill (docs/mission.md "Restarts"). With a state
// directory, every input that changes the vehicle (a ping that made messages or was given the
// link's backlog, each message from the link, each status made) is recorded in
// STATE_DIR/mission.log before any message it made goes to the link. A restarted fls-subsea
// with the same config and state directory makes a new Vehicle and runs the same inputs again
// with their messages held back: the simulator and the recordings are deterministic, so this
// rebuilds every state the killed one had (navigation filter, the whole mission's mosaic,
// registration, ATR and detection ids, the executor and the simulator's detours, command
// acks, message and partial ids). Then the mission continues live. Pings that made nothing are
// not recorded: after the last record they are simply made again, with the same result.
//
// Exactly once across a kill, at any moment. A step goes:
//   1. the vehicle makes it (in memory only);
//   2. its record is written (fsync) naming each message by a digest;
//   3. the owner hands the messages to the link, whose journal keeps each (fsync);
//   4. Handed() writes a "handed" record (fsync).
// Killed before 2: the step is made again live, the same. Killed after 4: the replay holds all
// its messages back (the link has them, or the far end has confirmed them). Killed between 2
// and 4, nothing ran but the hand-over itself, so no message of the step can have been
// confirmed yet: the ones the link's journal holds as pending were handed (the link sends
// them), the others were not, and TakeUnsent() gives those to hand now. Statuses are never
// sent again: they are of their moment, and a fresh one follows. (The link without a modem,
// "frames" mode, records a message done as soon as it is written to the socket: a kill in that
// window sends those messages again; the vessel drops a partial mosaic it already has by id.)
//
// Pings are on a fixed schedule in mission time: ping k at k x ping_interval_s, and that is
// the time the vehicle is given for it, so its partials' times do not depend on when the
// timer fired. Mission time continues across a restart from the last record
// (mission_time_s()): time while the process was down does not count; the simulated vehicle
// waits where its pings stopped, and a recording resumes at the ping after.
//
// The replay checks each step's messages against the digests recorded: a different build, a
// different input file or a config that differs in what shapes the mission is refused with
// the reason (the header holds MissionConfigOf(config)), never resumed into different output.
//
// Snapshots (snapshot_interval_s): every so often, between steps and with the last step's
// messages handed, the whole vehicle is written to STATE_DIR/mission.snapshot
// (mission_snapshot.h), naming how many of the log's steps it follows. Open restores it and
// replays only the steps after, checked against their digests as above, so a restart costs
// the steps since the last snapshot, not the whole mission. A snapshot that cannot be read, of
// another config or build, or ahead of the log is set aside with the reason and the whole log
// is replayed: the log is the record, the snapshot only a shortcut.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "fls/common/log.h"
#include "fls/common/status.h"
#include "fls/proto/config.pb.h"
#include "fls/subsea/mission_log.h"
#include "fls/subsea/vehicle.h"

namespace fls::subsea {

// The envelopes the link's journal in `state_dir` (outgoing.journal) still holds as pending, as
// they were handed to LinkClient::Send. Empty when there is none; IoError or Corruption naming
// the file if it cannot be read. Read it before the link opens the journal.
Result<std::vector<std::vector<uint8_t>>> LinkJournalPending(const std::string& state_dir);

// What Open found and did.
struct ResumeReport {
  uint64_t steps = 0;           // Records replayed.
  uint64_t pings = 0;           // Pings made again.
  double mission_time_s = 0.0;  // Where the mission clock continues.
  size_t unsent = 0;            // Messages of the last step the link's journal did not hold.
  size_t held_back = 0;         // Messages made again and not sent (the link had them).
  double wall_s = 0.0;          // The fast-forward's wall time.
  std::string note;             // The log's torn tail, if any.
  // Why the log was given up during the mission (a full disk), "" while it is kept.
  std::string log_cut;
  bool from_snapshot = false;  // The vehicle was restored from mission.snapshot,
  uint64_t snapshot_steps = 0;  // which follows this many steps of the log (not replayed).
  double snapshot_wall_s = 0.0;  // Reading and restoring it (in wall_s).
  std::string snapshot_note;  // Why a snapshot there was not used, "" otherwise.
};

// The snapshots written during this run.
struct SnapshotStats {
  uint64_t written = 0;
  uint64_t failed = 0;      // Could not be made or written (the log still holds everything).
  uint64_t last_bytes = 0;  // The file's size.
  double last_wall_s = 0.0;  // Making and writing the last one.
  double max_wall_s = 0.0;
  double total_wall_s = 0.0;
  std::string last_error;
};

class ResumableVehicle {
 public:
  using Outbox = Vehicle::Outbox;

  // A vehicle for `config` (which must have passed ValidateConfig). With config.state_dir():
  // opens (creating) STATE_DIR/mission.log and replays it; `link_pending` is what the link's
  // journal holds (LinkJournalPending). Errors name the file: IoError; Corruption for a damaged
  // log or a replay that differs from it; InvalidArgument for a log of another mission (naming
  // the config fields that differ). Without a state directory nothing is kept.
  static Result<std::unique_ptr<ResumableVehicle>> Open(
      const config::SubseaConfig& config, std::span<const std::vector<uint8_t>> link_pending);
  ResumableVehicle(const ResumableVehicle&) = delete;
  ResumableVehicle& operator=(const ResumableVehicle&) = delete;

  // The next ping, at next_ping_s(). `link_backlog_bytes`: the link's own measure of its queue,
  // which replaces the link budget's model of it when larger (Vehicle::SetLinkBacklog). Appends
  // the messages to hand to the link, then call Handed(). False when the planned pings are
  // done. When the log cannot record the step (a full disk) the mission goes on without it
  // (GoOnWithoutLog); IoError only when it can neither record nor mark the log, and then
  // nothing is appended and the vehicle must stop (a restart could not tell what it sent).
  Result<bool> Ping(std::optional<uint64_t> link_backlog_bytes, Outbox* out);
  // An Envelope from the link (Vehicle::HandleMessage), as Ping for the rest.
  Status HandleMessage(std::span<const uint8_t> bytes, double now_s, Outbox* out);
  // A VehicleStatus envelope (Vehicle::MakeStatus), appended to `out`.
  Status MakeStatus(double now_s, uint64_t backlog_bytes, uint32_t backlog_messages, Outbox* out);
  // The messages of the last step (or TakeUnsent()) are with the link. IoError as Ping.
  Status Handed();

  // After Open: the last step's messages that the link's journal did not hold, to hand to the
  // link first (then Handed()). Empty after the first call.
  Outbox TakeUnsent() { return std::exchange(unsent_, {}); }

  const Vehicle& vehicle() const { return *vehicle_; }
  // Pings made so far (the next one's index) and the next one's time.
  uint64_t pings() const { return pings_; }
  double next_ping_s() const;
  // The mission time of the latest step (after Open: where the clock continues).
  double mission_time_s() const { return mission_time_s_; }
  const ResumeReport& resume_report() const { return report_; }
  const SnapshotStats& snapshot_stats() const { return snapshot_stats_; }
  // Whether steps are recorded (a state directory was given).
  bool durable() const { return log_ != nullptr; }

 private:
  ResumableVehicle(std::unique_ptr<Vehicle> vehicle, std::unique_ptr<MissionLog> log)
      : vehicle_(std::move(vehicle)), log_(std::move(log)) {}
  // Runs the log's steps from `first` on again; the last step's messages go to `last`.
  Status Replay(const std::vector<MissionStep>& steps, size_t first, Outbox* last);
  // Restores the vehicle from STATE_DIR/mission.snapshot if there is a usable one: the log's
  // steps it follows (0 with report_.snapshot_note saying why when one was set aside). An error
  // only if a fresh vehicle cannot be made after a failed restore.
  Result<uint64_t> RestoreSnapshot(const config::SubseaConfig& config);
  // Writes a snapshot when one is due (between steps, the last one handed).
  void MaybeSnapshot();
  // Makes `step` on the vehicle (a ping at its index, with its backlog when set).
  bool Make(const MissionStep& step, Outbox* out);
  // Records `step` with the digests of `made` (a ping without either is not recorded).
  Status Record(MissionStep step, const Outbox& made);
  // The log could not be appended to (`why`): it is renamed mission.log.cut, so that no
  // restart resumes from it, and the mission goes on without it. An error only if the rename
  // fails too.
  Status GoOnWithoutLog(const Status& why);

  std::unique_ptr<Vehicle> vehicle_;
  std::unique_ptr<MissionLog> log_;  // Null without a state directory.
  uint64_t pings_ = 0;
  double mission_time_s_ = 0.0;
  bool unhanded_ = false;  // The last step recorded made messages not yet marked handed.
  Outbox unsent_;
  ResumeReport report_;
  std::string snapshot_path_;        // Empty without a state directory.
  double snapshot_interval_s_ = 0.0;  // 0: none.
  double last_snapshot_s_ = 0.0;      // Mission time of the last one (or the restore).
  uint64_t last_snapshot_steps_ = 0;
  uint64_t last_snapshot_pings_ = 0;
  SnapshotStats snapshot_stats_;
  std::vector<uint8_t> snapshot_buffer_;  // The last state's bytes, for their capacity.
  LogLimiter snapshot_log_{60.0};
};

}  // namespace fls::subsea
