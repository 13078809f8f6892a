// Cost of the simulated camera: one rendered frame of each preset (the end-to-end tests
// render thousands), and building the camera (ray table, background).
//   build/<dir>/tests/bench_sim --benchmark_min_time=2
#include <benchmark/benchmark.h>

#include <vector>

#include "tagtruth/platform/sim/sim_camera.hpp"

namespace {

using namespace tagtruth::platform::sim;

void renderLoop(benchmark::State& state, const TestbedScenario& s) {
  SimCamera cam(s, {});
  std::vector<std::uint8_t> px(static_cast<std::size_t>(s.intrinsics.width) * s.intrinsics.height);
  std::uint64_t seq = 0;
  for (auto _ : state) {
    // Walk through the manoeuvres so every yaw and rate is in the average.
    cam.renderFrame(seq, px.data(), s.intrinsics.width);
    seq = (seq + 7) % frameCount(s);
    benchmark::DoNotOptimize(px.data());
    benchmark::ClobberMemory();
  }
}

void BM_RenderDefault1280x720(benchmark::State& state) {
  renderLoop(state, defaultScenario());
}
void BM_RenderDefaultSharpNoNoise(benchmark::State& state) {
  TestbedScenario s = defaultScenario();
  s.imaging.blur_subsamples = 1;
  s.imaging.exposure_s = 0.0;
  s.imaging.noise_sigma_dn = 0.0;
  s.imaging.lighting_amplitude = 0.0;
  renderLoop(state, s);
}
void BM_RenderHard640x480(benchmark::State& state) {
  renderLoop(state, hardScenario());
}

void BM_AcquireReleaseDefault(benchmark::State& state) {
  SimCamera cam(defaultScenario(), {});
  (void)cam.start();
  for (auto _ : state) {
    tagtruth::hal::Frame f;
    if (cam.acquire(f, 100) != tagtruth::hal::Status::kOk) state.SkipWithError("acquire failed");
    benchmark::DoNotOptimize(f.pixels);
    cam.release(f);
  }
}

void BM_ConstructDefault(benchmark::State& state) {
  const TestbedScenario s = defaultScenario();
  for (auto _ : state) {
    SimCamera cam(s, {});
    benchmark::DoNotOptimize(&cam);
  }
}

BENCHMARK(BM_RenderDefault1280x720)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RenderDefaultSharpNoNoise)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RenderHard640x480)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_AcquireReleaseDefault)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ConstructDefault)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
