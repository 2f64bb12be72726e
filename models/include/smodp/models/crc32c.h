// CRC-32C (Castagnoli), the checksum of every data segment of a .smodp file.
#pragma once

#include <cstddef>
#include <cstdint>

namespace smodp::models {

// Continues a CRC: crc32c(crc32c(0, a), b) == crc32c over a then b.
uint32_t crc32c(uint32_t crc, const void* data, size_t n);

}  // namespace smodp::models
