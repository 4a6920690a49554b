// The command decoder on any bytes from the link, as the vehicle decodes them
// (common/envelope.h): ParseEnvelope, then ParsePayload into a wire::Command. Checks: an
// accepted envelope has the version, a known kind and a finite timestamp; it serialises and
// parses back to the same message; a command in it, re-sent with MakeEnvelope, arrives the same.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>

#include "fls/common/envelope.h"
#include "fls/proto/wire.pb.h"
#include "fuzz_support.h"

namespace fls {
namespace {

std::string Serialize(const google::protobuf::Message& m) {
  std::string out;
  FLS_FUZZ_CHECK(m.SerializeToString(&out), "a parsed message does not serialise");
  return out;
}

std::span<const uint8_t> Bytes(const std::string& s) {
  return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
}

}  // namespace
}  // namespace fls

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace fls;
  auto env = ParseEnvelope({data, size});
  if (!env.ok()) {
    FLS_FUZZ_CHECK(!env.status().message().empty(), "refused without a reason");
    return 0;
  }
  FLS_FUZZ_CHECK(env->version() == kWireVersion, "version");
  FLS_FUZZ_CHECK(env->kind() != wire::KIND_UNSPECIFIED && wire::MessageKind_IsValid(env->kind()),
                 "kind");
  FLS_FUZZ_CHECK(std::isfinite(env->timestamp_s()), "timestamp");
  const std::string once = Serialize(*env);
  auto again = ParseEnvelope(Bytes(once));
  FLS_FUZZ_CHECK(again.ok(), "a serialised envelope is refused: " + again.status().message());
  FLS_FUZZ_CHECK(Serialize(*again) == once, "an envelope does not round-trip");

  if (env->kind() != wire::KIND_COMMAND) return 0;
  wire::Command command;
  if (!ParsePayload(*env, &command).ok()) return 0;
  const std::vector<uint8_t> resent =
      MakeEnvelope(env->source_id(), env->destination_id(), env->message_id(), env->kind(),
                   env->timestamp_s(), command);
  auto resent_env = ParseEnvelope(resent);
  FLS_FUZZ_CHECK(resent_env.ok(), "a re-sent command is refused: " + resent_env.status().message());
  wire::Command received;
  const Status parsed = ParsePayload(*resent_env, &received);
  FLS_FUZZ_CHECK(parsed.ok(), "a re-sent command does not parse: " + parsed.message());
  FLS_FUZZ_CHECK(Serialize(received) == Serialize(command), "a command does not round-trip");
  return 0;
}
