// The vehicle's command handling (subsea/vehicle.h): a vehicle replaying a small simulated
// mission pings a few times, so that it holds a mosaic, then Vehicle::HandleMessage takes each
// chunk of the input (fuzz_support.h) as an Envelope from the link: parsing, the destination
// and kind checks, and the validation and execution of every command (set_range, set_tilt,
// set_publishing, request_detail and its detail mosaic; go_back is refused, as by any vehicle
// that replays a recording, after its checks). A fresh vehicle per input, so that every run can
// be reproduced from its input alone. Checks: every message the vehicle sends parses; every
// command gets exactly one ack, for its id, after at most a detail mosaic; anything else gets
// no answer; the counters add up.
#include <spdlog/spdlog.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>

#include "fls/common/envelope.h"
#include "fls/common/recording.h"
#include "fls/sim/simulator.h"
#include "fls/subsea/vehicle.h"
#include "fuzz_support.h"

namespace fls::subsea {
namespace {

constexpr int kFrames = 20;
constexpr int kPingsBeforeCommands = 4;
constexpr double kPingIntervalS = 0.1;

// A recording of a short simulated transect, made once per process in a file in memory, which
// every input's vehicle replays: making the simulator's seabed costs about a second.
const std::string& MissionRecording() {
  static const fuzz::MemoryFile* const kFile = [] {
    auto* file = new fuzz::MemoryFile({});
    config::SimulatorConfig sim;
    sim.set_frames(kFrames);
    sim.set_beams(32);
    sim.set_samples(64);
    sim.set_range_m(10);
    sim.set_seabed("flat");
    sim.set_targets(1);
    sim.set_clutter(0);
    const geo::LatLon origin{43.095, 5.93};  // The config's default origin.
    auto simulator = sim::Simulator::Create(sim, origin);
    FLS_FUZZ_CHECK(simulator.ok(), simulator.status().message());
    auto writer = RecordingWriter::Create(file->path(), {.writer = "vehicle_command_fuzz",
                                                         .sonar_model = "sim",
                                                         .mission_origin = origin,
                                                         .metadata_json = ""});
    FLS_FUZZ_CHECK(writer.ok(), writer.status().message());
    while (const auto frame = (*simulator)->Next()) {
      FLS_FUZZ_CHECK(writer->Append(*frame).ok(), "append");
    }
    FLS_FUZZ_CHECK(writer->Close().ok(), "close");
    return file;
  }();
  static const std::string kPath = kFile->path();
  return kPath;
}

config::SubseaConfig Mission() {
  config::SubseaConfig c;
  c.set_input(MissionRecording());
  c.mutable_partials()->set_every_frames(10);
  const Status valid = ValidateConfig(c);
  FLS_FUZZ_CHECK(valid.ok(), valid.message());
  return c;
}

// The command in `bytes` if the vehicle should execute or answer it, as HandleEnvelope judges.
std::optional<wire::Command> CommandFor(std::span<const uint8_t> bytes, uint32_t vehicle_id) {
  auto env = ParseEnvelope(bytes);
  if (!env.ok() || env->destination_id() != vehicle_id || env->kind() != wire::KIND_COMMAND) {
    return std::nullopt;
  }
  wire::Command c;
  if (!ParsePayload(*env, &c).ok()) return std::nullopt;
  return c;
}

}  // namespace
}  // namespace fls::subsea

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fls;
  using namespace fls::subsea;
  static const config::SubseaConfig kConfig = [] {
    spdlog::set_level(spdlog::level::off);  // One line per bad message would slow the run.
    return Mission();
  }();
  auto created = Vehicle::Create(kConfig);
  FLS_FUZZ_CHECK(created.ok(), created.status().message());
  Vehicle& vehicle = **created;
  Vehicle::Outbox out;
  double now_s = 0;
  for (int i = 0; i < kPingsBeforeCommands; ++i, now_s += kPingIntervalS) {
    vehicle.Ping(now_s, &out);
  }
  out.clear();

  uint64_t messages = 0;
  for (const std::span<const uint8_t> chunk : fuzz::SplitChunks({data, size})) {
    const std::optional<wire::Command> command = CommandFor(chunk, kConfig.vehicle_id());
    const VehicleCounters before = vehicle.counters();
    vehicle.HandleMessage(chunk, now_s, &out);
    ++messages;
    if (!command) {
      FLS_FUZZ_CHECK(out.empty(), "an answer to something that is not a command for it");
      continue;
    }
    FLS_FUZZ_CHECK(!out.empty() && out.size() <= 2,
                   "a command answered " + std::to_string(out.size()) + " times");
    for (size_t i = 0; i < out.size(); ++i) {
      auto env = ParseEnvelope(out[i]);
      FLS_FUZZ_CHECK(env.ok(), "the vehicle sent what does not parse: " + env.status().message());
      const bool last = i + 1 == out.size();
      FLS_FUZZ_CHECK(env->kind() == (last ? wire::KIND_COMMAND_ACK : wire::KIND_PARTIAL_MOSAIC),
                     "an answer of kind " + KindName(env->kind()));
      if (last) {
        wire::CommandAck ack;
        FLS_FUZZ_CHECK(ParsePayload(*env, &ack).ok(), "an ack that does not parse");
        FLS_FUZZ_CHECK(ack.command_id() == command->id(), "an ack for another command");
        FLS_FUZZ_CHECK(ack.result() == wire::CommandAck::ACCEPTED ||
                           ack.result() == wire::CommandAck::REJECTED,
                       "an ack without a result");
        FLS_FUZZ_CHECK(out.size() == 1 || ack.result() == wire::CommandAck::ACCEPTED,
                       "a detail mosaic for a rejected command");
        FLS_FUZZ_CHECK(ack.result() == wire::CommandAck::ACCEPTED || !ack.reason().empty(),
                       "a rejection without a reason");
      }
    }
    const VehicleCounters& after = vehicle.counters();
    FLS_FUZZ_CHECK(after.commands_received + after.commands_duplicate ==
                       before.commands_received + before.commands_duplicate + 1,
                   "a command not counted once");
    out.clear();
  }
  const VehicleCounters& c = vehicle.counters();
  FLS_FUZZ_CHECK(
      c.commands_received + c.commands_duplicate + c.messages_bad + c.messages_ignored == messages,
      "the message counters do not add up");
  FLS_FUZZ_CHECK(c.commands_accepted + c.commands_rejected == c.commands_received,
                 "accepted + rejected != received");
  return 0;
}
