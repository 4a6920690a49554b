// The bounds on every size that a file, a flag, a config or a message can set, in one place
// (docs/limits.md lists them with their reasons). A value is checked where it enters: a flag
// or config at start (exit 2), a frame or a message when it arrives (refused, counted, logged),
// so nothing downstream allocates in proportion to a number it was handed.
#pragma once

#include <cstdint>
#include <string>

#include "fls/common/sonar_frame.h"
#include "fls/common/status.h"

namespace fls::limits {

// Sonar frames, whatever their source (simulator, recordings, Oculus and ARIS files, a live
// sonar). Forward-looking sonars have at most a few hundred beams, a few thousand samples per
// beam and ranges of a few hundred metres; these bounds leave a wide margin above them.
inline constexpr int kMaxBeams = 2048;
inline constexpr int kMaxSamples = 16384;
inline constexpr double kMaxRangeM = 1000.0;         // The far end of a ping.
inline constexpr double kMaxRangeResolutionM = 1.0;  // The range step between samples.
inline constexpr double kMaxFieldOfViewDeg = 180.0;  // First to last beam.
inline constexpr double kMaxSoundSpeedMps = 2500.0;

// Mosaic cells. A cell finer than a quarter of the range resolution holds no more information,
// only more cells; and one ping may touch at most kMaxCellsPerPing cells of its fan's bounding
// box (the projector's tables and the tiles a ping creates grow with it).
inline constexpr double kMinCellOverRangeResolution = 0.25;
inline constexpr double kMinCellM = 0.001;
inline constexpr double kMaxCellM = 100.0;
inline constexpr double kMaxCellsPerPing = 64.0 * 1024 * 1024;

// A partial mosaic as it arrives at the station: its cells before decoding, and its side in
// metres (a partial spans one swath, tens to hundreds of metres).
inline constexpr uint64_t kMaxPartialCells = 16'000'000;
inline constexpr double kMaxPartialSideM = 5000.0;
// Cells of the global grid a partial may cover once resampled onto it (a partial of coarse
// cells onto a fine global grid).
inline constexpr uint64_t kMaxResampledCells = 64'000'000;

// The station's operating area: partials outside it are refused, so its global mosaic's extent
// is bounded whatever arrives. Default radius around the first fix heard, and the largest
// radius a config may set.
inline constexpr double kDefaultOperatingRadiusM = 5000.0;
inline constexpr double kMaxOperatingRadiusM = 100000.0;
// The largest raster an export writes; a larger mosaic is exported at coarser cells (whole
// multiples of its own), so an export never allocates more than this many cells.
inline constexpr uint64_t kMaxExportCells = 64'000'000;

// Text files read whole at start (configs, command scripts): regular files only, at most this.
inline constexpr uint64_t kMaxTextFileBytes = 4 * 1024 * 1024;

// OK if every size in `frame` is within the bounds above; else the field, its value and the
// bound (frame named by its ping id).
Status CheckFrame(const SonarFrame& frame);

// An upper bound on the cells of the grid-aligned box of `frame`'s fan (from the sonar to its
// far range, the near range at `near_cut_m` when that is farther than its own) at `cell_m`,
// whatever the heading: what projecting one ping allocates.
double FanBoxCells(const SonarFrame& frame, double cell_m, double near_cut_m = 0.0);

// OK if `cell_m` suits `frame`: within [kMinCellM, kMaxCellM), at least
// kMinCellOverRangeResolution of its range resolution, and its fan within kMaxCellsPerPing
// cells. The error names `what` (a flag or a field), the value, the bound and the finest cell
// that would do.
Status CheckCellForFrame(double cell_m, const SonarFrame& frame, double near_cut_m,
                         const std::string& what);

// "%g" of a value, for messages.
std::string Num(double value);

}  // namespace fls::limits
