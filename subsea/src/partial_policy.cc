#include "fls/subsea/partial_policy.h"

#include "fls/common/byte_codec.h"

#include <algorithm>
#include <cmath>

namespace fls::subsea {
namespace {

bool Within(double x, double y, double cx, double cy, double r) {
  return std::hypot(x - cx, y - cy) <= r;
}

}  // namespace

PartialPolicy::PartialPolicy(PartialPolicyConfig config) : config_(std::move(config)) {}

void PartialPolicy::Reset() { frames_ = 0; }

void PartialPolicy::StartPartial(double heading_deg) {
  frames_ = 0;
  last_unwrapped_deg_ = min_deg_ = max_deg_ = heading_deg;
}

void PartialPolicy::AddHeading(double heading_deg) {
  if (frames_ == 0) {
    StartPartial(heading_deg);
  } else {
    // Unwrapped against the previous frame, so a full orbit counts 360 degrees.
    last_unwrapped_deg_ += std::remainder(heading_deg - last_unwrapped_deg_, 360.0);
    min_deg_ = std::min(min_deg_, last_unwrapped_deg_);
    max_deg_ = std::max(max_deg_, last_unwrapped_deg_);
  }
  ++frames_;
}

PartialPolicy::Action PartialPolicy::OnFrame(double x_m, double y_m, double heading_deg) {
  bool closes_gate = false;
  if (!config_.gates.empty()) {
    if (!open_gate_) {
      for (size_t i = 0; i < config_.gates.size(); ++i) {
        const PartialGateLocal& g = config_.gates[i];
        if (Within(x_m, y_m, g.start_x_m, g.start_y_m, g.radius_m)) {
          open_gate_ = i;
          frames_ = 0;
          break;
        }
      }
      if (!open_gate_) return {};
    } else {
      const PartialGateLocal& g = config_.gates[*open_gate_];
      closes_gate = Within(x_m, y_m, g.stop_x_m, g.stop_y_m, g.radius_m);
    }
  }
  bool publish_first = false;
  if (config_.max_heading_span_deg > 0 && frames_ > 0) {
    const double h = last_unwrapped_deg_ + std::remainder(heading_deg - last_unwrapped_deg_, 360.0);
    const double span = std::max(max_deg_, h) - std::min(min_deg_, h);
    publish_first = span > config_.max_heading_span_deg;
  }
  if (publish_first) frames_ = 0;
  AddHeading(heading_deg);
  const bool full = config_.every_frames > 0 && frames_ >= config_.every_frames;
  if (closes_gate) open_gate_.reset();
  if (closes_gate || full) frames_ = 0;
  return {publish_first, true, closes_gate || full};
}

void PartialPolicy::SaveState(ByteWriter& w) const {
  w.U32(frames_);
  w.F64(last_unwrapped_deg_);
  w.F64(min_deg_);
  w.F64(max_deg_);
  w.Bool(open_gate_.has_value());
  w.U64(open_gate_.value_or(0));
}

bool PartialPolicy::LoadState(ByteReader& r) {
  bool gate = false;
  uint64_t g = 0;
  r.U32(&frames_, "partial policy frames");
  r.F64(&last_unwrapped_deg_, "partial policy heading");
  r.F64(&min_deg_, "partial policy min heading");
  r.F64(&max_deg_, "partial policy max heading");
  r.Bool(&gate, "partial policy gate open");
  r.U64(&g, "partial policy gate");
  if (!r.ok()) return false;
  if (gate && g >= config_.gates.size()) {
    return r.Fail("partial policy gate " + std::to_string(g) + " of " +
                  std::to_string(config_.gates.size()) + " gates");
  }
  open_gate_ = gate ? std::optional<size_t>(g) : std::nullopt;
  return true;
}

}  // namespace fls::subsea
