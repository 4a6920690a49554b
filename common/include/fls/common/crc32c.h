#pragma once

#include <cstdint>
#include <span>

namespace fls {

// CRC-32C (Castagnoli), as in iSCSI and leveldb. `seed` chains calls: Crc32c(b, Crc32c(a)).
uint32_t Crc32c(std::span<const uint8_t> bytes, uint32_t seed = 0);

}  // namespace fls
