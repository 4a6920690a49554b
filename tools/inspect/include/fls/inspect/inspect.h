// fls-inspect's logic: what a recorded file (a recording or an Oculus log) holds, as JSON for
// people and scripts. The executable only parses flags and calls InspectFile.
#pragma once

#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "fls/common/sonar_frame.h"
#include "fls/common/status.h"

namespace fls::inspect {

struct InspectOptions {
  // Print one JSON object for the whole file instead of one line per frame.
  bool summary = false;
};

// One frame as a JSON object, keys in a fixed order: format ("recording" or "oculus", as
// given), ping_id, timestamp_s, sonar_model, bits (8 or 16), beams, samples, range_start_m,
// range_resolution_m, range_max_m, bearing_min_deg, bearing_max_deg, sound_speed_mps, range_m,
// gain_pct, tilt_deg (the settings), has_nav, and when has_nav: lat_deg, lon_deg, x_m, y_m,
// heading_deg, speed_mps, depth_m, altitude_m, nav_source ("none", "dgps", "ins", "usbl").
// Doubles are dumped exactly (shortest round-trip form).
nlohmann::ordered_json FrameToJson(const SonarFrame& frame, const std::string& format);

// Reads `path` (format told from its first bytes, see OpenRecordedSource) and writes to `out`
// one compact JSON line per frame as it is read, or with options.summary one line for the whole
// file (keys: file, format, complete, frames, frames_with_nav, beams, samples (or their _min and
// _max when they vary), bits, sonar_model, first_ping_id, last_ping_id, time_start_s,
// time_end_s, duration_s, range_max_m, writer for recordings, error when not complete).
// Returns OK when the whole file was read clean; otherwise the error, one line naming the file
// and the byte offset, after the output for the frames before the damage. IoError when `out`
// fails.
Status InspectFile(const std::string& path, const InspectOptions& options, std::ostream& out);

// Command-line glue: splits argv into the flags (argv[0] first, for ParseCommandLine) and the
// file operands. Every fls-inspect flag is a switch, so any argument not starting with '-' is an
// operand, and so is every argument after "--". The pointers in *flags point into argv.
void SplitOperands(int argc, char** argv, std::vector<char*>* flags,
                   std::vector<std::string>* operands);

}  // namespace fls::inspect
