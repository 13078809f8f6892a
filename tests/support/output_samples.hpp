// The filter's output for frame `frame` as the output tests feed it to OutputSet: values
// that change with the frame, so that a decoded packet or message can be told apart.
#pragma once

#include <cstdint>

#include "tagtruth/core/estimation/attitude_sample.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::testing {

inline constexpr std::int64_t kMs = 1'000'000;

inline core::AttitudeSample sampleFor(std::uint64_t frame, std::int64_t capture_ns,
                                      bool initialised = true) {
  core::AttitudeSample s;
  s.sequence = frame;
  s.capture_time_ns = capture_ns;
  const double t = static_cast<double>(frame);
  s.attitude = {0.01 * t, -0.02 * t, 0.5 + 0.001 * t};
  s.euler_rates = {0.1, 0.2, 0.3 + t};
  s.body_rates = {-0.1 * t, 0.25, 0.125};
  s.sigma_attitude = {1e-3, 2e-3, 3e-3 + t};
  s.sigma_body_rates = {4e-3, 5e-3, 6e-3};
  s.q_IB = core::quaternionFromEuler321(s.attitude);
  s.flags = initialised
                ? core::kFlagFilterInitialised | (frame % 2 ? core::kFlagMeasurementUsed : 0u)
                : 0u;
  s.tags_used = static_cast<std::uint16_t>(frame % 5);
  return s;
}

}  // namespace tagtruth::testing
