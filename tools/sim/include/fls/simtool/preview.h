// fls-sim's preview: a ping's polar image and its fan (Cartesian) view side by side, with the
// true targets marked, so a person sees what the simulator makes.
#pragma once

#include <opencv2/core.hpp>

#include "fls/common/sonar_frame.h"
#include "fls/sim/simulator.h"

namespace fls::simtool {

// A BGR picture of `frame` (made by `sim` at its current true pose): left the polar image
// (beams across, range up), right the fan seen from above (sonar at the bottom, north-up is
// not implied: the sonar's axis points up). Mine-like targets are circled in red, clutter in
// yellow; the labels give the target ids.
cv::Mat RenderPreview(const SonarFrame& frame, const sim::Simulator& sim);

}  // namespace fls::simtool
