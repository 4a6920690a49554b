#include "fls/subsea/mission_log.h"

#include <bit>
#include <cmath>

#include "fls/common/append_log.h"
#include "fls/common/byte_codec.h"

namespace fls::subsea {
namespace {

constexpr uint32_t kVersion = 1;
// A step's message is an Envelope from the link; a header is a config.
constexpr size_t kMaxRecordBytes = 64u << 20;

}  // namespace

MessageDigest DigestOf(std::span<const uint8_t> message) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (const uint8_t b : message) {
    h ^= b;
    h *= 0x100000001b3ull;
  }
  return {static_cast<uint32_t>(message.size()), h};
}

std::vector<uint8_t> EncodeMissionRecord(const MissionRecord& r) {
  ByteWriter w;
  w.U8(static_cast<uint8_t>(r.type));
  switch (r.type) {
    case MissionRecord::Type::kHeader:
      w.U32(kVersion);
      w.Bytes(std::span(reinterpret_cast<const uint8_t*>(r.mission.data()), r.mission.size()));
      break;
    case MissionRecord::Type::kStep: {
      const MissionStep& s = r.step;
      w.U8(static_cast<uint8_t>(s.kind));
      w.U64(s.pings);
      w.F64(s.now_s);
      w.U8(s.set_backlog_bytes.has_value() ? 1 : 0);
      w.U64(s.set_backlog_bytes.value_or(0));
      w.U64(s.status_backlog_bytes);
      w.U32(s.status_backlog_messages);
      w.Bytes(s.message);
      w.U32(static_cast<uint32_t>(s.outputs.size()));
      for (const MessageDigest& d : s.outputs) {
        w.U32(d.bytes);
        w.U64(d.fnv1a);
      }
      break;
    }
    case MissionRecord::Type::kHanded:
      break;
  }
  return w.Take();
}

Result<MissionRecord> DecodeMissionRecord(std::span<const uint8_t> body) {
  ByteReader r(body);
  MissionRecord rec;
  uint8_t type = 0;
  auto bad = [&] { return Status::Corruption("mission record: " + r.error()); };
  if (!r.U8(&type, "record type")) return bad();
  switch (type) {
    case static_cast<uint8_t>(MissionRecord::Type::kHeader): {
      rec.type = MissionRecord::Type::kHeader;
      uint32_t version = 0;
      std::vector<uint8_t> mission;
      if (!r.U32(&version, "version")) return bad();
      if (version != kVersion) {
        r.FailAt(1, "version " + std::to_string(version) + " is not " + std::to_string(kVersion));
        return bad();
      }
      if (!r.Bytes(&mission, "mission config")) return bad();
      rec.mission.assign(mission.begin(), mission.end());
      break;
    }
    case static_cast<uint8_t>(MissionRecord::Type::kStep): {
      rec.type = MissionRecord::Type::kStep;
      MissionStep& s = rec.step;
      uint8_t kind = 0, has_backlog = 0;
      uint64_t backlog = 0;
      uint32_t outputs = 0;
      if (!r.U8(&kind, "step kind")) return bad();
      if (kind < 1 || kind > 3) {
        r.FailAt(1, "step kind " + std::to_string(kind) + " is not ping, message or status");
        return bad();
      }
      s.kind = static_cast<MissionStep::Kind>(kind);
      if (!r.U64(&s.pings, "pings") || !r.F64(&s.now_s, "now_s")) return bad();
      if (!std::isfinite(s.now_s) || s.now_s < 0) {
        r.FailAt(10, "now_s " + std::to_string(s.now_s) + " is not a mission time");
        return bad();
      }
      if (!r.U8(&has_backlog, "backlog flag")) return bad();
      if (has_backlog > 1) {
        r.FailAt(18, "backlog flag " + std::to_string(has_backlog) + " is not 0 or 1");
        return bad();
      }
      if (!r.U64(&backlog, "backlog") || !r.U64(&s.status_backlog_bytes, "status backlog") ||
          !r.U32(&s.status_backlog_messages, "status backlog messages") ||
          !r.Bytes(&s.message, "message")) {
        return bad();
      }
      if (has_backlog) s.set_backlog_bytes = backlog;
      if (s.kind != MissionStep::Kind::kMessage && !s.message.empty()) {
        r.FailAt(39, std::string("a message in a ") +
                         (s.kind == MissionStep::Kind::kPing ? "ping" : "status") + " step");
        return bad();
      }
      const size_t count_at = r.offset();
      if (!r.U32(&outputs, "output count")) return bad();
      if (outputs > r.remaining() / 12) {
        r.FailAt(count_at, std::to_string(outputs) + " outputs in " +
                               std::to_string(r.remaining()) + " bytes");
        return bad();
      }
      s.outputs.resize(outputs);
      for (MessageDigest& d : s.outputs) {
        if (!r.U32(&d.bytes, "output size") || !r.U64(&d.fnv1a, "output digest")) return bad();
      }
      break;
    }
    case static_cast<uint8_t>(MissionRecord::Type::kHanded):
      rec.type = MissionRecord::Type::kHanded;
      break;
    default:
      r.FailAt(0, "record type " + std::to_string(type) + " is not header, step or handed");
      return bad();
  }
  if (r.remaining() != 0) {
    r.Fail(std::to_string(r.remaining()) + " bytes after the record, which ends");
    return bad();
  }
  return rec;
}

config::SubseaConfig MissionConfigOf(const config::SubseaConfig& config) {
  config::SubseaConfig m = config;
  m.clear_link();
  m.clear_warp();
  m.clear_stats_json();
  m.clear_truth_json();
  m.clear_state_dir();
  m.clear_status_interval_s();
  m.clear_snapshot_interval_s();
  m.mutable_mosaic()->clear_memory_budget_mb();
  m.mutable_mosaic()->clear_spill_dir();
  return m;
}

Result<std::unique_ptr<MissionLog>> MissionLog::Open(const std::string& path) {
  auto log = std::unique_ptr<MissionLog>(new MissionLog(path));
  // Every record matters here (strict): a damaged one is not a kill's doing, and guessing past it
  // would send messages twice or never. One writer (lock): two vehicles on one log would
  // interleave their steps.
  AppendLogOptions options;
  options.max_record_bytes = kMaxRecordBytes;
  options.strict = true;
  options.lock = true;
  MissionLog& m = *log;
  auto file = AppendLog::Open(
      path,
      [&m](std::span<const uint8_t> body) -> Status {
        auto rec = DecodeMissionRecord(body);
        if (!rec.ok()) return rec.status();
        const bool first = !m.mission_ && m.steps_.empty();
        switch (rec->type) {
          case MissionRecord::Type::kHeader:
            if (!first) return Status::Corruption("a second header");
            m.mission_ = std::move(rec->mission);
            break;
          case MissionRecord::Type::kStep:
            if (first) return Status::Corruption("a step before the header");
            m.steps_.push_back(std::move(rec->step));
            m.last_step_handed_ = false;
            break;
          case MissionRecord::Type::kHanded:
            if (m.steps_.empty() || m.last_step_handed_) {
              return Status::Corruption("a handed record that follows no step");
            }
            m.last_step_handed_ = true;
            break;
        }
        return Status::Ok();
      },
      options);
  if (!file.ok()) {
    const Status& s = file.status();
    if (s.code() == Status::Code::kUnavailable) {
      return Status::Unavailable(s.message() +
                                 " (is an fls-subsea already running on this state directory?)");
    }
    if (s.code() != Status::Code::kCorruption) return s;
    return Status::Corruption(s.message() +
                              "; the mission's progress cannot be trusted: move the state "
                              "directory away to start the mission afresh");
  }
  log->file_ = std::move(*file);
  log->step_count_ = log->steps_.size();
  return log;
}

MissionLog::~MissionLog() = default;

Status MissionLog::AppendHeader(const std::string& mission) {
  if (records() != 0) return Status::InvalidArgument(path_ + ": the header goes first, once");
  MissionRecord r;
  r.type = MissionRecord::Type::kHeader;
  r.mission = mission;
  if (Status s = Append(r); !s.ok()) return s;
  mission_ = mission;
  return Status::Ok();
}

Status MissionLog::AppendStep(const MissionStep& step) {
  MissionRecord r;
  r.type = MissionRecord::Type::kStep;
  r.step = step;
  if (Status s = Append(r); !s.ok()) return s;
  ++step_count_;
  return Status::Ok();
}

Status MissionLog::AppendHanded() {
  MissionRecord r;
  r.type = MissionRecord::Type::kHanded;
  return Append(r);
}

Status MissionLog::Append(const MissionRecord& record) {
  return file_->Append(EncodeMissionRecord(record));
}

}  // namespace fls::subsea
