// The loop clock's mapping to UTC (timebase/wall_clock_mapping.hpp), with an injected
// clock: followed within a millisecond over 60 s of loop time (the simulator may run
// faster than real time, so "after 60 s" is loop time here), a step reported once,
// recorded and not applied.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>

#include "timebase/wall_clock_mapping.hpp"

namespace tagtruth::firmware {
namespace {

// A clock whose realtime is monotonic + offset, each read off by up to ±jitter_ns (the
// time between reading one clock and the other), advanced by hand.
class FakeClock final : public hal::Clock {
 public:
  std::int64_t mono = 5'000'000'000;
  std::int64_t offset = 1'797'400'000'000'000'000;
  std::int64_t jitter_ns = 0;
  [[nodiscard]] std::int64_t monotonicNs() const override { return mono; }
  [[nodiscard]] std::int64_t wallNs() const override {
    std::uniform_int_distribution<std::int64_t> d(-jitter_ns, jitter_ns);
    return mono + offset + (jitter_ns > 0 ? d(rng_) : 0);
  }
  // The realtime clock's true time of a monotonic instant (no jitter).
  [[nodiscard]] double utcOf(std::int64_t mono_ns) const {
    return static_cast<double>(mono_ns + offset) * 1e-9;
  }

 private:
  mutable std::mt19937_64 rng_{7};
};

// Runs the loop for `seconds` of loop time at 30 fps, following the mapping each frame;
// returns the largest |utc_s - true UTC| of the frames' times over the run.
double runFrames(WallClockMapping& m, FakeClock& clock, double seconds) {
  double worst = 0.0;
  const auto frames = static_cast<int>(seconds * 30.0);
  for (int k = 0; k < frames; ++k) {
    clock.mono += 33'333'333;
    (void)m.follow(clock);
    // A frame exposed 20 ms before the loop handles it.
    const std::int64_t capture = clock.mono - 20'000'000;
    const double utc = m.utcSeconds(static_cast<double>(capture) * 1e-9);
    worst = std::max(worst, std::abs(utc - clock.utcOf(capture)));
  }
  return worst;
}

TEST(WallClockMapping, MatchesTheRealtimeClockWithinAMillisecondAtStartAndAfterSixtySeconds) {
  FakeClock clock;
  clock.jitter_ns = 50'000;  // 50 us between the two clock reads
  WallClockMapping m;
  m.start(clock);
  const std::int64_t capture0 = clock.mono;
  EXPECT_LT(std::abs(m.utcSeconds(static_cast<double>(capture0) * 1e-9) - clock.utcOf(capture0)),
            1e-3);
  // A slow drift of the offset (100 us over the run) is followed, not reported.
  double worst = 0.0;
  for (int s = 0; s < 61; ++s) {
    clock.offset += 1'666;  // ns per second of loop time
    worst = std::max(worst, runFrames(m, clock, 1.0));
  }
  EXPECT_LT(worst, 1e-3);
  EXPECT_EQ(m.stepCount(), 0u);
  // After 60 s of loop time the mapping still gives the realtime clock within 1 ms.
  const std::int64_t capture60 = clock.mono;
  EXPECT_GE(static_cast<double>(capture60 - capture0) * 1e-9, 60.0);
  EXPECT_LT(std::abs(m.utcSeconds(static_cast<double>(capture60) * 1e-9) - clock.utcOf(capture60)),
            1e-3);
}

TEST(WallClockMapping, AStepIsReportedOnceRecordedAndNotApplied) {
  FakeClock clock;
  WallClockMapping m;
  m.start(clock);
  const std::int64_t before = m.offsetNs();
  EXPECT_LT(runFrames(m, clock, 10.0), 1e-6);
  // NTP steps the realtime clock by +5 ms.
  clock.offset += 5'000'000;
  int reports = 0;
  for (int k = 0; k < 30 * 20; ++k) {
    clock.mono += 33'333'333;
    reports += m.follow(clock) ? 1 : 0;
  }
  EXPECT_EQ(reports, 1);
  ASSERT_EQ(m.stepCount(), 1u);
  EXPECT_EQ(m.recordedSteps(), 1u);
  EXPECT_NEAR(static_cast<double>(m.step(0).step_ns), 5e6, 1e3);
  EXPECT_EQ(m.offsetNs(), before) << "a step must not be applied mid-run";
  EXPECT_NEAR(static_cast<double>(m.disagreementNs()), 5e6, 1e3);
  // A second step is a second record.
  clock.offset -= 20'000'000;
  for (int k = 0; k < 60; ++k) {
    clock.mono += 33'333'333;
    reports += m.follow(clock) ? 1 : 0;
  }
  EXPECT_EQ(reports, 2);
  EXPECT_NEAR(static_cast<double>(m.step(1).step_ns), -20e6, 1e3);
  EXPECT_EQ(m.offsetNs(), before);
}

TEST(WallClockMapping, AJumpJustUnderTheThresholdIsFollowed) {
  FakeClock clock;
  WallClockMapping m;
  m.start(clock);
  clock.offset += 900'000;  // 0.9 ms: within kStepThresholdNs
  clock.mono += WallClockMapping::kResamplePeriodNs;
  EXPECT_FALSE(m.follow(clock));
  EXPECT_EQ(m.stepCount(), 0u);
  EXPECT_EQ(m.offsetNs(), clock.offset);
  clock.offset += 1'100'000;  // 1.1 ms: a step
  clock.mono += WallClockMapping::kResamplePeriodNs;
  EXPECT_TRUE(m.follow(clock));
  EXPECT_EQ(m.offsetNs(), clock.offset - 1'100'000);
}

}  // namespace
}  // namespace tagtruth::firmware
