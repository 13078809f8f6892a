// Clock interface: monotonic time for timestamps, wall-clock offset for telemetry.
#pragma once

#include <cstdint>

namespace tagtruth::hal {

// Whether the realtime clock is disciplined (NTP, PTP, chrony): the kernel's view, as
// adjtimex(2) reports it.
struct ClockSyncState {
  bool known = false;              // false: the clock cannot say (a simulated clock, an error)
  bool synchronised = false;       // STA_UNSYNC clear and the state not TIME_ERROR
  double estimated_error_s = 0.0;  // timex.esterror
  double max_error_s = 0.0;        // timex.maxerror
  int state = 0;                   // adjtimex's return value: TIME_OK 0 ... TIME_ERROR 5
  int status = 0;                  // timex.status bits (STA_*)
};

class Clock {
 public:
  virtual ~Clock() = default;
  // CLOCK_MONOTONIC (or a simulated equivalent), nanoseconds.
  [[nodiscard]] virtual std::int64_t monotonicNs() const = 0;
  // CLOCK_REALTIME, nanoseconds since the Unix epoch.
  [[nodiscard]] virtual std::int64_t wallNs() const = 0;
  // The realtime clock's synchronisation; unknown unless the clock can tell.
  [[nodiscard]] virtual ClockSyncState syncState() const { return {}; }
};

}  // namespace tagtruth::hal
