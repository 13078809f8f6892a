// The calibration loader `run` and `calib show` use (firmware/src/calibration_store_access.cpp
// over core/flash_record_store.cpp and core/calibration_record.cpp) on an arbitrary store
// image: the newest intact record, the older one with a note, or a message. The first
// byte picks the layer: odd, the whole store file; even, one record payload.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <span>
#include <string>
#include <vector>

#include "calibration/calibration_store_access.hpp"
#include "tagtruth/core/storage/calibration_record.hpp"
#include "tagtruth/platform/flash/file_flash.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace tagtruth;
  if (size == 0) return 0;
  if ((data[0] & 1) == 0) {
    core::CalibrationRecord record;
    static_cast<void>(
        core::decodeCalibrationRecord(std::span<const std::uint8_t>(data + 1, size - 1), record));
    return 0;
  }
  // A store image of the default geometry: the input, then erased flash (0xFF).
  static const std::string path = "/tmp/tagtruth-fuzz-store-" + std::to_string(::getpid()) + ".img";
  const std::size_t total = platform::flash::kDefaultImageGeometry.totalBytes();
  std::vector<std::uint8_t> image(total, 0xFF);
  for (std::size_t i = 1; i < size && i - 1 < total; ++i) image[i - 1] = data[i];
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr || std::fwrite(image.data(), 1, image.size(), f) != image.size()) std::abort();
  std::fclose(f);
  core::CalibrationRecord record;
  std::string message;
  const firmware::StoreReadResult r = firmware::readCalibrationRecord(path, record, message);
  if (r != firmware::StoreReadResult::kOk && message.empty()) std::abort();
  return 0;
}
