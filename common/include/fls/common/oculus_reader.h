// Reader of Blueprint Subsea Oculus "simple ping result" logs (a raw log is the sonar's network
// messages back to back; layout in docs/oculus-simple-ping.md of the shared docs). Parsing is a
// pure function over bytes; OculusLogReader adds the file I/O and the byte offsets for errors.
#pragma once

#include <cstddef>
#include <cstdint>
#include <fstream>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fls/common/sonar_frame.h"
#include "fls/common/status.h"

namespace fls {

inline constexpr uint16_t kOculusMagic = 0x4f53;             // Header field "oculus id".
inline constexpr uint16_t kOculusSimplePingResultId = 0x23;  // The only message id decoded.
inline constexpr size_t kOculusHeaderBytes = 16;
// Plausibility limits: a message beyond them is reported as corrupt, never allocated.
inline constexpr int kOculusMaxBeams = 1024;                       // Real sonars have 256 or 512.
inline constexpr uint32_t kOculusMaxSimplePingPayload = 1u << 28;  // 256 MiB.

// The answer of ParseOculusMessage for the message at the start of the bytes given.
struct OculusParse {
  enum class Kind {
    kGood,      // A simple ping result: `frame` (and `row_gains`) hold it.
    kSkip,      // A well-formed header with another message id: skip `consumed` bytes.
    kBad,       // Not a valid message: `reason` says what is wrong.
    kNeedMore,  // Too few bytes to decide: call again with at least `needed` bytes.
  };
  Kind kind = Kind::kNeedMore;
  // kGood and kSkip: size of the whole message, 16 + payload size. For kSkip it may exceed the
  // bytes given (only the header is needed to skip); the caller must check the payload is there.
  size_t consumed = 0;
  size_t needed = 0;   // kNeedMore: bytes needed from the start of the message (never less
                       // than the bytes given plus one).
  std::string reason;  // kBad: one line naming the field, with offsets relative to the message.
  uint16_t message_id = 0;  // Valid once the header has been read (kGood, kSkip, some kBad).
  uint16_t version = 0;
  SonarFrame frame;  // kGood only.
  // kGood only: the per-row gain prefix (one f32 per range row) when flag bit 2 is set, else
  // empty. The reader strips it from the image and does not apply it (its meaning is not
  // documented beyond "gain of that row").
  std::vector<float> row_gains;
};

// Parses the message starting at bytes[0]. Pure and bounds-checked: every size from the bytes is
// checked against the others and against the payload size before use, and any input gives an
// answer (never a crash or an unbounded allocation). The frame: image rows = range rows
// (CV_8UC1 for 8-bit, CV_16UC1 for 16-bit data), cols = beams ordered by ascending bearing,
// bearings_deg from the bearing table (0.01 deg units), range_start_m = 0, range_resolution_m,
// sound_speed_mps (speed used), ping_id, timestamp_s = V2 ping start time (s since power-up;
// 0 for V1, whose u32 start time has no documented unit), settings.range_m = the V1 range demand
// when given in metres, else rows x range resolution; settings.gain_pct = the gain demand;
// sonar_model "oculus"; nav absent. 24- and 32-bit data are reported as kBad (unsupported).
// Also kBad: a speed of sound outside 1000-2500 m/s, a range resolution outside (0, 10] m, or a
// bearing table beyond +-180 deg or not strictly monotonic (a descending one is reversed, with
// the image columns, to make bearings ascend).
OculusParse ParseOculusMessage(std::span<const uint8_t> bytes);

// True when `first_bytes` (the start of a file or stream, at least 16 bytes) begin with a
// plausible Oculus message header. Cheap; does not decode a whole ping unless it is all given.
bool LooksLikeOculusLog(std::span<const uint8_t> first_bytes);

// Streams the frames of an Oculus raw log, one message in memory at a time. Messages with other
// ids are skipped by their payload size. Reading stops at the end of the file (as it was at
// Open) or at the first damaged message; frames before the damage are delivered.
// Not thread-safe; movable, not copyable.
class OculusLogReader {
 public:
  // Opens `path`. Fails with NotFound/IoError if it cannot be read, and with Corruption naming
  // byte offset 0 if its first bytes are not an Oculus message header (a foreign file). An empty
  // file is a log with no frames.
  static Result<OculusLogReader> Open(const std::string& path);

  OculusLogReader(OculusLogReader&&) = default;
  OculusLogReader& operator=(OculusLogReader&&) = default;
  OculusLogReader(const OculusLogReader&) = delete;
  OculusLogReader& operator=(const OculusLogReader&) = delete;

  // The next simple ping, or nullopt at the end of the log or after damage (see status()).
  std::optional<SonarFrame> Next();

  // OK until damage or a read error; then one line naming the file and the byte offset of the
  // damaged message, e.g. "<path>: truncated message at byte offset 182016: header says 181984
  // payload bytes, 120 remain after the header".
  const Status& status() const { return status_; }

  // Byte offset of the next message to read.
  uint64_t offset() const { return offset_; }

 private:
  OculusLogReader(std::string path, std::ifstream file, uint64_t file_size);
  std::optional<SonarFrame> Fail(Status status);

  std::string path_;
  std::ifstream file_;
  uint64_t file_size_ = 0;
  uint64_t offset_ = 0;
  bool done_ = false;
  Status status_;
  std::vector<uint8_t> buffer_;  // One message.
};

}  // namespace fls
