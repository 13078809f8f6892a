// The configuration parser (firmware/src/config.cpp) on arbitrary text: it returns a
// configuration or a message, never crashes; what it accepts is within the detector's
// ranges, and the recording's copy of it parses back without the token.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "config/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace tagtruth::firmware;
  const std::string text(reinterpret_cast<const char*>(data), size);
  Config config;
  std::string error;
  if (!parseConfig(text, "fuzz.toml", config, error)) {
    if (error.empty()) std::abort();  // every refusal says why
    return 0;
  }
  const DetectorConfig& d = config.detector;
  if (!((d.decimate >= 1.0 && d.decimate <= kMaxDecimate) || d.decimate == kDecimateAuto) ||
      !(std::abs(d.sigma) <= kMaxAbsSigma) ||
      !(d.edge_search_px >= 0.0 && d.edge_search_px <= kMaxEdgeSearchPx) ||
      !(d.upsample_below_px >= 0.0 && d.upsample_below_px <= kMaxUpsampleBelowPx))
    std::abort();
  Config back;
  if (!parseConfig(config.recording_toml, "config.toml", back, error)) std::abort();
  if (!back.liveview.token.empty()) std::abort();
  return 0;
}
