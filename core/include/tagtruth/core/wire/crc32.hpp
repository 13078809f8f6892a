// CRC-32 as zlib computes it (IEEE 802.3 polynomial, reflected, init and xorout ~0):
// a consumer checks our packets with zlib.crc32 / binascii.crc32 in Python.
#pragma once

#include <cstdint>
#include <span>

namespace tagtruth::core {

[[nodiscard]] std::uint32_t crc32(std::span<const std::uint8_t> bytes);

}  // namespace tagtruth::core
