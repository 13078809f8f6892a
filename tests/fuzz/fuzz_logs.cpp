// The logs a user hands to tagtruth beside its own (firmware/src/compare/estimate_log.hpp):
// a testbed's attitude log for `compare` and a gyro's rate log for `replay
// --estimate-time-offset`, on arbitrary text; a rate log that reads is then given to the
// time-offset estimate (compare/time_offset.hpp) against a short fixed run of frames.
// Either the samples (finite, times increasing) or a message; an estimate is finite and
// inside its search, or says why not. The first byte picks the reader.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "compare/estimate_log.hpp"
#include "compare/time_offset.hpp"

namespace {

using namespace tagtruth;

// One second of frames at 30 Hz, from t = 0.1 s: a roll and yaw wobble, R of 0.05 deg.
std::vector<firmware::FrameAttitude> fixedFrames() {
  std::vector<firmware::FrameAttitude> frames;
  for (int k = 0; k < 30; ++k) {
    firmware::FrameAttitude f;
    f.t_s = 0.1 + k / 30.0;
    f.valid = true;
    f.measured = core::Euler321{0.05 * std::sin(4.0 * f.t_s), 0.0, 0.3 * std::sin(2.0 * f.t_s)};
    f.R = core::Mat3::Identity() * 1e-6;
    frames.push_back(f);
  }
  return frames;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  std::string error;
  if (data[0] % 3 != 2) {
    firmware::AttitudeFormat format;
    const char* spec = data[0] % 3 == 0 ? "q_wxyz:w,x,y,z" : "euler321_deg:roll,pitch,yaw";
    if (!firmware::parseAttitudeFormat(spec, format, error)) std::abort();
    std::vector<firmware::EstimateSample> samples;
    if (!firmware::parseEstimateLog(text, "fuzz.csv", "t", format, samples, error)) {
      if (error.empty()) std::abort();
      return 0;
    }
    for (std::size_t i = 0; i < samples.size(); ++i) {
      if (!std::isfinite(samples[i].t_s) || !samples[i].q_IB.coeffs().allFinite()) std::abort();
      if (i > 0 && !(samples[i].t_s > samples[i - 1].t_s)) std::abort();
    }
    return 0;
  }
  firmware::RateFormat format;
  if (!firmware::parseRateFormat("dps:p,q,r", format, error)) std::abort();
  std::vector<firmware::RateSample> rates;
  if (!firmware::parseRateLog(text, "fuzz.csv", "t", format, rates, error)) {
    if (error.empty()) std::abort();
    return 0;
  }
  for (std::size_t i = 0; i < rates.size(); ++i) {
    if (!std::isfinite(rates[i].t_s) || !rates[i].rate.allFinite()) std::abort();
    if (i > 0 && !(rates[i].t_s > rates[i - 1].t_s)) std::abort();
  }
  static const std::vector<firmware::FrameAttitude> frames = fixedFrames();
  firmware::TimeOffsetOptions options;
  options.search_s = 0.05;
  const firmware::TimeOffsetResult r = firmware::estimateTimeOffset(frames, rates, options);
  if (r.ok) {
    if (!std::isfinite(r.offset_s) || std::abs(r.offset_s) > options.search_s) std::abort();
    if (!std::isfinite(r.sigma_s) || !(r.sigma_s > 0.0) || !r.bias.allFinite()) std::abort();
  } else if (r.error.empty()) {
    std::abort();
  }
  return 0;
}
