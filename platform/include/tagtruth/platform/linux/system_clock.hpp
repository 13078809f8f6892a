// hal::Clock on Linux: CLOCK_MONOTONIC for timestamps, CLOCK_REALTIME for wall time.
#pragma once

#include "tagtruth/hal/clock.hpp"

namespace tagtruth::platform {

class SystemClock final : public hal::Clock {
 public:
  [[nodiscard]] std::int64_t monotonicNs() const override;
  [[nodiscard]] std::int64_t wallNs() const override;
  // adjtimex(2) with modes = 0 (reads only; needs no privilege).
  [[nodiscard]] hal::ClockSyncState syncState() const override;
};

}  // namespace tagtruth::platform
