#include "fls/inspect/inspect.h"

#include <algorithm>
#include <cstdint>
#include <fstream>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "fls/common/frame_source.h"
#include "fls/common/recording.h"

namespace fls::inspect {
namespace {

using Json = nlohmann::ordered_json;

// "recording" or "oculus": OpenRecordedSource has accepted the file, so it is one of the two.
std::string FormatOf(const std::string& path) {
  std::vector<uint8_t> head(sizeof(kRecordingMagic));
  std::ifstream file(path, std::ios::binary);
  file.read(reinterpret_cast<char*>(head.data()), static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<size_t>(std::max<std::streamsize>(file.gcount(), 0)));
  return LooksLikeRecording(head) ? "recording" : "oculus";
}

// The smallest and largest of one integer figure over the frames.
class IntRange {
 public:
  void Add(int64_t v) {
    min_ = std::min(min_, v);
    max_ = std::max(max_, v);
  }
  // `key` when every frame had the same value, else key_min and key_max.
  void Put(const std::string& key, Json* j) const {
    if (min_ > max_) {
      (*j)[key] = nullptr;
    } else if (min_ == max_) {
      (*j)[key] = min_;
    } else {
      (*j)[key + "_min"] = min_;
      (*j)[key + "_max"] = max_;
    }
  }

 private:
  int64_t min_ = std::numeric_limits<int64_t>::max();
  int64_t max_ = std::numeric_limits<int64_t>::min();
};

// What --summary prints, gathered frame by frame.
class Summary {
 public:
  void Add(const SonarFrame& f) {
    if (frames_ == 0) {
      first_ping_id_ = f.ping_id;
      time_start_s_ = f.timestamp_s;
      sonar_model_ = f.sonar_model;
    }
    ++frames_;
    frames_with_nav_ += f.nav.has_value();
    last_ping_id_ = f.ping_id;
    time_end_s_ = f.timestamp_s;
    beams_.Add(f.beams());
    samples_.Add(f.samples());
    bits_.Add(f.image.depth() == CV_8U ? 8 : 16);
    range_max_m_ = std::max(range_max_m_, f.range_max_m());
  }

  Json ToJson(const std::string& path, const std::string& format, const Status& status) const {
    Json j;
    j["file"] = path;
    j["format"] = format;
    j["complete"] = status.ok();
    j["frames"] = frames_;
    j["frames_with_nav"] = frames_with_nav_;
    beams_.Put("beams", &j);
    samples_.Put("samples", &j);
    bits_.Put("bits", &j);
    if (frames_ > 0) {
      j["sonar_model"] = sonar_model_;
      j["first_ping_id"] = first_ping_id_;
      j["last_ping_id"] = last_ping_id_;
      j["time_start_s"] = time_start_s_;
      j["time_end_s"] = time_end_s_;
      j["duration_s"] = time_end_s_ - time_start_s_;
      j["range_max_m"] = range_max_m_;
    }
    if (format == "recording") {
      // The header has been read once already; reading it again costs one record.
      if (Result<RecordingReader> r = RecordingReader::Open(path); r.ok()) {
        j["writer"] = r->header().writer;
      }
    }
    if (!status.ok()) j["error"] = status.message();
    return j;
  }

 private:
  uint64_t frames_ = 0;
  uint64_t frames_with_nav_ = 0;
  uint64_t first_ping_id_ = 0;
  uint64_t last_ping_id_ = 0;
  double time_start_s_ = 0.0;
  double time_end_s_ = 0.0;
  double range_max_m_ = 0.0;
  std::string sonar_model_;
  IntRange beams_;
  IntRange samples_;
  IntRange bits_;
};

}  // namespace

Json FrameToJson(const SonarFrame& frame, const std::string& format) {
  Json j;
  j["format"] = format;
  j["ping_id"] = frame.ping_id;
  j["timestamp_s"] = frame.timestamp_s;
  j["sonar_model"] = frame.sonar_model;
  j["bits"] = frame.image.depth() == CV_8U ? 8 : 16;
  j["beams"] = frame.beams();
  j["samples"] = frame.samples();
  j["range_start_m"] = frame.range_start_m;
  j["range_resolution_m"] = frame.range_resolution_m;
  j["range_max_m"] = frame.range_max_m();
  if (frame.bearings_deg.empty()) {
    j["bearing_min_deg"] = nullptr;
    j["bearing_max_deg"] = nullptr;
  } else {
    // Bearings ascend (the frame model's invariant), but min/max do not rely on it.
    const auto [lo, hi] = std::minmax_element(frame.bearings_deg.begin(), frame.bearings_deg.end());
    j["bearing_min_deg"] = *lo;
    j["bearing_max_deg"] = *hi;
  }
  j["sound_speed_mps"] = frame.sound_speed_mps;
  j["range_m"] = frame.settings.range_m;
  j["gain_pct"] = frame.settings.gain_pct;
  j["tilt_deg"] = frame.settings.tilt_deg;
  j["has_nav"] = frame.nav.has_value();
  if (frame.nav) {
    const NavSample& n = *frame.nav;
    j["lat_deg"] = n.lat_deg;
    j["lon_deg"] = n.lon_deg;
    j["x_m"] = n.x_m;
    j["y_m"] = n.y_m;
    j["heading_deg"] = n.heading_deg;
    j["speed_mps"] = n.speed_mps;
    j["depth_m"] = n.depth_m;
    j["altitude_m"] = n.altitude_m;
    j["nav_source"] = NavSourceName(n.source);
  }
  return j;
}

Status InspectFile(const std::string& path, const InspectOptions& options, std::ostream& out) {
  Result<std::unique_ptr<FrameSource>> opened = OpenRecordedSource(path);
  if (!opened.ok()) return opened.status();
  FrameSource& source = **opened;
  const std::string format = FormatOf(path);

  Summary summary;
  while (std::optional<SonarFrame> frame = source.Next()) {
    if (options.summary) {
      summary.Add(*frame);
    } else {
      out << FrameToJson(*frame, format).dump() << '\n';
      if (!out)
        return Status::IoError("writing the line of frame " + std::to_string(frame->ping_id) +
                               " failed");
    }
  }
  if (options.summary) out << summary.ToJson(path, format, source.status()).dump() << '\n';
  out.flush();
  if (!out) return Status::IoError("writing the output failed");
  return source.status();
}

void SplitOperands(int argc, char** argv, std::vector<char*>* flags,
                   std::vector<std::string>* operands) {
  flags->clear();
  operands->clear();
  bool only_operands = false;
  for (int i = 0; i < argc; ++i) {
    const std::string arg = argv[i];
    if (i == 0) {
      flags->push_back(argv[i]);
    } else if (!only_operands && arg == "--") {
      only_operands = true;
    } else if (only_operands || arg.empty() || arg[0] != '-') {
      operands->push_back(arg);
    } else {
      flags->push_back(argv[i]);
    }
  }
}

}  // namespace fls::inspect
