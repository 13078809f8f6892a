// The tracking detector against the AprilTag library's own full-frame detection, in one
// run, with the same thread count (DESIGN.md "Targets"; docs/detector.md).
//
// Cost: per frame, the whole loop (tracking detection, body pose, EKF, CSV row) and its
// detection stage alone, on pre-rendered frames of the simulator's presets played forward
// and back (so the motion stays continuous while the frames repeat), against the library
// on the same frames with the settings a user would pick for the job: decimate 2 at
// 1280x720 (tags of 45 px), decimate 1 at 640x480 (tags of 15-20 px, lost at decimate 2).
// CPU time of the whole process is the figure (it counts worker threads and does not
// depend on what else runs on a shared machine); wall time is printed too.
//
// Recall (--recall, after the benchmarks): every frame of a run goes through the loop
// while an observer runs the library's full-frame decimate-1 detection on the same lent
// frame; per run, the tags the loop's pose used as a share of the layout tags the library
// found, and how far the loop's corners are from the library's for the same tag. On the
// simulator presets and, when present, on the independent scenes
// (../shared/testdata/independent-scenes, docs/detector.md).
//
// --upsample-below=PX sets [detector] upsample_below_px for the loop's benchmarks and the
// recall (0: regions searched as the frame has them, as the library's own full frame).
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <benchmark/benchmark.h>
#include <time.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "app/system.hpp"
#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "tagtruth/core/vision/edge_refine.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"

namespace {

using namespace tagtruth;

constexpr int kFrames = 90;  // 3 s of motion, played forward and back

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
    // From 10 s on: the testbed is slewing in yaw (MotionProfile::paperManeuvers).
    cam.renderFrame(static_cast<std::uint64_t>(300 + i), r.frames.back().data(), r.width);
  }
  return r;
}

// Frame k of 0, 1, ..., n-1, n-2, ..., 1, 0, 1, ...: continuous motion, forever.
std::size_t pingPong(std::uint64_t k, std::size_t n) {
  const std::uint64_t period = 2 * (n - 1);
  const std::uint64_t m = k % period;
  return static_cast<std::size_t>(m < n ? m : period - m);
}

class MemoryCamera final : public hal::Camera {
 public:
  explicit MemoryCamera(const Recording& r) : r_(r) {}
  hal::Status start() override { return hal::Status::kOk; }
  void stop() override {}
  hal::Status acquire(hal::Frame& f, int) override {
    const auto& px = r_.frames[pingPong(seq_, r_.frames.size())];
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

double processCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

struct Cost {
  double cpu_s = 0;          // process CPU per frame
  double wall_s = 0;         // wall clock per frame
  double detect_wall_s = 0;  // the loop's detection stage (mean), wall
};
std::map<std::string, Cost> g_cost;

std::string key(const char* what, const char* preset, int threads) {
  return std::string(what) + " " + preset + " threads " + std::to_string(threads);
}

// --upsample-below=PX: [detector] upsample_below_px for the loop's benchmarks (< 0: default).
double g_upsample_below_px = -1.0;

void BM_Tracking(benchmark::State& state, const char* preset) {
  const int threads = static_cast<int>(state.range(0));
  const Recording& r = recording(preset);
  firmware::Config c = firmware::defaultConfig();
  c.camera.preset = preset;
  c.detector.threads = threads;
  if (g_upsample_below_px >= 0.0) c.detector.upsample_below_px = g_upsample_below_px;
  const platform::sim::TestbedScenario s = firmware::simScenario(c);
  firmware::PipelineParts parts;
  parts.camera = std::make_unique<MemoryCamera>(r);
  parts.intrinsics = s.intrinsics;
  parts.layout = s.layout;
  parts.R_IC = s.R_IC;
  parts.detector = c.detector;
  parts.filter = c.filter;
  parts.measurement_noise = c.measurement_noise;
  parts.csv_path =
      (std::filesystem::temp_directory_path() / "tagtruth_bench_tracking.csv").string();
  platform::SystemClock clock;
  std::string error;
  auto p = firmware::Pipeline::create(std::move(parts), clock, error);
  if (!p || !p->start(error)) {
    state.SkipWithError(error.c_str());
    return;
  }
  for (int i = 0; i < 30; ++i) (void)p->step(0);  // the filter initialises, tracking starts
  const firmware::TrackingStats t0s = p->tracker().stats();
  const std::uint64_t frames0 = p->stats().frames;
  const std::uint64_t measured0 = p->stats().measured;
  const std::uint64_t detect_n0 = p->latency()[firmware::LatencyStage::kDetect].count();
  const double detect_sum0 =
      p->latency()[firmware::LatencyStage::kDetect].meanNs() * static_cast<double>(detect_n0);
  const auto w0 = std::chrono::steady_clock::now();
  const double c0 = processCpuSeconds();
  for (auto _ : state) benchmark::DoNotOptimize(p->step(0));
  const double n = static_cast<double>(state.iterations());
  Cost& cost = g_cost[key("tracking", preset, threads)];
  cost.cpu_s = (processCpuSeconds() - c0) / n;
  cost.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count() / n;
  const core::LatencyHistogram& dh = p->latency()[firmware::LatencyStage::kDetect];
  cost.detect_wall_s = (dh.meanNs() * static_cast<double>(dh.count()) - detect_sum0) * 1e-9 /
                       static_cast<double>(dh.count() - detect_n0);
  const firmware::TrackingStats& ts = p->tracker().stats();
  const double frames = static_cast<double>(p->stats().frames - frames0);
  state.counters["measured"] = static_cast<double>(p->stats().measured - measured0) / frames;
  state.counters["full_search_share"] =
      static_cast<double>(ts.full_searches - t0s.full_searches) / frames;
  state.counters["tracked_tags_per_frame"] =
      static_cast<double>(ts.tracked_tags - t0s.tracked_tags) / frames;
  state.counters["decimate"] = p->tracker().fullSearchDecimate();
}

void BM_LibraryFullFrame(benchmark::State& state, const char* preset, double decimate) {
  const int threads = static_cast<int>(state.range(0));
  const Recording& r = recording(preset);
  apriltag_family_t* fam = tag36h11_create();
  apriltag_detector_t* td = apriltag_detector_create();
  apriltag_detector_add_family_bits(td, fam, 2);  // the same decoding as the loop's
  td->quad_decimate = static_cast<float>(decimate);
  td->nthreads = threads;
  std::uint64_t i = 0;
  int found = 0;
  const auto w0 = std::chrono::steady_clock::now();
  const double c0 = processCpuSeconds();
  for (auto _ : state) {
    auto& px = r.frames[pingPong(i++, r.frames.size())];
    image_u8_t im{r.width, r.height, r.width, const_cast<std::uint8_t*>(px.data())};
    zarray_t* d = apriltag_detector_detect(td, &im);
    found += zarray_size(d);
    apriltag_detections_destroy(d);
  }
  const double n = static_cast<double>(state.iterations());
  char what[64];
  std::snprintf(what, sizeof(what), "library decimate %g", decimate);
  Cost& cost = g_cost[key(what, preset, threads)];
  cost.cpu_s = (processCpuSeconds() - c0) / n;
  cost.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count() / n;
  state.counters["tags_per_frame"] = static_cast<double>(found) / n;
  apriltag_detector_destroy(td);
  tag36h11_destroy(fam);
}

BENCHMARK_CAPTURE(BM_Tracking, 1280x720_default, "default")
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(3.0);
BENCHMARK_CAPTURE(BM_LibraryFullFrame, 1280x720_default_decimate2, "default", 2.0)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(3.0);
BENCHMARK_CAPTURE(BM_Tracking, 640x480_hard, "hard")
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(3.0);
BENCHMARK_CAPTURE(BM_LibraryFullFrame, 640x480_hard_decimate1, "hard", 1.0)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(3.0);

void printRatios() {
  struct Pair {
    const char* preset;
    const char* library;
  };
  for (const Pair& pr :
       {Pair{"default", "library decimate 2"}, Pair{"hard", "library decimate 1"}}) {
    for (int threads : {1, 2}) {
      const auto t = g_cost.find(key("tracking", pr.preset, threads));
      const auto l = g_cost.find(key(pr.library, pr.preset, threads));
      if (t == g_cost.end() || l == g_cost.end() || l->second.cpu_s <= 0) continue;
      std::printf(
          "%s, %d thread(s): loop %.2f ms CPU/frame (wall %.2f, detection stage %.2f ms), "
          "%s %.2f ms CPU/frame (wall %.2f): loop/library = %.3f CPU, %.3f wall, "
          "detection/library %.3f wall\n",
          pr.preset, threads, t->second.cpu_s * 1e3, t->second.wall_s * 1e3,
          t->second.detect_wall_s * 1e3, pr.library, l->second.cpu_s * 1e3, l->second.wall_s * 1e3,
          t->second.cpu_s / l->second.cpu_s, t->second.wall_s / l->second.wall_s,
          t->second.detect_wall_s / l->second.wall_s);
    }
  }
}

// ---- recall ----------------------------------------------------------------------

// Runs the library full frame at decimate 1 on every frame the loop processes.
class RecallObserver final : public firmware::FrameObserver {
 public:
  RecallObserver(const core::TagLayout& layout, double edge_search_px, std::vector<double>* diffs)
      : layout_(layout), diffs_(diffs) {
    edge_.range_px = edge_search_px;
    library_diffs.reserve(20000);
    fam_ = tag36h11_create();
    td_ = apriltag_detector_create();
    apriltag_detector_add_family_bits(td_, fam_, 2);
    td_->quad_decimate = 1.0f;
    td_->nthreads = 2;
  }
  ~RecallObserver() override {
    apriltag_detector_destroy(td_);
    tag36h11_destroy(fam_);
  }
  void onFrame(const hal::Frame& frame, const core::DetectionSet& detections,
               const core::BodyPoseResult& pose, const core::AttitudeSample&) override {
    image_u8_t im{frame.width, frame.height, frame.stride, const_cast<std::uint8_t*>(frame.pixels)};
    zarray_t* d = apriltag_detector_detect(td_, &im);
    for (int i = 0; i < zarray_size(d); ++i) {
      apriltag_detection_t* det = nullptr;
      zarray_get(d, i, &det);
      if (det->hamming > 2 || layout_.find(det->id) == nullptr) continue;
      ++library_tags;
      for (const core::TagDetection& t : detections) {
        if (t.id != det->id) continue;
        ++detected_both;
        // The library's corners, and those refitted as the loop's detector does
        // ([detector] edge_search_px): the full-frame detection the loop stands for.
        std::array<core::Vec2, 4> library, refitted;
        for (std::size_t c = 0; c < 4; ++c)
          library[c] = core::fromAprilTagPixel(det->p[c][0], det->p[c][1]);
        refitted = library;
        if (edge_.range_px > 0.0)
          (void)core::refineTagCorners({frame.pixels, frame.width, frame.height, frame.stride},
                                       edge_, refitted);
        double m = 0, m_library = 0;
        for (std::size_t c = 0; c < 4; ++c) {
          m = std::max(m, (t.corners_px[c] - refitted[c]).norm());
          m_library = std::max(m_library, (t.corners_px[c] - library[c]).norm());
        }
        diffs_->push_back(m);
        library_diffs.push_back(m_library);
      }
    }
    apriltag_detections_destroy(d);
    detected += detections.count;
    if (pose.ok) used += pose.tags_used;
    ++frames;
  }
  std::uint64_t library_tags = 0, detected = 0, detected_both = 0, used = 0, frames = 0;
  std::vector<double> library_diffs;  // against the library's corners as they come

 private:
  const core::TagLayout& layout_;
  std::vector<double>* diffs_;
  core::EdgeRefineOptions edge_;
  apriltag_family_t* fam_ = nullptr;
  apriltag_detector_t* td_ = nullptr;
};

void reportRecall(const char* name, firmware::Config config, const firmware::RunSetup& setup) {
  firmware::PipelineParts parts;
  std::string banner, error;
  if (!firmware::makePipelineParts(config, setup, parts, banner, error)) {
    std::printf("recall %s: %s\n", name, error.c_str());
    return;
  }
  const core::TagLayout layout = parts.layout;
  platform::SystemClock clock;
  auto p = firmware::Pipeline::create(std::move(parts), clock, error);
  if (!p) {
    std::printf("recall %s: %s\n", name, error.c_str());
    return;
  }
  std::vector<double> diffs;
  diffs.reserve(20000);
  RecallObserver obs(layout, config.detector.edge_search_px, &diffs);
  p->addObserver(&obs);
  if (!p->run(nullptr, setup.max_frames, nullptr, 0.0, error)) {
    std::printf("recall %s: %s\n", name, error.c_str());
    return;
  }
  std::sort(diffs.begin(), diffs.end());
  std::sort(obs.library_diffs.begin(), obs.library_diffs.end());
  auto pctOf = [](const std::vector<double>& v, double q) {
    return v.empty() ? 0.0 : v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
  };
  auto pct = [&](double q) { return pctOf(diffs, q); };
  const firmware::TrackingStats& ts = p->tracker().stats();
  const double lib = static_cast<double>(std::max<std::uint64_t>(obs.library_tags, 1));
  std::printf(
      "recall %s: %llu frames, %llu measured; library full-frame decimate 1 found %llu layout "
      "tags; the loop detected %llu (%.1f %%), its poses used %llu (%.1f %% of the library's); "
      "same tag in both: %llu, corner difference (both refitted, edge search %g px) max %.4f "
      "px, p99 %.4f, median %.4f (against the library's own: p99 %.4f, median %.4f); "
      "full-frame searches %llu (%.1f %% of frames), tracked tags %llu, lost frames %llu, "
      "regions upsampled %llu\n",
      name, static_cast<unsigned long long>(obs.frames),
      static_cast<unsigned long long>(p->stats().measured),
      static_cast<unsigned long long>(obs.library_tags),
      static_cast<unsigned long long>(obs.detected),
      100.0 * static_cast<double>(obs.detected) / lib, static_cast<unsigned long long>(obs.used),
      100.0 * static_cast<double>(obs.used) / lib,
      static_cast<unsigned long long>(obs.detected_both), config.detector.edge_search_px,
      diffs.empty() ? 0.0 : diffs.back(), pct(0.99), pct(0.5), pctOf(obs.library_diffs, 0.99),
      pctOf(obs.library_diffs, 0.5), static_cast<unsigned long long>(ts.full_searches),
      100.0 * static_cast<double>(ts.full_searches) /
          static_cast<double>(std::max<std::uint64_t>(ts.frames, 1)),
      static_cast<unsigned long long>(ts.tracked_tags),
      static_cast<unsigned long long>(ts.lost_frames),
      static_cast<unsigned long long>(ts.upsampled_regions));
  std::fflush(stdout);
}

void recall(std::uint64_t sim_frames) {
  for (const char* preset : {"default", "hard"}) {
    firmware::Config c = firmware::defaultConfig();
    if (g_upsample_below_px >= 0.0) c.detector.upsample_below_px = g_upsample_below_px;
    c.camera.preset = preset;
    firmware::RunSetup setup;
    setup.realtime = false;
    setup.max_frames = sim_frames;
    reportRecall((std::string("sim ") + preset).c_str(), c, setup);
  }
  const std::filesystem::path scenes =
      std::filesystem::path(TAGTRUTH_TEST_DATA_DIR) / "independent-scenes";
  for (const char* scene : {"fast-720", "small-tags-480"}) {
    const std::filesystem::path dir = scenes / scene;
    firmware::Config c = firmware::defaultConfig();
    std::string error;
    if (!std::filesystem::is_directory(dir) ||
        !firmware::loadConfig((dir / "config.toml").string(), c, error)) {
      std::printf("recall %s: not available (%s)\n", scene, dir.c_str());
      continue;
    }
    if (g_upsample_below_px >= 0.0) c.detector.upsample_below_px = g_upsample_below_px;
    firmware::RunSetup setup;
    setup.realtime = false;
    setup.replay_directory = dir.string();
    reportRecall(scene, c, setup);
  }
}

}  // namespace

int main(int argc, char** argv) {
  bool want_recall = false;
  std::uint64_t sim_frames = 600;
  std::vector<char*> rest;
  for (int i = 0; i < argc; ++i) {
    if (std::strcmp(argv[i], "--recall") == 0) {
      want_recall = true;
    } else if (std::strncmp(argv[i], "--upsample-below=", 17) == 0) {
      g_upsample_below_px = std::atof(argv[i] + 17);
    } else if (std::strncmp(argv[i], "--recall-frames=", 16) == 0) {
      want_recall = true;
      sim_frames = std::strtoull(argv[i] + 16, nullptr, 10);
    } else {
      rest.push_back(argv[i]);
    }
  }
  int n = static_cast<int>(rest.size());
  benchmark::Initialize(&n, rest.data());
  benchmark::RunSpecifiedBenchmarks();
  printRatios();
  if (want_recall) recall(sim_frames);
  std::filesystem::remove(std::filesystem::temp_directory_path() / "tagtruth_bench_tracking.csv");
  benchmark::Shutdown();
  return 0;
}
