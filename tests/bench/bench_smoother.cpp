// The replay smoother's cost per run (firmware::smoothRun) on a synthetic recorded run of
// 600 frames (20 s at 30 Hz; tests/support/ar1_attitude_run.hpp, AR(1) errors of lag-one
// correlation 0.7): without the carried term, with the white twin's deficit whole, and
// with the correlated twins that scale it (docs/filter.md "Smoothed truth"). Prints the
// twins' cost as a ratio to the white twin's, measured in the same run.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdio>
#include <random>
#include <vector>

#include "../support/ar1_attitude_run.hpp"
#include "smoothing/run_smoother.hpp"
#include "tagtruth/core/estimation/attitude_ekf.hpp"

namespace {

using namespace tagtruth;

const std::vector<firmware::RecordedFrame>& recordedRun() {
  static const std::vector<firmware::RecordedFrame> frames = [] {
    std::mt19937 rng(20261218u);
    std::normal_distribution<double> n01(0.0, 1.0);
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    const testing::Ar1AttitudeRun r = testing::makeAr1AttitudeRun(rng, n01, u01, 0.7, 600);
    std::vector<firmware::RecordedFrame> out(r.t_s.size());
    for (std::size_t k = 0; k < out.size(); ++k) {
      out[k].t_s = r.t_s[k];
      out[k].sample.has_measurement = true;
      out[k].sample.measured = r.measured[k];
      out[k].sample.meas_covariance = r.R;
      out[k].sample.carried_reference = r.R;
      out[k].sample.meas_strong = true;
    }
    return out;
  }();
  return frames;
}

// Arg: 0 no carried term, 1 the white twin's deficit whole, 2 the correlated twins.
void BM_SmoothRun(benchmark::State& state) {
  const firmware::SmoothingOptions options{state.range(0) >= 1, state.range(0) >= 2};
  const std::vector<firmware::RecordedFrame>& frames = recordedRun();
  firmware::SmoothingStats stats;
  for (auto _ : state) {
    std::vector<firmware::SmoothedEstimate> out =
        firmware::smoothRun(frames, core::EkfConfig{}, stats, options);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(frames.size()),
                                                  benchmark::Counter::kIsIterationInvariantRate);
  state.counters["scale"] = stats.carried_scale;
}
BENCHMARK(BM_SmoothRun)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

// The three variants in turn, each timed over the same number of runs, and the ratios.
void printRatios() {
  const std::vector<firmware::RecordedFrame>& frames = recordedRun();
  double seconds[3] = {0, 0, 0};
  constexpr int kRounds = 5;
  for (int round = 0; round < kRounds; ++round)
    for (int v = 0; v < 3; ++v) {
      const firmware::SmoothingOptions options{v >= 1, v >= 2};
      firmware::SmoothingStats stats;
      const auto t0 = std::chrono::steady_clock::now();
      const std::vector<firmware::SmoothedEstimate> out =
          firmware::smoothRun(frames, core::EkfConfig{}, stats, options);
      seconds[v] += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      benchmark::DoNotOptimize(out.data());
    }
  std::printf(
      "smoothRun of %zu frames: %.1f ms without the carried term, %.1f ms with the white twin, "
      "%.1f ms with the correlated twins (%.2f x the white twin's, interleaved over %d rounds)\n",
      frames.size(), 1e3 * seconds[0] / kRounds, 1e3 * seconds[1] / kRounds,
      1e3 * seconds[2] / kRounds, seconds[2] / seconds[1], kRounds);
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  printRatios();
  return 0;
}
