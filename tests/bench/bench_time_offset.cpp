// The cost of `replay --estimate-time-offset`'s estimate (compare/time_offset.hpp) against
// the length of the recording: frames at 30 Hz and a gyro at 100 Hz or 400 Hz, a wobble and
// a yaw slew back and forth. Each estimate runs the rate-driven filter over the whole
// recording a few hundred times (the scan, the golden-section search, the curvature), so
// its cost grows with the recording's length and the gyro's rate. The counter
// recorded_s_per_cpu_s says how many seconds of recording one second of CPU estimates.
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include "compare/time_offset.hpp"
#include "tagtruth/core/estimation/rigid_body_model.hpp"

namespace {

using namespace tagtruth;

struct Recording {
  std::vector<firmware::FrameAttitude> frames;
  std::vector<firmware::RateSample> gyro;
};

core::Vec3 angles(double t) {
  return {0.08 * std::sin(1.3 * t), 0.07 * std::sin(1.7 * t), 1.0 * std::sin(0.5 * t)};
}

Recording makeRecording(double seconds, double gyro_hz) {
  Recording r;
  std::mt19937 rng(1u);
  std::normal_distribution<double> n01(0.0, 1.0);
  const double sigma = core::deg2rad(0.05);
  for (double t = 1.0; t < seconds - 1.0; t += 1.0 / 30.0) {
    const core::Vec3 y = angles(t + 0.012) + sigma * core::Vec3(n01(rng), n01(rng), n01(rng));
    r.frames.push_back({t, true, core::Euler321{y.x(), y.y(), core::wrapAngle(y.z())},
                        core::Mat3::Identity() * sigma * sigma});
  }
  const double h = 1e-4;
  for (double t = 0.0; t < seconds; t += 1.0 / gyro_hz) {
    const core::Vec3 e = angles(t);
    const core::Vec3 de = (angles(t + h) - angles(t - h)) / (2.0 * h);
    r.gyro.push_back({t, core::bodyRatesFromEulerRates(e, de) + core::Vec3::Constant(1e-3), 0});
  }
  return r;
}

void BM_TimeOffset(benchmark::State& state) {
  const double seconds = static_cast<double>(state.range(0));
  const Recording r = makeRecording(seconds, static_cast<double>(state.range(1)));
  double offset = 0.0;
  for (auto _ : state) {
    const firmware::TimeOffsetResult o = firmware::estimateTimeOffset(r.frames, r.gyro);
    if (!o.ok) state.SkipWithError(o.error.c_str());
    offset = o.offset_s;
  }
  state.counters["offset_ms"] = 1e3 * offset;
  state.counters["recorded_s_per_cpu_s"] =
      benchmark::Counter(seconds, benchmark::Counter::kIsIterationInvariantRate);
}

}  // namespace

BENCHMARK(BM_TimeOffset)
    ->ArgNames({"seconds", "gyro_hz"})
    ->Args({20, 100})
    ->Args({60, 100})
    ->Args({60, 400})
    ->Args({300, 100})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime();

BENCHMARK_MAIN();
