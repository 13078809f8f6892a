// CLOCK_MONOTONIC in nanoseconds: for the firmware's own housekeeping intervals (flushing
// a file, rate-limiting a preview), which need no HAL clock.
#pragma once

#include <time.h>

#include <cstdint>

namespace tagtruth::posix {

[[nodiscard]] inline std::int64_t monotonicNs() noexcept {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

}  // namespace tagtruth::posix
