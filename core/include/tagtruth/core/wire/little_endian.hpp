// Little-endian byte order for the wire and storage formats (telemetry packet, MAVLink,
// calibration record), independent of the host's byte order and alignment.
#pragma once

#include <cstddef>
#include <cstdint>
#include <type_traits>

namespace tagtruth::core {

// Writes v's sizeof(U) bytes at p, least significant first.
template <typename U>
constexpr void storeLe(std::uint8_t* p, U v) {
  static_assert(std::is_unsigned_v<U>, "unsigned integers only (bit_cast others first)");
  for (std::size_t i = 0; i < sizeof(U); ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}

// Reads sizeof(U) bytes at p, least significant first.
template <typename U>
[[nodiscard]] constexpr U loadLe(const std::uint8_t* p) {
  static_assert(std::is_unsigned_v<U>, "unsigned integers only (bit_cast others first)");
  U v = 0;
  for (std::size_t i = 0; i < sizeof(U); ++i)
    v = static_cast<U>(v | (static_cast<U>(p[i]) << (8 * i)));
  return v;
}

}  // namespace tagtruth::core
