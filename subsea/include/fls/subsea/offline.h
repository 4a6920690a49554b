// fls-subsea's offline mode, for post-mission analysis: mosaic a whole recording (or Oculus log,
// or simulated mission) as fast as the machine goes, and write the mosaic and the partial
// mosaics as images with world files.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "fls/common/status.h"
#include "fls/proto/config.pb.h"

namespace fls::subsea {

struct OfflineResult {
  uint64_t frames = 0;
  uint64_t partials = 0;
  bool has_nav = true;     // False: a static sonar at the origin; world files in the local frame.
  nlohmann::json summary;  // As written to DIR/offline.json.
};

// Mosaics `config`'s source into `out_dir`: mosaic.png + mosaic.pgw (the whole mosaic), and
// partials/partial_NNNN.png + .pgw (each partial mosaic as it would be sent: JPEG-decoded
// values, coverage as alpha), offline.json, and registration.jsonl (one line per ping: how it was
// placed, navigation or correlation, and why; see RegistrationRecord). World files are in the UTM
// zone of the mission origin, or in the local frame (metres from the origin) when the input has no
// navigation. `progress` draws a progress bar on stderr. A damaged input is an error after writing
// what came before the damage.
Result<OfflineResult> RunOffline(const config::SubseaConfig& config, const std::string& out_dir,
                                 bool progress);

}  // namespace fls::subsea
