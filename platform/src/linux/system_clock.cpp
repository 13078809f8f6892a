#include "tagtruth/platform/linux/system_clock.hpp"

#include <sys/timex.h>
#include <time.h>

namespace tagtruth::platform {

namespace {
std::int64_t readClock(clockid_t id) {
  timespec ts{};
  clock_gettime(id, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}
}  // namespace

std::int64_t SystemClock::monotonicNs() const {
  return readClock(CLOCK_MONOTONIC);
}
std::int64_t SystemClock::wallNs() const {
  return readClock(CLOCK_REALTIME);
}

hal::ClockSyncState SystemClock::syncState() const {
  timex tx{};
  tx.modes = 0;
  const int state = ::adjtimex(&tx);
  hal::ClockSyncState s;
  if (state < 0) return s;
  s.known = true;
  s.state = state;
  s.status = tx.status;
  s.synchronised = state != TIME_ERROR && (tx.status & STA_UNSYNC) == 0;
  s.estimated_error_s = static_cast<double>(tx.esterror) * 1e-6;  // microseconds
  s.max_error_s = static_cast<double>(tx.maxerror) * 1e-6;
  return s;
}

}  // namespace tagtruth::platform
