// The replay image decoders (platform/src/replay/image_decode.cpp: PGM/PPM, PNG, JPEG)
// on arbitrary bytes: a size and pixels, or a message; never more pixels than allowed
// and never a write past the buffer (ASan).
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "tagtruth/platform/replay/image_decode.hpp"

namespace {
constexpr std::int64_t kMaxPixels = 1 << 20;  // keeps the fuzzer's memory small
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace tagtruth::platform;
  static JpegDecoder jpeg;
  static std::vector<std::uint8_t> out(static_cast<std::size_t>(kMaxPixels));
  char err[256];
  int w = 0, h = 0;
  if (!readImageSize(jpeg, data, size, w, h, err, sizeof(err), kMaxPixels)) {
    if (err[0] == '\0') std::abort();
    return 0;
  }
  if (w <= 0 || h <= 0 || static_cast<std::int64_t>(w) * h > kMaxPixels) std::abort();
  // Exactly as large as the header says: a decoder writing more is caught by ASan.
  std::vector<std::uint8_t> exact(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  int dw = 0, dh = 0;
  if (decodeGrey(jpeg, data, size, exact.data(), exact.size(), dw, dh, err, sizeof(err)) &&
      (dw != w || dh != h))
    std::abort();
  static_cast<void>(out);
  return 0;
}
