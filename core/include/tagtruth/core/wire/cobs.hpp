// Consistent Overhead Byte Stuffing (Cheshire & Baker, "Consistent Overhead Byte
// Stuffing", IEEE/ACM Trans. Networking 7(2), 1999). Encoded data contains no 0x00, so
// 0x00 delimits frames on a serial line and a reader resynchronises at the next 0x00
// after garbage or a lost byte. Overhead: at most one byte per 254, plus one.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace tagtruth::core {

inline constexpr std::uint8_t kCobsDelimiter = 0x00;

// Worst-case encoded size of n bytes (without the delimiter).
[[nodiscard]] constexpr std::size_t cobsMaxEncodedSize(std::size_t n) {
  return n + n / 254 + 1;
}

// Encodes `in` into `out` (no delimiter appended). Returns the encoded size, or 0 when
// `out` is too small.
[[nodiscard]] std::size_t cobsEncode(std::span<const std::uint8_t> in, std::span<std::uint8_t> out);

// Decodes one frame (without its delimiter). Returns the decoded size, or -1 when the
// input is not valid COBS (contains 0x00, a code byte runs past the end) or `out` is
// too small.
[[nodiscard]] std::ptrdiff_t cobsDecode(std::span<const std::uint8_t> in,
                                        std::span<std::uint8_t> out);

}  // namespace tagtruth::core
