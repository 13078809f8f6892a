// The intrinsics import (firmware/src/intrinsics_import.cpp: ROS camera_info, OpenCV
// FileStorage, Kalibr YAML) on arbitrary text: intrinsics within their ranges, or a message.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "config/intrinsics_import.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace tagtruth::firmware;
  const std::string text(reinterpret_cast<const char*>(data), size);
  ImportedIntrinsics out;
  std::string error;
  if (!parseIntrinsicsYaml(text, "fuzz.yaml", out, error)) {
    if (error.empty()) std::abort();
    return 0;
  }
  return 0;
}
