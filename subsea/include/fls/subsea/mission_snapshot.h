// The vehicle's mission snapshot (STATE_DIR/mission.snapshot): the whole vehicle as it was
// after the first `steps` steps of its mission log, so that a restart restores it and replays
// only the steps after (ResumableVehicle, docs/mission.md "Restarts").
//
// File, little-endian:
//   offset 0  u32 magic 0x4e534c46 ("FLSN" as bytes)
//          4  u32 version (1)
//          8  u64 body bytes (uncompressed)
//         16  u32 CRC-32C of the compressed body
//         20  the body, one zstd frame:
//               u64 steps, u64 pings, f64 mission_time_s,
//               u32 n, n bytes: the mission's config (MissionConfigOf), serialized,
//               u32 n, n bytes: Vehicle::SaveState
// Written with WriteFileDurable (common/files.h), so a kill leaves the previous snapshot or
// the new one. A snapshot that does not
// decode is not trusted: the log alone still holds the whole mission, and the restart replays
// it from the start instead (and says why).
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fls/common/status.h"

namespace fls::subsea {

struct MissionSnapshot {
  uint64_t steps = 0;             // The mission log's steps it follows.
  uint64_t pings = 0;             // Pings made by then.
  double mission_time_s = 0.0;    // The mission clock then.
  std::string mission;            // MissionConfigOf(config), serialized, as in the log's header.
  std::vector<uint8_t> vehicle;   // Vehicle::SaveState.
  bool operator==(const MissionSnapshot&) const = default;
};

// The file's bytes. Pure.
Result<std::vector<uint8_t>> EncodeMissionSnapshot(const MissionSnapshot& snapshot);
// The snapshot in `bytes`, or Corruption saying what is wrong at which byte. Pure and safe on
// any input: a body larger than `max_body_bytes` is refused before it is expanded.
Result<MissionSnapshot> DecodeMissionSnapshot(std::span<const uint8_t> bytes,
                                              uint64_t max_body_bytes);

}  // namespace fls::subsea
