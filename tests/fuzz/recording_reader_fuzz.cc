// The recording reader (common/recording.h) on any file: the pure parsers walked over the bytes
// as the reader walks a file, then RecordingReader itself on the same bytes (a file in memory).
// Checks: a parse never claims more bytes than it was given, asks for more only when it needs
// them (and not past the record limit), every frame it accepts passes ValidateRecordingFrame,
// and the reader delivers exactly the frames of the pure walk and stops where it does. The
// input is run as it is and again with the preamble's and every record's CRC repaired, so that
// mutations reach zstd, the protobuf and the field checks.
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "fls/common/crc32c.h"
#include "fls/common/recording.h"
#include "fuzz_support.h"

namespace fls {
namespace {

uint32_t GetU32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | static_cast<uint32_t>(p[1]) << 8 |
         static_cast<uint32_t>(p[2]) << 16 | static_cast<uint32_t>(p[3]) << 24;
}

void PutU32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}

// Rewrites the preamble CRC and the CRC of every record that is all there (layout in
// docs/recording-format.md); true if anything changed.
bool RepairChecksums(std::vector<uint8_t>* bytes) {
  std::span<uint8_t> b(*bytes);
  if (b.size() < kRecordingPreambleBytes) return false;
  bool changed = false;
  const uint32_t preamble_crc = Crc32c(b.first(16));
  changed |= GetU32(&b[16]) != preamble_crc;
  PutU32(&b[16], preamble_crc);
  for (size_t at = kRecordingPreambleBytes; b.size() - at >= kRecordingRecordHeaderBytes;) {
    const uint32_t length = GetU32(&b[at]);
    if (length > b.size() - at - kRecordingRecordHeaderBytes) break;
    const uint32_t crc =
        Crc32c(b.subspan(at + kRecordingRecordHeaderBytes, length), Crc32c(b.subspan(at, 4)));
    changed |= GetU32(&b[at + 4]) != crc;
    PutU32(&b[at + 4], crc);
    at += kRecordingRecordHeaderBytes + length;
  }
  return changed;
}

// What the reader should make of a file, from the pure parsers alone.
struct Walk {
  bool opens = false;              // Preamble and Header record good.
  std::vector<uint64_t> ping_ids;  // Frames before the first damage or the End record.
  bool clean_end = false;          // A matching End record, and nothing after it.
};

Walk WalkRecords(std::span<const uint8_t> file) {
  Walk w;
  const RecordingPreambleParse pre = ParseRecordingPreamble(file);
  if (pre.kind == RecordingPreambleParse::Kind::kNeedMore) {
    FLS_FUZZ_CHECK(pre.needed > file.size() && pre.needed <= kRecordingPreambleBytes,
                   "preamble needed");
  }
  if (pre.kind != RecordingPreambleParse::Kind::kGood) return w;
  FLS_FUZZ_CHECK(file.size() >= kRecordingPreambleBytes, "a good preamble from fewer bytes");
  size_t at = kRecordingPreambleBytes;
  for (bool first = true;; first = false) {
    const std::span<const uint8_t> rest = file.subspan(at);
    const RecordParse p = ParseRecord(rest);
    if (p.kind == RecordParse::Kind::kNeedMore) {
      FLS_FUZZ_CHECK(p.needed > rest.size(), "asked for bytes it had");
      FLS_FUZZ_CHECK(p.needed <= kRecordingRecordHeaderBytes + kRecordingMaxRecordBytes,
                     "asked for more than a record may hold");
      return w;
    }
    if (p.kind == RecordParse::Kind::kBad) {
      FLS_FUZZ_CHECK(!p.reason.empty(), "a bad record without a reason");
      return w;
    }
    FLS_FUZZ_CHECK(p.consumed > kRecordingRecordHeaderBytes && p.consumed <= rest.size(),
                   "a good record's size");
    if (first) {
      if (p.type != RecordParse::Type::kHeader) return w;
      w.opens = true;
    } else if (p.type == RecordParse::Type::kFrame) {
      const Status valid = ValidateRecordingFrame(p.frame);
      FLS_FUZZ_CHECK(valid.ok(),
                     "the parser accepted a frame the writer refuses: " + valid.message());
      w.ping_ids.push_back(p.frame.ping_id);
    } else if (p.type == RecordParse::Type::kHeader) {
      return w;
    } else if (p.type == RecordParse::Type::kEnd) {
      w.clean_end = p.end_frame_count == w.ping_ids.size() && at + p.consumed == file.size();
      return w;
    }
    at += p.consumed;
  }
}

void Check(std::span<const uint8_t> file) {
  const Walk expected = WalkRecords(file);
  const fuzz::MemoryFile memory(file);
  auto reader = RecordingReader::Open(memory.path());
  FLS_FUZZ_CHECK(reader.ok() == expected.opens,
                 "Open disagrees with the parsers: " + reader.status().message());
  if (!reader.ok()) return;
  std::vector<uint64_t> ping_ids;
  while (const auto frame = reader->Next()) ping_ids.push_back(frame->ping_id);
  FLS_FUZZ_CHECK(ping_ids == expected.ping_ids, "the reader delivered other frames");
  FLS_FUZZ_CHECK(reader->status().ok() == expected.clean_end,
                 "the reader's end disagrees with the parsers: " + reader->status().message());
  FLS_FUZZ_CHECK(reader->offset() <= file.size(), "the reader's offset is past the end");
}

}  // namespace
}  // namespace fls

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::span<const uint8_t> input(data, size);
  fls::Check(input);
  std::vector<uint8_t> repaired(input.begin(), input.end());
  if (fls::RepairChecksums(&repaired)) fls::Check(repaired);
  return 0;
}
