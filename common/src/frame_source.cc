#include "fls/common/frame_source.h"

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <span>
#include <utility>
#include <vector>

#include "fls/common/oculus_reader.h"
#include "fls/common/recording.h"

namespace fls {
namespace {

// Enough to tell the formats apart: the recording magic is 8 bytes, an Oculus header 16.
constexpr size_t kSniffBytes = std::max(sizeof(kRecordingMagic), kOculusHeaderBytes);

// Adapts a reader with Next() and status() (RecordingReader, OculusLogReader) to FrameSource.
template <typename Reader>
class ReaderSource : public FrameSource {
 public:
  ReaderSource(Reader reader, std::string description, uint64_t file_bytes)
      : reader_(std::move(reader)), description_(std::move(description)), file_bytes_(file_bytes) {}

  std::optional<SonarFrame> Next() override { return reader_.Next(); }
  const Status& status() const override { return reader_.status(); }
  std::string Describe() const override { return description_; }
  double Progress() const override {
    return file_bytes_ > 0 ? std::min(1.0, static_cast<double>(reader_.offset()) / file_bytes_)
                           : -1.0;
  }

 private:
  Reader reader_;
  std::string description_;
  uint64_t file_bytes_;
};

enum class Format { kRecording, kOculus, kNeither };

// Which reader the first bytes of a file call for. A file shorter than the sniff window goes to
// the reader whose format it begins like, so that reader reports it as truncated.
Format Sniff(std::span<const uint8_t> head) {
  if (LooksLikeRecording(head)) return Format::kRecording;
  if (LooksLikeOculusLog(head)) return Format::kOculus;
  if (head.size() < kSniffBytes && !head.empty()) {
    if (ParseRecordingPreamble(head).kind == RecordingPreambleParse::Kind::kNeedMore) {
      return Format::kRecording;
    }
    // Two bytes at least: the Oculus magic.
    if (head.size() >= 2 && ParseOculusMessage(head).kind == OculusParse::Kind::kNeedMore) {
      return Format::kOculus;
    }
  }
  return Format::kNeither;
}

}  // namespace

Result<std::unique_ptr<FrameSource>> OpenRecordedSource(const std::string& path) {
  std::error_code ec;
  const std::filesystem::file_status st = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(st)) {
    return Status::NotFound(path + ": cannot open: no such file");
  }
  if (!std::filesystem::is_regular_file(st)) {
    return Status::IoError(path + ": cannot open: not a regular file");
  }
  std::ifstream file(path, std::ios::binary);
  if (!file) return Status::IoError(path + ": cannot open: permission denied or unreadable");
  std::vector<uint8_t> head(kSniffBytes);
  file.read(reinterpret_cast<char*>(head.data()), static_cast<std::streamsize>(head.size()));
  if (file.bad()) return Status::IoError(path + ": read failed at byte offset 0");
  head.resize(static_cast<size_t>(file.gcount()));
  file.close();

  std::error_code size_error;
  const uint64_t file_bytes = std::filesystem::file_size(path, size_error);
  switch (Sniff(head)) {
    case Format::kRecording: {
      Result<RecordingReader> reader = RecordingReader::Open(path);
      if (!reader.ok()) return reader.status();
      return std::unique_ptr<FrameSource>(std::make_unique<ReaderSource<RecordingReader>>(
          std::move(reader).value(), "recording " + path, size_error ? 0 : file_bytes));
    }
    case Format::kOculus: {
      Result<OculusLogReader> reader = OculusLogReader::Open(path);
      if (!reader.ok()) return reader.status();
      return std::unique_ptr<FrameSource>(std::make_unique<ReaderSource<OculusLogReader>>(
          std::move(reader).value(), "Oculus log " + path, size_error ? 0 : file_bytes));
    }
    case Format::kNeither:
      break;
  }
  const std::string prefix = path + ": not a recording or an Oculus log at byte offset 0: ";
  if (head.empty()) {
    return Status::Corruption(prefix + "the file is empty");
  }
  if (head.size() < 2) {
    return Status::Corruption(prefix + "the file has only 1 byte");
  }
  return Status::Corruption(prefix + ParseRecordingPreamble(head).reason + "; " +
                            ParseOculusMessage(head).reason);
}

}  // namespace fls
