// CRC-32 as zlib computes it (CRC-32/ISO-HDLC: IEEE 802.3 polynomial, reflected, init and
// xorout ~0): a consumer checks our packets with zlib.crc32 / binascii.crc32 in Python.
// Our own table-driven implementation, so core needs no zlib; tests/unit/test_crc32.cpp
// checks it against zlib's crc32 byte for byte.
#pragma once

#include <cstdint>
#include <span>

namespace tagtruth::core {

// The CRC of bytes, continuing from crc, the CRC of what came before (0 to start), as
// zlib's crc32(crc, p, n): crc32Update(crc32(a), b) == crc32(a followed by b).
[[nodiscard]] std::uint32_t crc32Update(std::uint32_t crc,
                                        std::span<const std::uint8_t> bytes) noexcept;

[[nodiscard]] inline std::uint32_t crc32(std::span<const std::uint8_t> bytes) noexcept {
  return crc32Update(0, bytes);
}

}  // namespace tagtruth::core
