// Frames per second of the whole pipeline (detect at the configured decimate 2, body pose,
// EKF, CSV row) on pre-rendered frames, against the AprilTag library's own full-frame
// detection (decimate 1) on the same frames, 1280x720 (default testbed) and 640x480 (hard
// preset), in one run. Prints the ratio at the end.
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <benchmark/benchmark.h>
#include <time.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "app/system.hpp"
#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"

namespace {

using namespace tagtruth;

constexpr int kFrames = 30;

struct Recording {
  int width = 0, height = 0;
  double fps = 30;
  std::vector<std::vector<std::uint8_t>> frames;
};

const Recording& recording(const char* preset) {
  static std::map<std::string, Recording> cache;
  Recording& r = cache[preset];
  if (!r.frames.empty()) return r;
  firmware::Config c = firmware::defaultConfig();
  c.camera.preset = preset;
  const platform::sim::TestbedScenario s = firmware::simScenario(c);
  platform::sim::SimCamera cam(s, {});
  r.width = s.intrinsics.width;
  r.height = s.intrinsics.height;
  r.fps = s.fps;
  for (int i = 0; i < kFrames; ++i) {
    r.frames.emplace_back(static_cast<std::size_t>(r.width * r.height));
    cam.renderFrame(static_cast<std::uint64_t>(i), r.frames.back().data(), r.width);
  }
  return r;
}

// Lends pre-rendered frames forever, times advancing at fps: the pipeline's cost alone.
class MemoryCamera final : public hal::Camera {
 public:
  explicit MemoryCamera(const Recording& r) : r_(r) {}
  hal::Status start() override { return hal::Status::kOk; }
  void stop() override {}
  hal::Status acquire(hal::Frame& f, int) override {
    const auto& px = r_.frames[static_cast<std::size_t>(seq_ % r_.frames.size())];
    f.pixels = px.data();
    f.width = r_.width;
    f.height = r_.height;
    f.stride = r_.width;
    f.capture_time_ns = static_cast<std::int64_t>(static_cast<double>(seq_) / r_.fps * 1e9);
    f.sequence = seq_++;
    f.buffer_index = 0;
    return hal::Status::kOk;
  }
  void release(const hal::Frame&) override {}
  hal::CameraStats stats() const override { return {}; }

 private:
  const Recording& r_;
  std::uint64_t seq_ = 0;
};

std::map<std::string, double> g_seconds_per_frame;      // wall clock
std::map<std::string, double> g_cpu_seconds_per_frame;  // this thread's CPU time

// The machine is shared: CPU time of the loop thread is the figure that does not depend
// on what else runs (both contenders are single-threaded here).
double threadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

void BM_Pipeline(benchmark::State& state, const char* preset) {
  const Recording& r = recording(preset);
  firmware::Config c = firmware::defaultConfig();
  c.camera.preset = preset;
  firmware::PipelineParts parts;
  const platform::sim::TestbedScenario s = firmware::simScenario(c);
  parts.camera = std::make_unique<MemoryCamera>(r);
  parts.intrinsics = s.intrinsics;
  parts.layout = s.layout;
  parts.R_IC = s.R_IC;
  parts.detector = c.detector;
  parts.filter = c.filter;
  parts.csv_path = (std::filesystem::temp_directory_path() / "tagtruth_bench.csv").string();
  platform::SystemClock clock;
  std::string error;
  auto p = firmware::Pipeline::create(std::move(parts), clock, error);
  if (!p || !p->start(error)) {
    state.SkipWithError(error.c_str());
    return;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = threadCpuSeconds();
  for (auto _ : state) benchmark::DoNotOptimize(p->step(0));
  g_cpu_seconds_per_frame[std::string("pipeline ") + preset] =
      (threadCpuSeconds() - c0) / static_cast<double>(state.iterations());
  const double s_total =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  g_seconds_per_frame[std::string("pipeline ") + preset] =
      s_total / static_cast<double>(state.iterations());
  state.counters["fps"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["measured"] =
      static_cast<double>(p->stats().measured) / static_cast<double>(p->stats().frames);
}

void BM_LibraryFullFrame(benchmark::State& state, const char* preset) {
  const Recording& r = recording(preset);
  apriltag_family_t* fam = tag36h11_create();
  apriltag_detector_t* td = apriltag_detector_create();
  apriltag_detector_add_family(td, fam);
  td->quad_decimate = 1.0f;
  td->nthreads = 1;
  std::size_t i = 0;
  int found = 0;
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = threadCpuSeconds();
  for (auto _ : state) {
    auto& px = r.frames[i++ % r.frames.size()];
    image_u8_t im{r.width, r.height, r.width, const_cast<std::uint8_t*>(px.data())};
    zarray_t* d = apriltag_detector_detect(td, &im);
    found += zarray_size(d);
    apriltag_detections_destroy(d);
  }
  g_cpu_seconds_per_frame[std::string("library ") + preset] =
      (threadCpuSeconds() - c0) / static_cast<double>(state.iterations());
  const double s_total =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  g_seconds_per_frame[std::string("library ") + preset] =
      s_total / static_cast<double>(state.iterations());
  state.counters["fps"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["tags_per_frame"] =
      static_cast<double>(found) / static_cast<double>(state.iterations());
  apriltag_detector_destroy(td);
  tag36h11_destroy(fam);
}

BENCHMARK_CAPTURE(BM_Pipeline, 1280x720_default, "default")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0);
BENCHMARK_CAPTURE(BM_LibraryFullFrame, 1280x720_default, "default")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0);
BENCHMARK_CAPTURE(BM_Pipeline, 640x480_hard, "hard")->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK_CAPTURE(BM_LibraryFullFrame, 640x480_hard, "hard")
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  for (const char* preset : {"default", "hard"}) {
    const double p = g_seconds_per_frame[std::string("pipeline ") + preset];
    const double l = g_seconds_per_frame[std::string("library ") + preset];
    if (p > 0 && l > 0)
      std::printf(
          "%s: pipeline %.1f fps (%.2f ms/frame), library full-frame detection %.1f fps "
          "(%.2f ms/frame): pipeline cost = %.2f x the library's (wall clock)\n",
          preset, 1.0 / p, p * 1e3, 1.0 / l, l * 1e3, p / l);
    const double pc = g_cpu_seconds_per_frame[std::string("pipeline ") + preset];
    const double lc = g_cpu_seconds_per_frame[std::string("library ") + preset];
    if (pc > 0 && lc > 0)
      std::printf(
          "%s, CPU time: pipeline %.1f fps (%.2f ms/frame), library %.1f fps (%.2f "
          "ms/frame): ratio %.2f\n",
          preset, 1.0 / pc, pc * 1e3, 1.0 / lc, lc * 1e3, pc / lc);
  }
  std::filesystem::remove(std::filesystem::temp_directory_path() / "tagtruth_bench.csv");
  benchmark::Shutdown();
  return 0;
}
