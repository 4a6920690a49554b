// Where frames come from: the simulator, a recording in the project's format, or an Oculus log.
// All yield the same SonarFrame, so everything downstream is tested on simulated data and runs
// on real data.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "fls/common/sonar_frame.h"
#include "fls/common/status.h"

namespace fls {

class FrameSource {
 public:
  virtual ~FrameSource() = default;

  // The next frame, or nullopt at the end or after damage (then status() says what and where).
  virtual std::optional<SonarFrame> Next() = 0;
  // OK until damage or a read error; then one line naming the file and the byte offset.
  virtual const Status& status() const = 0;
  // A short description for logs, e.g. "recording mission.flsrec" or "simulator blueview-p900-130".
  virtual std::string Describe() const = 0;
  // How far through its frames the source is, 0..1, or a negative value when unknown.
  virtual double Progress() const { return -1.0; }

  // Live control, for sources that have a real (or simulated) sonar behind them. A recording
  // cannot change what was recorded: the default answers with an error that says so.
  virtual Status SetRange(double /*range_m*/) {
    return Status::Unavailable(Describe() + " cannot change the sonar's range");
  }
  virtual Status SetTilt(double /*tilt_deg*/) {
    return Status::Unavailable(Describe() + " cannot change the sonar's tilt");
  }
};

// Opens a recorded file, telling the format from its first bytes: the project's recording
// format (common/recording.h) or an Oculus simple-ping log (common/oculus_reader.h). An error
// names the file; a file of neither format is refused at byte offset 0.
Result<std::unique_ptr<FrameSource>> OpenRecordedSource(const std::string& path);

}  // namespace fls
