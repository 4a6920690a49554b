#include "fls/topside/command_tracker.h"

#include <algorithm>

namespace fls::topside {

const char* CommandStateName(CommandState state) {
  switch (state) {
    case CommandState::kQueued:
      return "queued";
    case CommandState::kSent:
      return "sent";
    case CommandState::kAccepted:
      return "accepted";
    case CommandState::kRejected:
      return "rejected";
    case CommandState::kExecuted:
      return "executed";
  }
  return "unknown";
}

Result<uint64_t> CommandTracker::Add(wire::Command command) {
  if (command.action_case() == wire::Command::ACTION_NOT_SET) {
    return Status::InvalidArgument("command " + std::to_string(command.id()) + " has no action");
  }
  if (command.id() == 0) command.set_id(next_id_);
  if (commands_.count(command.id())) {
    return Status::InvalidArgument("command id " + std::to_string(command.id()) + " is used twice");
  }
  next_id_ = std::max(next_id_, command.id() + 1);
  const uint64_t id = command.id();
  commands_[id].command = std::move(command);
  return id;
}

std::vector<wire::Command> CommandTracker::DueAt(double now_s) {
  std::vector<wire::Command> due;
  for (auto& [id, c] : commands_) {
    const bool first = c.state == CommandState::kQueued;
    const bool resend = c.state == CommandState::kSent && now_s - c.last_sent_s >= retry_s_;
    if (!first && !resend) continue;
    if (first) c.first_sent_s = now_s;
    c.state = CommandState::kSent;
    c.last_sent_s = now_s;
    ++c.sends;
    due.push_back(c.command);
  }
  return due;
}

bool CommandTracker::OnAck(const wire::CommandAck& ack, double now_s) {
  const auto it = commands_.find(ack.command_id());
  if (it == commands_.end()) return false;
  TrackedCommand& c = it->second;
  if (c.acked_s < 0) c.acked_s = now_s;
  c.reason = ack.reason();
  if (ack.result() == wire::CommandAck::REJECTED) {
    c.state = CommandState::kRejected;
  } else if (ack.executed()) {
    c.state = CommandState::kExecuted;
  } else if (c.state != CommandState::kExecuted) {
    c.state = CommandState::kAccepted;
  }
  return true;
}

bool CommandTracker::AllAnswered() const {
  return std::all_of(commands_.begin(), commands_.end(), [](const auto& kv) {
    return kv.second.state != CommandState::kQueued && kv.second.state != CommandState::kSent;
  });
}

uint64_t CommandTracker::sent() const {
  return std::count_if(commands_.begin(), commands_.end(),
                       [](const auto& kv) { return kv.second.sends > 0; });
}

uint64_t CommandTracker::acked() const {
  return std::count_if(commands_.begin(), commands_.end(),
                       [](const auto& kv) { return kv.second.acked_s >= 0; });
}

uint64_t CommandTracker::rejected() const {
  return std::count_if(commands_.begin(), commands_.end(),
                       [](const auto& kv) { return kv.second.state == CommandState::kRejected; });
}

uint64_t CommandTracker::executed() const {
  return std::count_if(commands_.begin(), commands_.end(),
                       [](const auto& kv) { return kv.second.state == CommandState::kExecuted; });
}

}  // namespace fls::topside
