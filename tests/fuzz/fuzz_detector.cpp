// The detector wrapper (firmware/src/detector.cpp) around the AprilTag library on small
// images of every shape, with every allowed decimate and sigma, and on a region of each
// searched on its upsampled copy: either the size is refused (checkImageSize) or the
// library runs on it; it never reads or writes outside the image. The library is not instrumented,
// so its faults show as crashes (SEGV, a glibc heap check), as the ones that gave rise to the size
// check did.
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "detection/detector.hpp"

namespace {

constexpr std::array<double, 7> kDecimate = {
    1.0, 1.5, 2.0, 3.0, 4.0, 8.0, tagtruth::firmware::kMaxDecimate};
constexpr std::array<double, 7> kSigma = {
    0.0, 0.8, 2.0, 5.0, tagtruth::firmware::kMaxAbsSigma, -1.0, -tagtruth::firmware::kMaxAbsSigma};

tagtruth::firmware::TagDetector& detectorFor(std::size_t d, std::size_t s) {
  using namespace tagtruth::firmware;
  static std::array<std::unique_ptr<TagDetector>, kDecimate.size() * kSigma.size()> cache;
  std::unique_ptr<TagDetector>& slot = cache[d * kSigma.size() + s];
  if (!slot) {
    DetectorConfig c;
    c.decimate = kDecimate[d];
    c.sigma = kSigma[s];
    c.max_hamming = 0;  // small decode tables: quick to build
    std::string error;
    slot = TagDetector::create(c, error);
    if (!slot) __builtin_trap();
  }
  return *slot;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace tagtruth;
  if (size < 4) return 0;
  const int width = 1 + data[0] % 128;
  const int height = 1 + data[1] % 128;
  firmware::TagDetector& det = detectorFor(data[2] % kDecimate.size(), data[3] % kSigma.size());
  // Exactly the image's bytes on the heap, so that ASan sees a read past its end.
  std::vector<std::uint8_t> pixels(static_cast<std::size_t>(width) *
                                   static_cast<std::size_t>(height));
  const std::size_t n = size - 4;
  for (std::size_t i = 0; i < pixels.size(); ++i) pixels[i] = n == 0 ? 0x80 : data[4 + i % n];
  core::DetectionSet set;
  static_cast<void>(det.detect(pixels.data(), width, height, width, set));
  // A region of it (clipped by detectRegion), searched on its upsampled copy.
  const firmware::PixelRect rect{(data[0] * 7) % width - 4, (data[1] * 5) % height - 4,
                                 8 + data[2] % 128, 8 + data[3] % 128};
  static_cast<void>(det.detectRegion(pixels.data(), width, height, width, rect, set, true));
  return 0;
}
