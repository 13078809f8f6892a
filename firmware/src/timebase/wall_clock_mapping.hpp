// The loop's clock (CLOCK_MONOTONIC) mapped to UTC (CLOCK_REALTIME), for the CSV log's
// utc_s and the native packet's wall-clock offset: one mapping per run, taken at start and
// followed while running (docs/csv-log.md "The CSV log", "Time").
//
// The offset is realtime − monotonic, read as the realtime clock between two monotonic
// reads (the monotonic time taken as their midpoint, so the read's own latency does not
// bias it). Both clocks are slewed alike by NTP (adjtimex frequency corrections apply to
// CLOCK_MONOTONIC too; clock_gettime(2)), so the offset changes only when the realtime
// clock is stepped (settimeofday, an NTP step, chrony's makestep, a leap second).
//
// The rule: every kResamplePeriodNs the offset is read again. A disagreement of at most
// kStepThresholdNs is followed (the mapping takes the new value: reading jitter, or a
// slew the two clocks did not share), until the first step. A larger change since the last
// read is a step: it is reported once and recorded (step()), and never applied: utc_s keeps the
// mapping it had, so a run's times stay continuous and the step can be applied afterwards from the
// run's metadata.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "tagtruth/hal/clock.hpp"

namespace tagtruth::firmware {

struct ClockStep {
  std::int64_t monotonic_ns = 0;  // when it was seen
  std::int64_t step_ns = 0;       // realtime − monotonic, this read minus the last read
};

class WallClockMapping {
 public:
  static constexpr std::int64_t kStepThresholdNs = 1'000'000;       // 1 ms
  static constexpr std::int64_t kResamplePeriodNs = 1'000'000'000;  // 1 s
  static constexpr std::size_t kMaxRecordedSteps = 16;

  // Reads the offset now.
  void start(const hal::Clock& clock);
  // Re-reads it when kResamplePeriodNs has passed since the last read. Returns true when
  // that read found a step (step() is then the newest). No allocation.
  bool follow(const hal::Clock& clock);

  [[nodiscard]] bool started() const { return started_; }
  [[nodiscard]] std::int64_t offsetNs() const { return offset_ns_; }
  // Unix seconds of a time on the loop's clock.
  [[nodiscard]] double utcSeconds(double monotonic_s) const {
    return monotonic_s + static_cast<double>(offset_ns_) * 1e-9;
  }
  // Steps seen (the first kMaxRecordedSteps are kept; stepCount() counts them all).
  [[nodiscard]] std::size_t stepCount() const { return step_count_; }
  [[nodiscard]] std::size_t recordedSteps() const {
    return step_count_ < kMaxRecordedSteps ? step_count_ : kMaxRecordedSteps;
  }
  [[nodiscard]] const ClockStep& step(std::size_t i) const { return steps_[i]; }
  [[nodiscard]] const ClockStep& lastStep() const { return last_step_; }
  [[nodiscard]] std::int64_t startOffsetNs() const { return start_offset_ns_; }
  // realtime − monotonic as last read, minus the mapping: 0 unless a step was not applied.
  [[nodiscard]] std::int64_t disagreementNs() const { return observed_ns_ - offset_ns_; }

 private:
  static void read(const hal::Clock& clock, std::int64_t& monotonic_ns, std::int64_t& offset_ns);

  bool started_ = false;
  std::int64_t offset_ns_ = 0;
  std::int64_t start_offset_ns_ = 0;
  std::int64_t observed_ns_ = 0;  // realtime − monotonic at the last read
  std::int64_t last_read_ns_ = 0;
  std::array<ClockStep, kMaxRecordedSteps> steps_{};
  std::size_t step_count_ = 0;
  ClockStep last_step_;
};

}  // namespace tagtruth::firmware
