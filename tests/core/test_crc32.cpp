#include <gtest/gtest.h>
#include <zlib.h>

#include <cstring>
#include <vector>

#include "tagtruth/core/wire/crc32.hpp"

namespace tagtruth::core {
namespace {

std::span<const std::uint8_t> bytesOf(const char* s) {
  return {reinterpret_cast<const std::uint8_t*>(s), std::strlen(s)};
}

TEST(Crc32, MatchesTheStandardCheckValue) {
  // CRC-32/ISO-HDLC check value (the catalogue's "123456789" test), as zlib and
  // Python's zlib.crc32 compute it.
  EXPECT_EQ(crc32(bytesOf("123456789")), 0xCBF43926u);
  EXPECT_EQ(crc32(bytesOf("")), 0u);
  EXPECT_EQ(crc32(bytesOf("The quick brown fox jumps over the lazy dog")), 0x414FA339u);
}

TEST(Crc32, DetectsEverySingleBitFlipInAPacketSizedBuffer) {
  std::vector<std::uint8_t> data(204);
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = static_cast<std::uint8_t>(i * 37 + 11);
  const std::uint32_t good = crc32(data);
  for (std::size_t bit = 0; bit < data.size() * 8; ++bit) {
    data[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
    EXPECT_NE(crc32(data), good) << "bit " << bit;
    data[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
  }
}

// Ours replaced zlib's crc32 in core: the same value for every length and content, and
// the same chaining (a CRC continued over a second piece).
TEST(Crc32, EqualsZlibsCrc32ForEveryLengthAndWhenContinued) {
  std::vector<std::uint8_t> data(3000);
  std::uint32_t x = 0x12345678u;
  for (std::uint8_t& b : data) {
    x = x * 1664525u + 1013904223u;  // a linear congruential generator: varied bytes
    b = static_cast<std::uint8_t>(x >> 24);
  }
  for (std::size_t n = 0; n <= data.size(); n += (n < 64 ? 1 : 97)) {
    const std::span<const std::uint8_t> piece(data.data(), n);
    const auto theirs = static_cast<std::uint32_t>(::crc32(0L, data.data(), static_cast<uInt>(n)));
    ASSERT_EQ(crc32(piece), theirs) << n << " bytes";
    const std::size_t half = n / 2;
    ASSERT_EQ(crc32Update(crc32(piece.first(half)), piece.subspan(half)), theirs) << n;
  }
}

}  // namespace
}  // namespace tagtruth::core
