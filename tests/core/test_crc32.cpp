#include <gtest/gtest.h>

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

}  // namespace
}  // namespace tagtruth::core
