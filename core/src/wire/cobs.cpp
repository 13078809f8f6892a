#include "tagtruth/core/wire/cobs.hpp"

namespace tagtruth::core {

std::size_t cobsEncode(std::span<const std::uint8_t> in, std::span<std::uint8_t> out) {
  if (out.size() < cobsMaxEncodedSize(in.size())) return 0;
  // Each block is a code byte (distance to the next zero, 1..255) and up to 254 data
  // bytes; code 0xFF means "254 bytes and no zero after them".
  std::size_t code_at = 0;
  std::size_t w = 1;
  std::uint8_t code = 1;
  for (const std::uint8_t b : in) {
    if (b == 0) {
      out[code_at] = code;
      code_at = w++;
      code = 1;
      continue;
    }
    out[w++] = b;
    if (++code == 0xFF) {
      out[code_at] = code;
      code_at = w++;
      code = 1;
    }
  }
  out[code_at] = code;
  return w;
}

std::ptrdiff_t cobsDecode(std::span<const std::uint8_t> in, std::span<std::uint8_t> out) {
  std::size_t r = 0;
  std::size_t w = 0;
  while (r < in.size()) {
    const std::uint8_t code = in[r++];
    if (code == 0) return -1;
    const std::size_t n = code - 1u;
    if (r + n > in.size()) return -1;
    if (w + n > out.size()) return -1;
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint8_t b = in[r++];
      if (b == 0) return -1;
      out[w++] = b;
    }
    // A zero follows every block but the last, and none follows a full (0xFF) block.
    if (code != 0xFF && r < in.size()) {
      if (w >= out.size()) return -1;
      out[w++] = 0;
    }
  }
  return static_cast<std::ptrdiff_t>(w);
}

}  // namespace tagtruth::core
