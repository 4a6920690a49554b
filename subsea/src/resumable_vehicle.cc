#include "fls/subsea/resumable_vehicle.h"

#include <google/protobuf/util/message_differencer.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "fls/common/byte_codec.h"
#include "fls/common/files.h"
#include "fls/common/link/queue_journal.h"
#include "fls/common/log.h"
#include "fls/subsea/mission_snapshot.h"

namespace fls::subsea {
namespace {

// The link transport's journal in its state directory (common/link/transport.cc).
constexpr const char* kLinkJournal = "/outgoing.journal";
constexpr const char* kMissionLog = "/mission.log";
constexpr const char* kSnapshot = "/mission.snapshot";
// A mission log that could not be appended to (a full disk), renamed so that no restart
// resumes from it.
constexpr const char* kCutMissionLog = "/mission.log.cut";
constexpr const char* kDiffers =
    ": the replay differs from the mission that wrote the log (another build or input file?); "
    "move the state directory away to start the mission afresh";

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.10g", v);
  return buf;
}

const char* KindName(MissionStep::Kind kind) {
  switch (kind) {
    case MissionStep::Kind::kPing:
      return "ping";
    case MissionStep::Kind::kMessage:
      return "message";
    case MissionStep::Kind::kStatus:
      return "status";
  }
  return "?";
}

std::string Sizes(const ResumableVehicle::Outbox& made) {
  std::string s;
  for (const auto& m : made) s += (s.empty() ? "" : ", ") + std::to_string(m.size());
  return "[" + s + "]";
}

std::string Sizes(const std::vector<MessageDigest>& recorded) {
  std::string s;
  for (const auto& d : recorded) s += (s.empty() ? "" : ", ") + std::to_string(d.bytes);
  return "[" + s + "]";
}

// The messages the vehicle makes while it replays were logged by the run that made them.
class QuietLogging {
 public:
  QuietLogging() : was_(spdlog::default_logger()->level()) {
    if (was_ < spdlog::level::err) spdlog::default_logger()->set_level(spdlog::level::err);
  }
  ~QuietLogging() { spdlog::default_logger()->set_level(was_); }
  QuietLogging(const QuietLogging&) = delete;
  QuietLogging& operator=(const QuietLogging&) = delete;

 private:
  spdlog::level::level_enum was_;
};

// The fields of `logged` and `now` that differ, for a person ("modified: sim.seed: 1 -> 2").
std::string ConfigDifferences(const config::SubseaConfig& logged, const config::SubseaConfig& now) {
  std::string report;
  google::protobuf::util::MessageDifferencer d;
  // An unset field is its default: `--seed 1` is the mission without it.
  d.set_message_field_comparison(google::protobuf::util::MessageDifferencer::EQUIVALENT);
  d.ReportDifferencesToString(&report);
  if (d.Compare(logged, now)) return "";
  std::replace(report.begin(), report.end(), '\n', ';');
  while (!report.empty() && (report.back() == ';' || report.back() == ' ')) report.pop_back();
  return report.empty() ? "they differ" : report;
}

}  // namespace

Result<std::vector<std::vector<uint8_t>>> LinkJournalPending(const std::string& state_dir) {
  auto replay = link::QueueJournal::Replay(state_dir + kLinkJournal);
  if (!replay.ok()) return replay.status();
  std::vector<std::vector<uint8_t>> pending;
  pending.reserve(replay->pending.size());
  for (link::JournaledMessage& j : replay->pending) pending.push_back(std::move(j.message.bytes));
  return pending;
}

Result<std::unique_ptr<ResumableVehicle>> ResumableVehicle::Open(
    const config::SubseaConfig& config, std::span<const std::vector<uint8_t>> link_pending) {
  const std::string& dir = config.state_dir();
  if (dir.empty()) {
    auto created = Vehicle::Create(config);
    if (!created.ok()) return created.status();
    return std::unique_ptr<ResumableVehicle>(
        new ResumableVehicle(std::move(created).value(), nullptr));
  }
  // The log first: a log of another mission, or a damaged one, is refused before the source
  // is opened.
  if (Status s = EnsureDirectory(dir); !s.ok()) return s;
  if (std::error_code ec; std::filesystem::exists(dir + kCutMissionLog, ec)) {
    return Status::Corruption(
        dir + kCutMissionLog +
        ": the mission log was cut short when the state disk filled, and the mission went on "
        "without it; it cannot be resumed (what was sent after the cut is not on record). Move "
        "the state directory away to start the mission afresh");
  }
  auto log = MissionLog::Open(dir + kMissionLog);
  if (!log.ok()) return log.status();
  const config::SubseaConfig mission = MissionConfigOf(config);
  if ((*log)->mission()) {
    config::SubseaConfig logged;
    if (!logged.ParseFromString(*(*log)->mission())) {
      return Status::Corruption((*log)->path() +
                                ": its header's config does not parse; move the state directory "
                                "away to start the mission afresh");
    }
    if (const std::string diff = ConfigDifferences(logged, mission); !diff.empty()) {
      return Status::InvalidArgument((*log)->path() +
                                     ": the mission in it ran with another config (" + diff +
                                     "): restart with the same config, or give another state "
                                     "directory to start a new mission");
    }
  }
  auto created = Vehicle::Create(config);
  if (!created.ok()) return created.status();
  if (!(*log)->mission()) {
    if (Status s = (*log)->AppendHeader(mission.SerializeAsString()); !s.ok()) return s;
  }
  auto v = std::unique_ptr<ResumableVehicle>(
      new ResumableVehicle(std::move(created).value(), std::move(log).value()));
  v->snapshot_path_ = dir + kSnapshot;
  v->snapshot_interval_s_ = config.snapshot_interval_s();
  const auto start = std::chrono::steady_clock::now();
  const std::vector<MissionStep>& steps = v->log_->steps();
  Outbox last;
  {
    QuietLogging quiet;
    auto first = v->RestoreSnapshot(config);
    if (!first.ok()) return first.status();
    if (Status s = v->Replay(steps, *first, &last); !s.ok()) return s;
  }
  if (!steps.empty() && !v->log_->last_step_handed() &&
      steps.back().kind != MissionStep::Kind::kStatus && !last.empty()) {
    // Killed while the step's messages went to the link: those its journal holds were handed.
    for (auto& m : last) {
      if (std::find(link_pending.begin(), link_pending.end(), m) == link_pending.end()) {
        v->unsent_.push_back(std::move(m));
      }
    }
    v->unhanded_ = true;
  }
  v->log_->ReleaseSteps();
  v->report_.unsent = v->unsent_.size();
  v->report_.held_back -= v->report_.unsent;
  v->report_.mission_time_s = v->mission_time_s_;
  v->report_.note = v->log_->replay_note();
  v->report_.wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return v;
}

double ResumableVehicle::next_ping_s() const {
  return static_cast<double>(pings_) * vehicle_->ping_interval_s();
}

bool ResumableVehicle::Make(const MissionStep& step, Outbox* out) {
  switch (step.kind) {
    case MissionStep::Kind::kPing: {
      const double now_s = next_ping_s();
      if (step.set_backlog_bytes) vehicle_->SetLinkBacklog(now_s, *step.set_backlog_bytes);
      const bool pinged = vehicle_->Ping(now_s, out);
      ++pings_;
      return pinged;
    }
    case MissionStep::Kind::kMessage:
      vehicle_->HandleMessage(step.message, step.now_s, out);
      return true;
    case MissionStep::Kind::kStatus:
      out->push_back(vehicle_->MakeStatus(step.now_s, step.status_backlog_bytes,
                                          step.status_backlog_messages));
      return true;
  }
  return false;
}

Result<uint64_t> ResumableVehicle::RestoreSnapshot(const config::SubseaConfig& config) {
  std::error_code ec;
  if (!std::filesystem::exists(snapshot_path_, ec)) return uint64_t{0};
  const auto start = std::chrono::steady_clock::now();
  auto set_aside = [&](const std::string& why) {
    report_.snapshot_note =
        snapshot_path_ + ": " + why + "; the whole mission log is replayed instead";
    return uint64_t{0};
  };
  auto bytes = ReadFileBytes(snapshot_path_);
  if (!bytes.ok()) return set_aside(bytes.status().message());
  // The mosaic's cap, and the partial's (4 x 16 M cells of 8 bytes) and the rest within 1 GiB.
  const uint64_t max_body = (uint64_t{config.mosaic().max_mosaic_mb() > 0
                                          ? config.mosaic().max_mosaic_mb()
                                          : 64u << 10} +
                             1024)
                            << 20;
  auto snap = DecodeMissionSnapshot(*bytes, max_body);
  if (!snap.ok()) return set_aside(snap.status().message());
  if (!log_->mission() || snap->mission != *log_->mission()) {
    return set_aside("it was made for another mission's config than the log's");
  }
  if (snap->steps > log_->step_count()) {
    return set_aside("it follows " + std::to_string(snap->steps) + " steps, the log holds " +
                     std::to_string(log_->step_count()));
  }
  ByteReader r(snap->vehicle);
  if (Status s = vehicle_->LoadState(r); !s.ok()) {
    // The vehicle may be half restored: a fresh one replays the whole log.
    auto fresh = Vehicle::Create(config);
    if (!fresh.ok()) return fresh.status();
    vehicle_ = std::move(fresh).value();
    return set_aside(s.message());
  }
  pings_ = snap->pings;
  mission_time_s_ = snap->mission_time_s;
  last_snapshot_s_ = next_ping_s();
  last_snapshot_steps_ = snap->steps;
  last_snapshot_pings_ = snap->pings;
  report_.from_snapshot = true;
  report_.snapshot_steps = snap->steps;
  report_.snapshot_wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return snap->steps;
}

void ResumableVehicle::MaybeSnapshot() {
  if (!log_ || unhanded_ || !(snapshot_interval_s_ > 0)) return;
  const double now_s = next_ping_s();
  if (now_s - last_snapshot_s_ < snapshot_interval_s_) return;
  if (log_->step_count() == last_snapshot_steps_ && pings_ == last_snapshot_pings_) return;
  // A failed one is tried again an interval later, not at every ping.
  last_snapshot_s_ = now_s;
  const auto start = std::chrono::steady_clock::now();
  MissionSnapshot snap;
  snap.steps = log_->step_count();
  snap.pings = pings_;
  snap.mission_time_s = mission_time_s_;
  snap.mission = log_->mission().value_or("");
  ByteWriter w(std::move(snapshot_buffer_));
  Status s = vehicle_->SaveState(w);
  size_t file_bytes = 0;
  if (s.ok()) {
    snap.vehicle = w.Take();
    auto bytes = EncodeMissionSnapshot(snap);
    s = bytes.ok() ? WriteFileDurable(snapshot_path_, *bytes) : bytes.status();
    if (bytes.ok()) file_bytes = bytes->size();
  }
  snapshot_buffer_ = snap.vehicle.empty() ? w.Take() : std::move(snap.vehicle);
  SnapshotStats& st = snapshot_stats_;
  if (!s.ok()) {
    ++st.failed;
    st.last_error = s.message();
    if (uint64_t held = 0; snapshot_log_.Allow(now_s, &held)) {
      spdlog::warn("mission snapshot not written ({}); a restart replays the mission log from the "
                   "last good one{}",
                   s.message(), SuppressedNote(held));
    }
    return;
  }
  last_snapshot_steps_ = snap.steps;
  last_snapshot_pings_ = snap.pings;
  ++st.written;
  st.last_bytes = file_bytes;
  st.last_wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  st.max_wall_s = std::max(st.max_wall_s, st.last_wall_s);
  st.total_wall_s += st.last_wall_s;
}

Status ResumableVehicle::Replay(const std::vector<MissionStep>& steps, size_t first,
                                Outbox* last) {
  for (size_t i = first; i < steps.size(); ++i) {
    const MissionStep& s = steps[i];
    const std::string where = log_->path() + ": step " + std::to_string(i) + " (" +
                              KindName(s.kind) + ", " + std::to_string(s.pings) +
                              " pings before it, at " + Num(s.now_s) + " s)";
    if (s.pings < pings_) {
      return Status::Corruption(where + ": the pings go back from " + std::to_string(pings_) +
                                "; move the state directory away to start the mission afresh");
    }
    // The pings between records made nothing: make them again, checking that they still do not.
    while (pings_ < s.pings) {
      if (vehicle_->mission_complete()) {
        return Status::Corruption(where + ": the mission is complete after " +
                                  std::to_string(pings_) + " pings" + kDiffers);
      }
      MissionStep ping;
      Outbox made;
      Make(ping, &made);
      ++report_.pings;
      if (!made.empty()) {
        return Status::Corruption(where + ": ping " + std::to_string(pings_ - 1) + " made " +
                                  std::to_string(made.size()) +
                                  " messages that the mission did not record" + kDiffers);
      }
    }
    if (s.kind == MissionStep::Kind::kPing) {
      if (vehicle_->mission_complete()) {
        return Status::Corruption(where + ": the mission is complete after " +
                                  std::to_string(pings_) + " pings" + kDiffers);
      }
      if (s.now_s != next_ping_s()) {
        return Status::Corruption(where + ": its time is not ping " + std::to_string(pings_) +
                                  "'s on the schedule, " + Num(next_ping_s()) + " s" + kDiffers);
      }
      ++report_.pings;
    }
    Outbox made;
    Make(s, &made);
    bool same = made.size() == s.outputs.size();
    for (size_t j = 0; same && j < made.size(); ++j) same = DigestOf(made[j]) == s.outputs[j];
    if (!same) {
      return Status::Corruption(where + ": the replay made messages of " + Sizes(made) +
                                " bytes where the mission made " + Sizes(s.outputs) + kDiffers);
    }
    mission_time_s_ = std::max(mission_time_s_, s.now_s);
    ++report_.steps;
    report_.held_back += made.size();
    if (i + 1 == steps.size()) *last = std::move(made);
  }
  return Status::Ok();
}

Status ResumableVehicle::Record(MissionStep step, const Outbox& made) {
  mission_time_s_ = std::max(mission_time_s_, step.now_s);
  if (!log_) return Status::Ok();
  // A ping that made nothing is made again the same after a restart: no need to keep it.
  if (step.kind == MissionStep::Kind::kPing && made.empty() && !step.set_backlog_bytes) {
    return Status::Ok();
  }
  // The owner hands each step's messages to the link before it asks for the next step.
  if (Status s = Handed(); !s.ok()) return s;
  if (!log_) return Status::Ok();  // Handed() found the disk full.
  for (const auto& m : made) step.outputs.push_back(DigestOf(m));
  if (Status s = log_->AppendStep(step); !s.ok()) return GoOnWithoutLog(s);
  unhanded_ = !made.empty() && step.kind != MissionStep::Kind::kStatus;
  return Status::Ok();
}

Status ResumableVehicle::Handed() {
  if (!log_ || !unhanded_) return Status::Ok();
  if (Status s = log_->AppendHanded(); !s.ok()) return GoOnWithoutLog(s);
  unhanded_ = false;
  return Status::Ok();
}

Status ResumableVehicle::GoOnWithoutLog(const Status& why) {
  const std::string path = log_->path();
  const std::string cut = path + ".cut";
  // A restart must not resume from a log that ends before what was sent: renamed (which
  // needs no free space), it is refused with the reason instead.
  std::error_code ec;
  std::filesystem::rename(path, cut, ec);
  if (ec) {
    // Neither recorded nor marked: stopping is the only way not to resume wrongly later.
    return why.WithContext("the mission log cannot be appended to nor renamed to " + cut + " (" +
                           ec.message() + ")");
  }
  log_.reset();
  unhanded_ = false;
  report_.log_cut = why.message();
  spdlog::error(
      "{}; the mission goes on WITHOUT its log, renamed {}: a restart from now cannot resume "
      "the mission (it will say so) until the state directory is moved away",
      why.message(), cut);
  return Status::Ok();
}

Result<bool> ResumableVehicle::Ping(std::optional<uint64_t> link_backlog_bytes, Outbox* out) {
  if (vehicle_->mission_complete()) return false;
  MaybeSnapshot();
  MissionStep step;
  step.kind = MissionStep::Kind::kPing;
  step.pings = pings_;
  step.now_s = next_ping_s();
  if (link_backlog_bytes &&
      static_cast<double>(*link_backlog_bytes) > vehicle_->link_backlog_bytes(step.now_s)) {
    step.set_backlog_bytes = link_backlog_bytes;
  }
  Outbox made;
  const bool pinged = Make(step, &made);
  if (Status s = Record(std::move(step), made); !s.ok()) return s;
  for (auto& m : made) out->push_back(std::move(m));
  return pinged;
}

Status ResumableVehicle::HandleMessage(std::span<const uint8_t> bytes, double now_s, Outbox* out) {
  MissionStep step;
  step.kind = MissionStep::Kind::kMessage;
  step.pings = pings_;
  step.now_s = now_s;
  step.message.assign(bytes.begin(), bytes.end());
  Outbox made;
  Make(step, &made);
  if (Status s = Record(std::move(step), made); !s.ok()) return s;
  for (auto& m : made) out->push_back(std::move(m));
  return Status::Ok();
}

Status ResumableVehicle::MakeStatus(double now_s, uint64_t backlog_bytes, uint32_t backlog_messages,
                                    Outbox* out) {
  MissionStep step;
  step.kind = MissionStep::Kind::kStatus;
  step.pings = pings_;
  step.now_s = now_s;
  step.status_backlog_bytes = backlog_bytes;
  step.status_backlog_messages = backlog_messages;
  Outbox made;
  Make(step, &made);
  if (Status s = Record(std::move(step), made); !s.ok()) return s;
  for (auto& m : made) out->push_back(std::move(m));
  return Status::Ok();
}

}  // namespace fls::subsea
