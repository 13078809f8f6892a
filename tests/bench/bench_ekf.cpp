// Attitude EKF cost per step (DESIGN.md target: under 1 us here), at 30 Hz frame spacing
// on a spinning, wobbling testbed, for the default filter (argument 0: nine states,
// chi-square gate, look-back) and the paper's six-state filter (argument 1):
//   BM_EkfPredictUpdate  predict + update with an accepted measurement
//   BM_EkfPredictOnly    predict only (no tags in the frame)
//   BM_EkfMixedStream    a realistic stream: 5% gross outliers, 3% frames without tags
//   BM_EkfPredictAttitude  the look-ahead used for pose disambiguation
#include <benchmark/benchmark.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>

#include "tagtruth/core/estimation/attitude_ekf.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

using namespace tagtruth::core;

namespace {

constexpr double kDt = 1.0 / 30.0;
constexpr int kTableSize = 1024;

// Pre-computed noisy measurements, so the benchmark times the filter and not the
// generator. The motion is periodic over the table (yaw turns 720 deg, the wobbles whole
// periods), so replaying it with time running on is a continuous trajectory.
struct MeasurementTable {
  std::array<Euler321, kTableSize> clean_y;
  std::array<const Euler321*, kTableSize> mixed;  // nullptr: no tags in that frame
  std::array<Euler321, kTableSize> mixed_y;
  MeasurementTable() {
    std::mt19937_64 rng(1);
    std::normal_distribution<double> noise(0.0, deg2rad(0.5));
    std::uniform_real_distribution<double> uniform(0.0, 1.0);
    for (int k = 0; k < kTableSize; ++k) {
      const double phase = 2.0 * kPi * k / kTableSize;
      clean_y[k] = {deg2rad(3.0) * std::sin(5.0 * phase) + noise(rng),
                    deg2rad(2.0) * std::cos(4.0 * phase) + noise(rng),
                    wrapAngle(2.0 * phase + noise(rng))};
      mixed_y[k] = clean_y[k];
      const double u = uniform(rng);
      if (u < 0.05) mixed_y[k].yaw = wrapAngle(mixed_y[k].yaw + deg2rad(20.0));
      mixed[k] = (u > 0.97) ? nullptr : &mixed_y[k];
    }
  }
};

const MeasurementTable& table() {
  static const MeasurementTable t;
  return t;
}

EkfConfig configFor(const benchmark::State& state) {
  return state.range(0) == 0 ? EkfConfig{} : EkfConfig::paper();
}

const char* configName(const benchmark::State& state) {
  return state.range(0) == 0 ? "default" : "paper";
}

// A frame without tags (step(t, nullptr) is ambiguous between the two overloads).
constexpr const AttitudeMeasurement* kNoMeasurement = nullptr;

}  // namespace

static void BM_EkfPredictUpdate(benchmark::State& state) {
  AttitudeEkf ekf(configFor(state));
  state.SetLabel(configName(state));
  double t = 0.0;
  int k = 0;
  std::uint64_t used = 0;
  for (auto _ : state) {
    const EkfStepResult r = ekf.step(t, &table().clean_y[k]);
    used += r.measurement_used ? 1 : 0;
    benchmark::DoNotOptimize(r);
    t += kDt;
    k = (k + 1) % kTableSize;
  }
  state.counters["accepted"] = static_cast<double>(used) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_EkfPredictUpdate)->Arg(0)->Arg(1);

static void BM_EkfPredictOnly(benchmark::State& state) {
  // Re-initialisation after a long gap switched off so the filter keeps predicting.
  EkfConfig cfg = configFor(state);
  cfg.reinit_gap_s = std::numeric_limits<double>::infinity();
  AttitudeEkf ekf(cfg);
  state.SetLabel(configName(state));
  double t = 0.0;
  for (int k = 0; k < 60; ++k, t += kDt) ekf.step(t, &table().clean_y[k]);
  for (auto _ : state) {
    const EkfStepResult r = ekf.step(t, kNoMeasurement);
    benchmark::DoNotOptimize(r);
    t += kDt;
  }
}
BENCHMARK(BM_EkfPredictOnly)->Arg(0)->Arg(1);

static void BM_EkfMixedStream(benchmark::State& state) {
  AttitudeEkf ekf(configFor(state));
  state.SetLabel(configName(state));
  double t = 0.0;
  int k = 0;
  std::uint64_t outliers = 0;
  for (auto _ : state) {
    const EkfStepResult r = ekf.step(t, table().mixed[k]);
    outliers += r.outlier ? 1 : 0;
    benchmark::DoNotOptimize(r);
    t += kDt;
    k = (k + 1) % kTableSize;
  }
  state.counters["outliers"] =
      static_cast<double>(outliers) / static_cast<double>(state.iterations());
  state.counters["reinit"] = static_cast<double>(ekf.reinitialisationCount());
  state.counters["revoked"] = static_cast<double>(ekf.revocationCount());
}
BENCHMARK(BM_EkfMixedStream)->Arg(0)->Arg(1);

static void BM_EkfPredictAttitude(benchmark::State& state) {
  AttitudeEkf ekf(configFor(state));
  state.SetLabel(configName(state));
  double t = 0.0;
  for (int k = 0; k < 60; ++k, t += kDt) ekf.step(t, &table().clean_y[k]);
  for (auto _ : state) {
    const Euler321 e = ekf.predictAttitude(t);
    benchmark::DoNotOptimize(e);
  }
}
BENCHMARK(BM_EkfPredictAttitude)->Arg(0)->Arg(1);

BENCHMARK_MAIN();
