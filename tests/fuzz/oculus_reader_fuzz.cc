// The Oculus reader (common/oculus_reader.h) on any log: ParseOculusMessage walked over the
// bytes as the reader walks a file, then OculusLogReader itself on the same bytes (a file in
// memory). Checks: a parse never claims more bytes than it was given, asks for more only when
// it needs them, and decides once given the header and then the whole message; every ping it
// accepts is a frame the recording writer takes (ascending bearings, one per beam, finite numbers);
// and the reader delivers exactly the pings of the pure walk.
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "fls/common/oculus_reader.h"
#include "fls/common/recording.h"
#include "fuzz_support.h"

namespace fls {
namespace {

using Kind = OculusParse::Kind;

// A need-more answer is checked by padding the input up to what it asked for, up to this size.
constexpr size_t kMaxPaddedBytes = 1 << 20;

void CheckFrame(const OculusParse& p) {
  const SonarFrame& f = p.frame;
  FLS_FUZZ_CHECK(f.image.rows > 0 && f.image.cols > 0 && f.image.cols <= kOculusMaxBeams,
                 "image size");
  FLS_FUZZ_CHECK(f.bearings_deg.size() == static_cast<size_t>(f.image.cols), "bearings");
  FLS_FUZZ_CHECK(p.row_gains.empty() || p.row_gains.size() == static_cast<size_t>(f.image.rows),
                 "row gains");
  // Frames too big for one record aside, an Oculus ping can be recorded as it is.
  if (f.image.total() * f.image.elemSize() < kRecordingMaxRecordBytes) {
    const Status valid = ValidateRecordingFrame(f);
    FLS_FUZZ_CHECK(valid.ok(), "a ping the recording writer refuses: " + valid.message());
  }
}

// The ping ids the reader should deliver, from the pure parser alone.
std::vector<uint64_t> WalkMessages(std::span<const uint8_t> log) {
  std::vector<uint64_t> ping_ids;
  size_t at = 0;
  while (at < log.size()) {
    const std::span<const uint8_t> rest = log.subspan(at);
    OculusParse p = ParseOculusMessage(rest);
    if (p.kind == Kind::kNeedMore) {
      FLS_FUZZ_CHECK(p.needed > rest.size(), "asked for bytes it had");
      FLS_FUZZ_CHECK(p.needed <= kOculusHeaderBytes + kOculusMaxSimplePingPayload,
                     "asked for more than a message may hold");
      // Given what it asked for (zeros after the input), it decides or asks for more: the
      // header first, then the whole message.
      std::vector<uint8_t> padded(rest.begin(), rest.end());
      size_t needed = p.needed;
      for (int round = 0; round < 2 && needed <= kMaxPaddedBytes; ++round) {
        padded.resize(needed, 0);
        const OculusParse q = ParseOculusMessage(padded);
        if (q.kind != Kind::kNeedMore) break;
        FLS_FUZZ_CHECK(q.needed > needed, "asked again for no more bytes");
        FLS_FUZZ_CHECK(round == 0, "still needs more after the header and the message");
        needed = q.needed;
      }
      break;
    }
    if (p.kind == Kind::kBad) {
      FLS_FUZZ_CHECK(!p.reason.empty(), "a bad message without a reason");
      break;
    }
    FLS_FUZZ_CHECK(p.consumed >= kOculusHeaderBytes, "a message shorter than its header");
    if (p.kind == Kind::kSkip) {
      if (p.consumed > rest.size()) break;  // Truncated.
    } else {
      FLS_FUZZ_CHECK(p.consumed <= rest.size(), "consumed past the end");
      CheckFrame(p);
      ping_ids.push_back(p.frame.ping_id);
    }
    at += p.consumed;
  }
  return ping_ids;
}

}  // namespace
}  // namespace fls

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::span<const uint8_t> log(data, size);
  const std::vector<uint64_t> expected = fls::WalkMessages(log);
  const fls::fuzz::MemoryFile memory(log);
  auto reader = fls::OculusLogReader::Open(memory.path());
  if (!reader.ok()) {
    FLS_FUZZ_CHECK(expected.empty(), "Open refused a log with pings: " + reader.status().message());
    return 0;
  }
  std::vector<uint64_t> ping_ids;
  while (const auto frame = reader->Next()) ping_ids.push_back(frame->ping_id);
  FLS_FUZZ_CHECK(ping_ids == expected, "the reader delivered other pings");
  FLS_FUZZ_CHECK(reader->offset() <= size, "the reader's offset is past the end");
  return 0;
}
