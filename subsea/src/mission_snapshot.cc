#include "fls/subsea/mission_snapshot.h"

#include <zstd.h>

#include <algorithm>
#include <memory>

#include "fls/common/byte_codec.h"
#include "fls/common/crc32c.h"
#include "fls/common/image_codec.h"

namespace fls::subsea {
namespace {

constexpr uint32_t kMagic = 0x4e534c46;
constexpr uint32_t kVersion = 1;
constexpr size_t kHeaderBytes = 20;
// Snapshots are written often and read once: speed over size.
constexpr int kZstdLevel = 1;

}  // namespace

Result<std::vector<uint8_t>> EncodeMissionSnapshot(const MissionSnapshot& s) {
  // The body is the fields, then the vehicle's state with its length: compressed as two
  // inputs of one frame, so the (large) state is not copied to sit behind the fields.
  ByteWriter fields;
  fields.U64(s.steps);
  fields.U64(s.pings);
  fields.F64(s.mission_time_s);
  fields.String(s.mission);
  fields.U32(static_cast<uint32_t>(s.vehicle.size()));
  const std::vector<uint8_t> head = fields.Take();
  const size_t plain = head.size() + s.vehicle.size();
  std::vector<uint8_t> out(kHeaderBytes + ZSTD_compressBound(plain));
  std::unique_ptr<ZSTD_CCtx, size_t (*)(ZSTD_CCtx*)> cctx(ZSTD_createCCtx(), ZSTD_freeCCtx);
  if (!cctx) return Status::IoError("zstd: cannot make a compression context");
  ZSTD_CCtx_setParameter(cctx.get(), ZSTD_c_compressionLevel, kZstdLevel);
  ZSTD_CCtx_setPledgedSrcSize(cctx.get(), plain);
  ZSTD_outBuffer dst{out.data() + kHeaderBytes, out.size() - kHeaderBytes, 0};
  for (const std::vector<uint8_t>* part : {&head, &s.vehicle}) {
    const bool last = part == &s.vehicle;
    ZSTD_inBuffer src{part->data(), part->size(), 0};
    size_t left = 0;
    do {
      left = ZSTD_compressStream2(cctx.get(), &dst, &src, last ? ZSTD_e_end : ZSTD_e_continue);
      if (ZSTD_isError(left)) return Status::IoError(std::string("zstd: ") + ZSTD_getErrorName(left));
    } while (last ? left != 0 : src.pos < src.size);
  }
  out.resize(kHeaderBytes + dst.pos);
  ByteWriter header;
  header.U32(kMagic);
  header.U32(kVersion);
  header.U64(plain);
  header.U32(Crc32c(std::span(out).subspan(kHeaderBytes)));
  const std::vector<uint8_t> h = header.Take();
  std::copy(h.begin(), h.end(), out.begin());
  return out;
}

Result<MissionSnapshot> DecodeMissionSnapshot(std::span<const uint8_t> bytes,
                                              uint64_t max_body_bytes) {
  ByteReader head(bytes);
  uint32_t magic = 0, version = 0, crc = 0;
  uint64_t size = 0;
  head.U32(&magic, "magic");
  head.U32(&version, "version");
  head.U64(&size, "body size");
  head.U32(&crc, "CRC-32C");
  if (!head.ok()) return Status::Corruption(head.error());
  if (magic != kMagic) return Status::Corruption("not a mission snapshot (magic) at byte 0");
  if (version != kVersion) {
    return Status::Corruption("snapshot version " + std::to_string(version) + ", this build reads " +
                              std::to_string(kVersion) + " at byte 4");
  }
  if (size > max_body_bytes) {
    return Status::Corruption("body of " + std::to_string(size) + " bytes, more than the " +
                              std::to_string(max_body_bytes) + " allowed at byte 8");
  }
  const std::span<const uint8_t> packed = bytes.subspan(kHeaderBytes);
  if (Crc32c(packed) != crc) {
    return Status::Corruption("the body fails its CRC-32C (at byte " +
                              std::to_string(kHeaderBytes) + ", " +
                              std::to_string(packed.size()) + " bytes)");
  }
  auto plain = ZstdDecompress(packed, size);
  if (!plain.ok()) return plain.status().WithContext("the body at byte 20");
  if (plain->size() != size) {
    return Status::Corruption("the body is " + std::to_string(plain->size()) +
                              " bytes, the header says " + std::to_string(size));
  }
  MissionSnapshot s;
  ByteReader r(*plain);
  r.U64(&s.steps, "steps");
  r.U64(&s.pings, "pings");
  r.F64(&s.mission_time_s, "mission time");
  r.String(&s.mission, "mission config");
  r.Bytes(&s.vehicle, "vehicle state");
  if (!r.ok()) return Status::Corruption("body: " + r.error());
  if (r.remaining() != 0) {
    return Status::Corruption("body: " + std::to_string(r.remaining()) +
                              " bytes after its end at byte " + std::to_string(r.offset()));
  }
  return s;
}

}  // namespace fls::subsea
