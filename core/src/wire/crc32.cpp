#include "tagtruth/core/wire/crc32.hpp"

#include <array>
#include <cstddef>

namespace tagtruth::core {

namespace {

constexpr std::uint32_t kPolynomialReflected = 0xEDB88320u;

// One table entry per byte value: the byte shifted through the reflected register
// (Sarwate's byte-at-a-time algorithm).
constexpr std::array<std::uint32_t, 256> makeTable() {
  std::array<std::uint32_t, 256> table{};
  for (std::uint32_t b = 0; b < 256; ++b) {
    std::uint32_t c = b;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? kPolynomialReflected ^ (c >> 1) : c >> 1;
    table[b] = c;
  }
  return table;
}

constexpr std::array<std::uint32_t, 256> kTable = makeTable();

}  // namespace

std::uint32_t crc32Update(std::uint32_t crc, std::span<const std::uint8_t> bytes) noexcept {
  std::uint32_t c = ~crc;
  for (const std::uint8_t b : bytes) c = kTable[(c ^ b) & 0xFFu] ^ (c >> 8);
  return ~c;
}

}  // namespace tagtruth::core
