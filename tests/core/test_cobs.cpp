#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "tagtruth/core/wire/cobs.hpp"

namespace tagtruth::core {
namespace {

using Bytes = std::vector<std::uint8_t>;

Bytes encode(const Bytes& in) {
  Bytes out(cobsMaxEncodedSize(in.size()));
  const std::size_t n = cobsEncode(in, out);
  EXPECT_GT(n, 0u);
  out.resize(n);
  return out;
}

Bytes decode(const Bytes& in, bool* ok = nullptr) {
  Bytes out(in.size() + 1);
  const std::ptrdiff_t n = cobsDecode(in, out);
  if (ok) *ok = n >= 0;
  out.resize(n < 0 ? 0 : static_cast<std::size_t>(n));
  return out;
}

TEST(Cobs, EncodesThePaperExamples) {
  // The textbook examples of the encoding (worked by hand from the algorithm).
  EXPECT_EQ(encode({0x00}), (Bytes{0x01, 0x01}));
  EXPECT_EQ(encode({0x00, 0x00}), (Bytes{0x01, 0x01, 0x01}));
  EXPECT_EQ(encode({0x11, 0x22, 0x00, 0x33}), (Bytes{0x03, 0x11, 0x22, 0x02, 0x33}));
  EXPECT_EQ(encode({0x11, 0x22, 0x33, 0x44}), (Bytes{0x05, 0x11, 0x22, 0x33, 0x44}));
  EXPECT_EQ(encode({0x11, 0x00, 0x00, 0x00}), (Bytes{0x02, 0x11, 0x01, 0x01, 0x01}));
  EXPECT_EQ(encode({}), (Bytes{0x01}));
}

TEST(Cobs, LongRunsSplitIntoBlocksOf254) {
  Bytes in(600);
  for (std::size_t i = 0; i < in.size(); ++i) in[i] = static_cast<std::uint8_t>(i % 255 + 1);
  const Bytes enc = encode(in);
  EXPECT_EQ(enc[0], 0xFF);
  EXPECT_EQ(enc[255], 0xFF);
  EXPECT_LE(enc.size(), cobsMaxEncodedSize(in.size()));
  for (const std::uint8_t b : enc) EXPECT_NE(b, 0);
  EXPECT_EQ(decode(enc), in);
}

TEST(Cobs, RoundTripsRandomDataWithoutZerosInTheEncoding) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 3000; ++trial) {
    Bytes in(rng() % 700);
    const bool sparse = trial % 2 == 0;  // mostly zeros, or mostly non-zeros
    for (auto& b : in)
      b = sparse ? (rng() % 4 == 0 ? static_cast<std::uint8_t>(rng()) : 0)
                 : static_cast<std::uint8_t>(rng());
    const Bytes enc = encode(in);
    for (const std::uint8_t b : enc) ASSERT_NE(b, 0);
    bool ok = false;
    ASSERT_EQ(decode(enc, &ok), in) << "trial " << trial;
    ASSERT_TRUE(ok);
  }
}

TEST(Cobs, RejectsMalformedFrames) {
  bool ok = true;
  decode({0x05, 0x11, 0x22}, &ok);  // code runs past the end (truncated frame)
  EXPECT_FALSE(ok);
  decode({0x03, 0x11, 0x00, 0x22}, &ok);  // a zero inside a frame
  EXPECT_FALSE(ok);
  decode({0x00}, &ok);
  EXPECT_FALSE(ok);
  Bytes small(1);
  EXPECT_EQ(cobsDecode(Bytes{0x04, 1, 2, 3}, small), -1);  // output too small
  EXPECT_EQ(cobsEncode(Bytes{1, 2, 3}, small), 0u);
}

}  // namespace
}  // namespace tagtruth::core
