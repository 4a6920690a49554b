// The project's recording format (.flsrec): sonar frames with their navigation, as written by
// fls-sim and read by fls-subsea. A 20-byte preamble (magic, version, flags, CRC) and then
// length-delimited records, each a serialized fls.rec.Record (proto/fls/proto/recording.proto),
// optionally zstd-compressed, under a CRC-32C. Byte layout, versioning rules and limits are in
// docs/recording-format.md. Parsing is pure over bytes; the writer and the reader add file I/O
// and name the file and the byte offset in every error.
#pragma once

#include <cstddef>
#include <cstdint>
#include <fstream>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fls/common/geo.h"
#include "fls/common/sonar_frame.h"
#include "fls/common/status.h"

namespace fls {

// The first 8 bytes of every recording: "\x89FLSREC\n" (the non-ASCII first byte keeps it from
// being taken for text; the newline catches line-ending conversion).
inline constexpr uint8_t kRecordingMagic[8] = {0x89, 'F', 'L', 'S', 'R', 'E', 'C', '\n'};
inline constexpr size_t kRecordingPreambleBytes = 20;     // Magic, major, minor, flags, CRC.
inline constexpr size_t kRecordingRecordHeaderBytes = 8;  // Length u32 LE, CRC-32C u32 LE.
// The version this code writes. It reads any 1.x: newer minor versions only add what it may
// ignore; a newer major version is refused.
inline constexpr uint16_t kRecordingVersionMajor = 1;
inline constexpr uint16_t kRecordingVersionMinor = 0;

// Plausibility limits: anything beyond them is reported as corrupt, never allocated.
inline constexpr uint32_t kRecordingMaxRecordBytes = 64u << 20;  // Stored, and decompressed.
inline constexpr uint32_t kRecordingMaxRangeSamples = 65535;     // Image rows.
inline constexpr uint32_t kRecordingMaxBeams = 4096;             // Image columns.

// Body encodings: the first byte of a record's body.
enum class RecordEncoding : uint8_t { kRaw = 0, kZstd = 1 };

// What the whole recording is; the first record of the file. Text fields are UTF-8.
struct RecordingHeader {
  std::string writer;       // Program and version that wrote it, e.g. "fls-sim 0.4.0".
  std::string sonar_model;  // Of the frames; may be empty.
  std::optional<geo::LatLon> mission_origin;  // Origin of the local x/y frame, if known.
  std::string metadata_json;                  // A JSON object, or "" for none.
};

// The fixed 20 bytes at the start of the file.
struct RecordingPreamble {
  uint16_t version_major = 0;
  uint16_t version_minor = 0;
  // None are defined in 1.0 (written 0). A minor version may define bits that older readers
  // ignore; anything a reader must understand is a major version change.
  uint32_t flags = 0;
};

// The answer of ParseRecordingPreamble.
struct RecordingPreambleParse {
  enum class Kind {
    kGood,  // `preamble` holds it.
    kBad,   // Not a recording, or a damaged preamble: `reason` names the field's offset.
    kUnsupportedVersion,  // A recording of a major version this code cannot read: `preamble`
                          // holds the version, `reason` says which versions are readable.
    kNeedMore,            // Too few bytes to decide: call again with at least `needed` bytes.
  };
  Kind kind = Kind::kNeedMore;
  size_t needed = 0;
  std::string reason;
  RecordingPreamble preamble;
};

// Parses the preamble at bytes[0]. Checks the magic (kBad as soon as a given byte differs), then
// the major version (kUnsupportedVersion unless kRecordingVersionMajor; checked before the CRC
// because a new major version may lay out the rest differently), then the preamble CRC.
// Pure; any input gives an answer.
RecordingPreambleParse ParseRecordingPreamble(std::span<const uint8_t> bytes);

// True when `first_bytes` begin with the recording magic (needs at least 8 bytes), whatever the
// version: a file this reader cannot read (a newer major version) is still a recording.
bool LooksLikeRecording(std::span<const uint8_t> first_bytes);

// The answer of ParseRecord for the record starting at the bytes given.
struct RecordParse {
  enum class Kind {
    kGood,      // A valid record of type `type`; it is `consumed` bytes long.
    kBad,       // A damaged or invalid record: `reason` says what is wrong (offsets relative to
                // the record start).
    kNeedMore,  // Too few bytes to decide: call again with at least `needed` bytes. Only ever
                // asks for a record whose stated length is within kRecordingMaxRecordBytes.
  };
  enum class Type {
    kHeader,   // `header` holds it.
    kFrame,    // `frame` holds it.
    kEnd,      // `end_frame_count` holds the frame count it states.
    kUnknown,  // A record kind from a newer minor version: to be skipped.
  };
  Kind kind = Kind::kNeedMore;
  Type type = Type::kUnknown;
  size_t consumed = 0;  // kGood: 8 + body length.
  size_t needed = 0;    // kNeedMore: never less than the bytes given plus one.
  std::string reason;
  RecordingHeader header;
  SonarFrame frame;
  uint64_t end_frame_count = 0;
};

// Parses the record starting at bytes[0]: checks the length against kRecordingMaxRecordBytes,
// the CRC-32C, the body encoding, the decompressed size, the protobuf, and then every field of a
// Header or Frame (ValidateRecordingFrame). Pure and bounds-checked: any input gives an answer,
// never a crash, and allocations are bounded by the limits above.
RecordParse ParseRecord(std::span<const uint8_t> bytes);

// OK when `frame` can be recorded and read back: non-empty CV_8UC1 or CV_16UC1 image within the
// limits (rows, beams, and under kRecordingMaxRecordBytes), one bearing per beam, bearings finite,
// within +-180 deg and strictly ascending, range resolution and sound speed finite and positive,
// every other number finite, nav latitude and longitude in range, a known nav source, sonar_model
// UTF-8. Otherwise InvalidArgument naming the field.
Status ValidateRecordingFrame(const SonarFrame& frame);

// Options for RecordingWriter.
struct RecordingWriterOptions {
  bool compress = true;  // zstd each record body (else stored raw).
  int zstd_level = 3;    // 1..19.
};

// Writes a recording as a stream: the preamble and the Header record at Create, one record per
// Append (flushed to the operating system at once, so a crash loses at most the frame being
// written), and the End record at Close. The bytes depend only on the header, the frames and the
// options (nothing about the machine or the time of writing), so identical input gives an
// identical file. Not thread-safe; movable, not copyable.
class RecordingWriter {
 public:
  // Creates (or truncates) `path` and writes the preamble and `header`. InvalidArgument if the
  // header is invalid (metadata not a JSON object, origin out of range), IoError if the file
  // cannot be written.
  static Result<RecordingWriter> Create(const std::string& path, const RecordingHeader& header,
                                        const RecordingWriterOptions& options = {});

  RecordingWriter(RecordingWriter&&) = default;
  RecordingWriter& operator=(RecordingWriter&&) = default;
  RecordingWriter(const RecordingWriter&) = delete;
  RecordingWriter& operator=(const RecordingWriter&) = delete;
  // Closes the file without an End record when Close() was not called: readers then deliver
  // every frame and report the file as truncated, as after a crash.
  ~RecordingWriter() = default;

  // Appends one frame. InvalidArgument (nothing written) if ValidateRecordingFrame refuses it or
  // it is too big for one record; IoError if writing fails, after which every call fails.
  Status Append(const SonarFrame& frame);

  // Writes the End record and closes the file. Further calls to Append or Close fail.
  Status Close();

  uint64_t frames_written() const { return frames_written_; }
  uint64_t bytes_written() const { return offset_; }

 private:
  RecordingWriter(std::string path, std::ofstream file, RecordingWriterOptions options);
  Status WriteRecord(const std::vector<uint8_t>& record);

  std::string path_;
  std::ofstream file_;
  RecordingWriterOptions options_;
  uint64_t offset_ = 0;
  uint64_t frames_written_ = 0;
  bool closed_ = false;
  Status failed_;  // The first write error; sticky.
};

// Streams the frames of a recording, one record in memory at a time. Reading stops at the End
// record, or at the first damaged record; frames before the damage are delivered.
// Not thread-safe; movable, not copyable.
class RecordingReader {
 public:
  // Opens `path` and reads the preamble and the Header record. NotFound/IoError if it cannot be
  // read; Corruption naming byte offset 0 for a foreign or empty file, InvalidArgument naming
  // offset 8 for an unsupported (newer major) version, Corruption with the offset for a damaged
  // preamble or Header record.
  static Result<RecordingReader> Open(const std::string& path);

  RecordingReader(RecordingReader&&) = default;
  RecordingReader& operator=(RecordingReader&&) = default;
  RecordingReader(const RecordingReader&) = delete;
  RecordingReader& operator=(const RecordingReader&) = delete;

  const RecordingHeader& header() const { return header_; }
  const RecordingPreamble& preamble() const { return preamble_; }

  // The next frame, or nullopt at the End record or after damage (see status()).
  std::optional<SonarFrame> Next();

  // OK until damage or a read error; then one line naming the file and the byte offset of the
  // damaged record, e.g. "<path>: truncated record at byte offset 18342: its length field says
  // 9120 bytes, 877 remain after its 8-byte header". A file that ends without an End record is
  // reported as truncated at its end (the writer crashed or is still writing).
  const Status& status() const { return status_; }

  // Byte offset of the next record to read.
  uint64_t offset() const { return offset_; }
  uint64_t frames_read() const { return frames_read_; }

 private:
  RecordingReader(std::string path, std::ifstream file, uint64_t file_size);
  // Reads and parses the record at offset_ into *parse; on failure returns the error (which
  // names the file and offset) and leaves offset_ at the damaged record.
  Status ReadRecord(RecordParse* parse);
  std::optional<SonarFrame> Fail(Status status);

  std::string path_;
  std::ifstream file_;
  uint64_t file_size_ = 0;
  uint64_t offset_ = 0;
  uint64_t frames_read_ = 0;
  bool done_ = false;
  Status status_;
  RecordingPreamble preamble_;
  RecordingHeader header_;
  std::vector<uint8_t> buffer_;  // One record.
};

}  // namespace fls
