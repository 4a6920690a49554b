// Vehicle::SaveState and LoadState: the vehicle's state as bytes, for ResumableVehicle's
// snapshot. The fields go in the order of the members they come from; a field added to the
// vehicle that changes as the mission goes must be added here too (the snapshot tests make a
// restored vehicle run on beside the original and compare every message).
#include <array>

#include "fls/common/byte_codec.h"
#include "fls/sim/simulator.h"
#include "fls/subsea/vehicle.h"

namespace fls::subsea {
namespace {

constexpr std::array kCounters = {
    &VehicleCounters::frames_processed,       &VehicleCounters::frames_refused,
    &VehicleCounters::frames_clipped,         &VehicleCounters::partial_mosaics_sent,
    &VehicleCounters::partial_bytes_sent,     &VehicleCounters::messages_sent,
    &VehicleCounters::commands_received,      &VehicleCounters::commands_duplicate,
    &VehicleCounters::commands_accepted,      &VehicleCounters::commands_rejected,
    &VehicleCounters::commands_executed,      &VehicleCounters::messages_bad,
    &VehicleCounters::messages_ignored,       &VehicleCounters::nav_repaired,
    &VehicleCounters::registered,             &VehicleCounters::registration_skipped,
    &VehicleCounters::partial_summaries_sent, &VehicleCounters::objects_detected,
    &VehicleCounters::detections_sent,        &VehicleCounters::partials_adapted,
    &VehicleCounters::partials_over_budget,
};
static_assert(sizeof(VehicleCounters) == kCounters.size() * sizeof(uint64_t),
              "a counter was added to VehicleCounters: add it to kCounters");

// What drives the pings: the simulator's state, or how far into the recording the vehicle is.
enum class SourceKind : uint8_t { kSimulator = 1, kRecording = 2 };

void Put(ByteWriter& w, const Eigen::Vector2d& v) {
  w.F64(v.x());
  w.F64(v.y());
}

bool Get(ByteReader& r, Eigen::Vector2d* v, const char* what) {
  return r.F64(&v->x(), what) && r.F64(&v->y(), what);
}

void Put(ByteWriter& w, const RegistrationRecord& rec) {
  w.U64(rec.ping_id);
  w.String(rec.method);
  w.String(rec.mode);
  w.Bool(rec.attempted);
  for (double v : {rec.shift_east_m, rec.shift_north_m, rec.peak, rec.distinctness, rec.texture,
                   rec.offset_east_m, rec.offset_north_m}) {
    w.F64(v);
  }
  w.String(rec.why);
}

bool Get(ByteReader& r, RegistrationRecord* rec) {
  r.U64(&rec->ping_id, "registration ping");
  r.String(&rec->method, "registration method");
  r.String(&rec->mode, "registration mode");
  r.Bool(&rec->attempted, "registration attempted");
  for (double* v : {&rec->shift_east_m, &rec->shift_north_m, &rec->peak, &rec->distinctness,
                    &rec->texture, &rec->offset_east_m, &rec->offset_north_m}) {
    r.F64(v, "registration record");
  }
  r.String(&rec->why, "registration why");
  return r.ok();
}

Status Refused(const ByteReader& r) {
  return Status::Corruption("the vehicle's state does not decode: " + r.error());
}

}  // namespace

Status Vehicle::SaveState(ByteWriter& w) const {
  if (sim_) {
    w.U8(static_cast<uint8_t>(SourceKind::kSimulator));
    sim_->SaveState(w);
  } else {
    w.U8(static_cast<uint8_t>(SourceKind::kRecording));
    w.U64(source_frames_read_);
  }
  w.Bool(pending_.has_value());
  w.Bool(source_done_);
  w.Bool(has_nav_);
  w.Bool(nav_filter_.has_value());
  if (nav_filter_) nav_filter_->SaveState(w);
  Put(w, offset_m_);
  w.Bool(auto_correlating_);
  w.I64(auto_streak_);
  w.F64(backlog_bytes_);
  w.F64(backlog_at_s_);
  w.Bool(dead_reckoning_);
  w.Bool(jump_shift_);
  w.Bool(holding_jump_);
  w.F64(jump_seen_s_);
  w.I64(nav_pings_);
  w.Bool(nav_stepped_);
  Put(w, last_nav_);
  Put(w, smooth_motion_);
  Put(w, nav_step_m_);
  w.F64(nav_step_s_);
  w.F64(frame_time_s_);
  Put(w, last_record_);
  for (double v : {last_pose_.x(), last_pose_.y(), last_pose_.z()}) w.F64(v);
  w.F64(range_m_);
  w.F64(tilt_deg_);
  if (Status s = mosaic_.SaveState(w); !s.ok()) return s;
  if (Status s = partial_.SaveState(w); !s.ok()) return s;
  w.U64(partial_first_frame_);
  w.F64(partial_start_s_);
  w.U32(partial_frames_);
  w.U64(partial_last_frame_);
  w.F64(partial_end_s_);
  // SetPublishing's frame count: the one set, and the one the policy runs until the partial
  // being gathered is out.
  w.U32(config_.partials().every_frames());
  w.U32(partial_policy_.every_frames());
  partial_policy_.SaveState(w);
  w.Bool(policy_changed_);
  w.U32(static_cast<uint32_t>(partial_sonar_en_.size()));
  for (const auto& p : partial_sonar_en_) Put(w, p);
  w.U32(send_threshold_);
  w.U32(quality_);
  w.U32(next_detection_id_);
  w.U64(last_frame_);
  w.F64(last_frame_s_);
  w.U64(next_message_id_);
  w.U64(next_partial_id_);
  w.U32(static_cast<uint32_t>(acks_.size()));
  for (const auto& [id, ack] : acks_) {
    w.U64(id);
    w.String(ack.SerializeAsString());
  }
  w.U32(static_cast<uint32_t>(awaiting_next_ping_.size()));
  for (uint64_t id : awaiting_next_ping_) w.U64(id);
  for (auto field : kCounters) w.U64(counters_.*field);
  executor_.SaveState(w);
  return Status::Ok();
}

Status Vehicle::LoadState(ByteReader& r) {
  uint8_t kind = 0;
  if (!r.U8(&kind, "source kind")) return Refused(r);
  const SourceKind want = sim_ ? SourceKind::kSimulator : SourceKind::kRecording;
  if (kind != static_cast<uint8_t>(want)) {
    return Status::Corruption(std::string("the vehicle's state is of a mission ") +
                              (kind == static_cast<uint8_t>(SourceKind::kSimulator)
                                   ? "on the simulator"
                                   : "on a recording") +
                              ", this one runs on " + source_->Describe());
  }
  if (sim_) {
    if (!sim_->LoadState(r)) return Refused(r);
  } else {
    uint64_t read = 0;
    if (!r.U64(&read, "frames read")) return Refused(r);
    // The recording is read again up to where the snapshot was: reading is cheap, and the
    // frames' bytes are the recording's own.
    while (source_frames_read_ < read) {
      if (!source_->Next()) {
        return Status::Corruption(
            source_->Describe() + " ends after " + std::to_string(source_frames_read_) +
            " frames, before the " + std::to_string(read) + " the vehicle's state had read" +
            (source_->status().ok() ? "" : ": " + source_->status().message()));
      }
      ++source_frames_read_;
    }
  }
  bool pending = false, has_filter = false;
  r.Bool(&pending, "read-ahead frame");
  if (!pending) pending_.reset();
  r.Bool(&source_done_, "source done");
  r.Bool(&has_nav_, "has nav");
  r.Bool(&has_filter, "nav filter");
  if (!r.ok()) return Refused(r);
  if (has_filter != nav_filter_.has_value()) {
    return Status::Corruption("the vehicle's state was made with the navigation filter " +
                              std::string(has_filter ? "on" : "off") + ", this config has it " +
                              (nav_filter_ ? "on" : "off"));
  }
  if (nav_filter_ && !nav_filter_->LoadState(r)) return Refused(r);
  int64_t streak = 0, nav_pings = 0;
  Get(r, &offset_m_, "correction");
  r.Bool(&auto_correlating_, "auto correlating");
  r.I64(&streak, "auto streak");
  r.F64(&backlog_bytes_, "backlog bytes");
  r.F64(&backlog_at_s_, "backlog time");
  r.Bool(&dead_reckoning_, "dead reckoning");
  r.Bool(&jump_shift_, "jump shift");
  r.Bool(&holding_jump_, "holding jump");
  r.F64(&jump_seen_s_, "jump seen");
  r.I64(&nav_pings, "nav pings");
  r.Bool(&nav_stepped_, "nav stepped");
  Get(r, &last_nav_, "last nav");
  Get(r, &smooth_motion_, "smooth motion");
  Get(r, &nav_step_m_, "nav step");
  r.F64(&nav_step_s_, "nav step time");
  r.F64(&frame_time_s_, "frame time");
  Get(r, &last_record_);
  for (int i = 0; i < 3; ++i) r.F64(&last_pose_[i], "last pose");
  r.F64(&range_m_, "range");
  r.F64(&tilt_deg_, "tilt");
  if (!r.ok()) return Refused(r);
  auto_streak_ = static_cast<int>(streak);
  nav_pings_ = static_cast<int>(nav_pings);
  if (!mosaic_.LoadState(r) || !partial_.LoadState(r)) return Refused(r);
  uint32_t every_frames = 0, running_every_frames = 0, n = 0;
  r.U64(&partial_first_frame_, "partial first frame");
  r.F64(&partial_start_s_, "partial start");
  r.U32(&partial_frames_, "partial frames");
  r.U64(&partial_last_frame_, "partial last frame");
  r.F64(&partial_end_s_, "partial end");
  r.U32(&every_frames, "every_frames");
  if (!r.U32(&running_every_frames, "the policy's every_frames")) return Refused(r);
  config_.mutable_partials()->set_every_frames(every_frames);
  if (running_every_frames != partial_policy_.every_frames()) RebuildPolicy(running_every_frames);
  if (!partial_policy_.LoadState(r)) return Refused(r);
  r.Bool(&policy_changed_, "policy changed");
  partial_sonar_en_.clear();
  if (!r.Count(&n, 16, "partial sonar positions")) return Refused(r);
  partial_sonar_en_.resize(n);
  for (auto& p : partial_sonar_en_) Get(r, &p, "partial sonar position");
  r.U32(&send_threshold_, "send threshold");
  r.U32(&quality_, "quality");
  r.U32(&next_detection_id_, "next detection id");
  r.U64(&last_frame_, "last frame");
  r.F64(&last_frame_s_, "last frame time");
  r.U64(&next_message_id_, "next message id");
  r.U64(&next_partial_id_, "next partial id");
  acks_.clear();
  if (!r.Count(&n, 12, "acks")) return Refused(r);
  for (uint32_t i = 0; i < n; ++i) {
    uint64_t id = 0;
    std::string bytes;
    if (!r.U64(&id, "ack id") || !r.String(&bytes, "ack")) return Refused(r);
    if (!acks_[id].ParseFromString(bytes)) {
      return Status::Corruption("the vehicle's state: the ack of command " + std::to_string(id) +
                                " does not parse");
    }
  }
  awaiting_next_ping_.clear();
  if (!r.Count(&n, 8, "settings awaiting a ping")) return Refused(r);
  awaiting_next_ping_.resize(n);
  for (uint64_t& id : awaiting_next_ping_) r.U64(&id, "setting awaiting a ping");
  for (auto field : kCounters) r.U64(&(counters_.*field), "counter");
  if (!r.ok() || !executor_.LoadState(r)) return Refused(r);
  if (r.remaining() != 0) {
    return Status::Corruption("the vehicle's state has " + std::to_string(r.remaining()) +
                              " bytes after its end at byte " + std::to_string(r.offset()));
  }
  return Status::Ok();
}

}  // namespace fls::subsea
