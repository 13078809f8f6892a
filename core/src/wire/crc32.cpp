#include "tagtruth/core/wire/crc32.hpp"

#include <zlib.h>

#include <limits>

namespace tagtruth::core {

std::uint32_t crc32(std::span<const std::uint8_t> bytes) {
  uLong crc = ::crc32(0L, Z_NULL, 0);
  const Bytef* p = bytes.data();
  std::size_t left = bytes.size();
  // zlib takes uInt lengths: feed very large inputs in pieces.
  constexpr std::size_t kChunk = std::numeric_limits<uInt>::max();
  while (left > 0) {
    const std::size_t n = left < kChunk ? left : kChunk;
    crc = ::crc32(crc, p, static_cast<uInt>(n));
    p += n;
    left -= n;
  }
  return static_cast<std::uint32_t>(crc);
}

}  // namespace tagtruth::core
