// The vessel's record of every command: queued -> sent -> accepted or rejected -> executed,
// with resends until the vehicle answers (the vehicle executes each id once).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "fls/common/status.h"
#include "fls/proto/wire.pb.h"

namespace fls::topside {

enum class CommandState { kQueued, kSent, kAccepted, kRejected, kExecuted };
const char* CommandStateName(CommandState state);

struct TrackedCommand {
  wire::Command command;
  CommandState state = CommandState::kQueued;
  std::string reason;        // From the vehicle's latest ack.
  double first_sent_s = -1;  // Mission time of the first send; -1 before.
  double last_sent_s = -1;
  double acked_s = -1;  // First ack.
  int sends = 0;
};

class CommandTracker {
 public:
  // `retry_s` > 0: resend a command unanswered for this long.
  explicit CommandTracker(double retry_s) : retry_s_(retry_s) {}

  // Queues `command`; an id of 0 gets the next free id. Returns the id, or an error when the
  // command has no action or its id is taken.
  Result<uint64_t> Add(wire::Command command);

  // Commands to put on the link now (first sends and due resends), marked sent.
  std::vector<wire::Command> DueAt(double now_s);

  // Applies an ack; false if it names no known command.
  bool OnAck(const wire::CommandAck& ack, double now_s);

  // True when every command has an answer (accepted, rejected or executed).
  bool AllAnswered() const;
  const std::map<uint64_t, TrackedCommand>& commands() const { return commands_; }
  uint64_t sent() const;
  uint64_t acked() const;
  uint64_t rejected() const;
  uint64_t executed() const;

 private:
  double retry_s_;
  uint64_t next_id_ = 1;
  std::map<uint64_t, TrackedCommand> commands_;
};

}  // namespace fls::topside
