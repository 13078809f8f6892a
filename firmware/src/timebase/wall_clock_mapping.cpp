#include "timebase/wall_clock_mapping.hpp"

namespace tagtruth::firmware {

void WallClockMapping::read(const hal::Clock& clock, std::int64_t& monotonic_ns,
                            std::int64_t& offset_ns) {
  const std::int64_t before = clock.monotonicNs();
  const std::int64_t wall = clock.wallNs();
  const std::int64_t after = clock.monotonicNs();
  monotonic_ns = before + (after - before) / 2;
  offset_ns = wall - monotonic_ns;
}

void WallClockMapping::start(const hal::Clock& clock) {
  read(clock, last_read_ns_, offset_ns_);
  start_offset_ns_ = offset_ns_;
  observed_ns_ = offset_ns_;
  step_count_ = 0;
  started_ = true;
}

bool WallClockMapping::follow(const hal::Clock& clock) {
  if (!started_) {
    start(clock);
    return false;
  }
  if (clock.monotonicNs() - last_read_ns_ < kResamplePeriodNs) return false;
  std::int64_t now = 0, offset = 0;
  read(clock, now, offset);
  last_read_ns_ = now;
  // Against the last read, so that a step is reported once, not at every read after it.
  const std::int64_t d = offset - observed_ns_;
  observed_ns_ = offset;
  if (d >= -kStepThresholdNs && d <= kStepThresholdNs) {
    // Followed while no step has been seen; after one the mapping stays as it was.
    if (step_count_ == 0) offset_ns_ = offset;
    return false;
  }
  last_step_ = ClockStep{now, d};
  if (step_count_ < kMaxRecordedSteps) steps_[step_count_] = last_step_;
  ++step_count_;
  return true;
}

}  // namespace tagtruth::firmware
