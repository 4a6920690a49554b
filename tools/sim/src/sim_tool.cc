#include "fls/simtool/sim_tool.h"

#include <google/protobuf/text_format.h>

#include <cmath>
#include <filesystem>
#include <iostream>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "fls/common/cli.h"
#include "fls/common/files.h"
#include "fls/common/recording.h"
#include "fls/sim/simulator.h"
#include "fls/simtool/preview.h"

namespace fls::simtool {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

// Mine-like targets inside the fan of the current ping.
int TargetsInView(const sim::Simulator& sim, double range_m, double half_fov_deg, double pan_deg) {
  int n = 0;
  const sim::TruePose& p = sim.true_pose();
  for (const sim::SeabedObject& o : sim.objects()) {
    if (!o.mine_like) continue;
    const double dx = o.x_m - p.x_m, dy = o.y_m - p.y_m;
    const double h = (p.heading_deg + pan_deg) * kDegToRad;
    const double fwd = dx * std::sin(h) + dy * std::cos(h);
    const double stb = dx * std::cos(h) - dy * std::sin(h);
    if (std::hypot(fwd, stb) < 0.9 * range_m && fwd > 0 &&
        std::abs(std::atan2(stb, fwd) / kDegToRad) < half_fov_deg - 5) {
      ++n;
    }
  }
  return n;
}

}  // namespace

Status RunSimTool(const SimToolOptions& o) {
  auto created = sim::Simulator::Create(o.sim, o.origin);
  if (!created.ok()) return created.status();
  sim::Simulator& sim = *created.value();

  RecordingHeader header;
  header.writer = std::string("fls-sim ") + VersionString();
  header.sonar_model = sim.model().name;
  header.mission_origin = o.origin;
  std::string config_text;
  google::protobuf::TextFormat::PrintToString(o.sim, &config_text);
  header.metadata_json = nlohmann::json{
      {"scenario", o.sim.scenario()},
      {"seed", o.sim.seed()},
      {"simulator_config",
       config_text}}.dump();
  auto writer = RecordingWriter::Create(o.out_path, header);
  if (!writer.ok()) return writer.status();

  cv::Mat preview;
  int best_in_view = -1;
  uint64_t frames = 0;
  while (auto frame = sim.Next()) {
    if (Status s = writer->Append(*frame); !s.ok()) return s;
    if (!o.preview_path.empty()) {
      const bool chosen =
          o.preview_frame >= 0 ? static_cast<int64_t>(frame->ping_id) == o.preview_frame : false;
      const int in_view = o.preview_frame < 0
                              ? TargetsInView(sim, frame->range_max_m(), sim.model().fov_deg / 2,
                                              frame->mount.pan_deg)
                              : 0;
      if (chosen || (o.preview_frame < 0 && in_view > best_in_view)) {
        best_in_view = in_view;
        preview = RenderPreview(*frame, sim);
      }
    }
    ++frames;
    if (!o.quiet && frames % 100 == 0)
      std::cerr << "\rfls-sim: " << frames << " frames" << std::flush;
  }
  if (!o.quiet && frames >= 100) std::cerr << "\n";
  if (Status s = writer->Close(); !s.ok()) return s;
  if (!o.truth_path.empty()) {
    if (Status s = WriteJsonFile(o.truth_path, sim.TruthJson()); !s.ok()) return s;
  }
  if (!o.preview_path.empty()) {
    if (preview.empty()) {
      return Status::InvalidArgument("--preview-frame " + std::to_string(o.preview_frame) +
                                     " is past the last frame");
    }
    // PNG unless the name asks for JPEG (smaller, for documents).
    const std::string ext = std::filesystem::path(o.preview_path).extension().string();
    const bool jpeg = ext == ".jpg" || ext == ".jpeg";
    std::vector<uint8_t> bytes;
    if (!cv::imencode(jpeg ? ".jpg" : ".png", preview, bytes, {cv::IMWRITE_JPEG_QUALITY, 90})) {
      return Status::IoError(o.preview_path + ": image encoding failed");
    }
    if (Status s = WriteFileAtomic(o.preview_path, bytes); !s.ok()) return s;
  }
  return Status::Ok();
}

}  // namespace fls::simtool
