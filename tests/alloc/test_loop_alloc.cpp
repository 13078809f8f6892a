// The per-frame path of the loop allocates nothing except inside the AprilTag library
// (STYLE.md "Fixed allocation"). Counting allocator: tests/support.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <thread>
#include <vector>

#include "alloc_counter.hpp"
#include "app/system.hpp"
#include "config/config.hpp"
#include "detection/detector.hpp"
#include "loop/pipeline.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/sim/scenario.hpp"

namespace tagtruth::firmware {
namespace {

// The hooks run around every call into the AprilTag library, on the thread making it
// (the tracking detector's regions run on worker threads): allocations on that thread
// meanwhile are the library's, and so is everything on the library's own worker-pool
// threads (with threads > 1 its full-frame search runs there). See alloc_counter.hpp.
void beforeDetect(void* /*context*/) {
  testing::enterLibraryRegion();
}
void afterDetect(void* /*context*/) {
  testing::leaveLibraryRegion();
}

TEST(LoopAlloc, PositiveControlCountsAVectorAllocation) {
  testing::AllocationScope scope;
  std::vector<int>* v = new std::vector<int>(100);
  EXPECT_GE(scope.allocations(), 2u);
  delete v;
}

void expectOnlyTheLibraryAllocates(int threads) {
  const std::string csv =
      (std::filesystem::temp_directory_path() / "tagtruth_alloc_loop.csv").string();
  Config config = defaultConfig();
  config.detector.threads = threads;
  OutputConfig udp;
  udp.kind = "udp";
  udp.format = "mavlink";
  udp.destination = "127.0.0.1:14599";
  config.outputs.push_back(udp);
  OutputConfig native = udp;
  native.format = "native";
  native.destination = "127.0.0.1:47899";
  config.outputs.push_back(native);
  // The live fixed-lag smoother on: its rings are allocated at start-up too.
  config.lag_frames = 5;
  // Every per-frame path: the rolling-shutter correction, and the pivot prior from the
  // first frame (the simulator turns about B's origin), with the pivot learnt beside it
  // (its fits at frames 60 and 75).
  config.camera.readout_s = 0.02;
  // Every region upsampled (the default preset's 42 px tags are over the default 24 px).
  config.detector.upsample_below_px = kMaxUpsampleBelowPx;
  const platform::sim::TestbedScenario scene = simScenario(config);
  config.pivot.body_m = core::Vec3::Zero();
  config.pivot.camera_m = -(scene.R_IC.transpose() * scene.p_I_camera);
  config.pivot.refine = true;  // as the calibration store's pivot is
  RunSetup setup;
  setup.realtime = false;
  setup.csv_path = csv;
  PipelineParts parts;
  std::string banner, error;
  ASSERT_TRUE(makePipelineParts(config, setup, parts, banner, error)) << error;
  platform::SystemClock clock;
  std::unique_ptr<Pipeline> p = Pipeline::create(std::move(parts), clock, error);
  ASSERT_TRUE(p) << error;
  ASSERT_TRUE(p->start(error)) << error;
  StageHooks hooks;
  hooks.before_detect = beforeDetect;
  hooks.after_detect = afterDetect;
  p->setHooks(hooks);

  // Warm-up: the filter initialises, stdio and the sockets settle.
  for (int i = 0; i < 10; ++i) ASSERT_EQ(p->step(1000), StepResult::kFrame);
  constexpr int kFrames = 70;
  testing::watchThisThread();
  const std::uint64_t own_at_start = testing::ownAllocationCount();
  const std::uint64_t full_searches_at_start = p->tracker().stats().full_searches;
  const std::uint64_t tracked_at_start = p->tracker().stats().tracked_tags;
  const std::uint64_t upsampled_at_start = p->tracker().stats().upsampled_regions;
  testing::AllocationScope scope;
  for (int i = 0; i < kFrames; ++i) ASSERT_EQ(p->step(1000), StepResult::kFrame);
  const std::uint64_t total = scope.allocations();
  const std::uint64_t ours = testing::ownAllocationCount() - own_at_start;
  const std::uint64_t library = total - ours;
  std::printf(
      "per frame: %.1f allocations inside the AprilTag library, %.2f in the rest of the "
      "loop (%d frames, %llu measured, %llu full-frame searches, %llu tags tracked)\n",
      static_cast<double>(library) / kFrames, static_cast<double>(ours) / kFrames, kFrames,
      static_cast<unsigned long long>(p->stats().measured),
      static_cast<unsigned long long>(p->tracker().stats().full_searches - full_searches_at_start),
      static_cast<unsigned long long>(p->tracker().stats().tracked_tags - tracked_at_start));
  EXPECT_EQ(ours, 0u);
  EXPECT_GT(library, 0u) << "the library is known to allocate; the hooks must see it";
  // Both detection paths ran inside the counted frames: regions and full-frame searches.
  EXPECT_GT(p->tracker().stats().tracked_tags, tracked_at_start);
  EXPECT_GT(p->tracker().stats().full_searches, full_searches_at_start);
  EXPECT_GT(p->tracker().stats().upsampled_regions, upsampled_at_start + kFrames);
  EXPECT_GE(p->stats().measured, 45u);
  EXPECT_EQ(p->csv().rows(), 75u) << "rows wait lag_frames frames";
  EXPECT_GE(p->stats().pivot_prior, 40u);        // the prior path ran
  EXPECT_TRUE(p->pivotLearntBeside().fitted());  // and the fits beside it
  p->stop();
  EXPECT_EQ(p->csv().rows(), 80u) << "stop() writes the rows still waiting";
  std::filesystem::remove(csv);
}

TEST(LoopAlloc, PositiveControlCountsOwnAllocationsOutsideLibraryRegionsOnWatchedThreads) {
  testing::watchThisThread();
  const std::uint64_t own_at_start = testing::ownAllocationCount();
  std::vector<int>* outside = new std::vector<int>(10);
  EXPECT_GE(testing::ownAllocationCount() - own_at_start, 2u);
  const std::uint64_t own_before_region = testing::ownAllocationCount();
  testing::enterLibraryRegion();
  std::vector<int>* inside = new std::vector<int>(10);
  testing::leaveLibraryRegion();
  EXPECT_EQ(testing::ownAllocationCount(), own_before_region);
  std::uint64_t own_seen_by_other = 1;
  std::thread other([&own_seen_by_other] {  // not watched: the library's own kind of thread
    const std::uint64_t before = testing::ownAllocationCount();
    delete new std::vector<int>(10);
    own_seen_by_other = testing::ownAllocationCount() - before;
  });
  other.join();
  EXPECT_EQ(own_seen_by_other, 0u);
  delete inside;
  delete outside;
}

TEST(LoopAlloc, PerFramePathAllocatesOnlyInsideTheAprilTagLibrary) {
  expectOnlyTheLibraryAllocates(1);
}

// Regions of interest on a worker thread as well as on the loop thread.
TEST(LoopAlloc, PerFramePathWithTwoDetectorThreadsAllocatesOnlyInsideTheLibrary) {
  expectOnlyTheLibraryAllocates(2);
}

}  // namespace
}  // namespace tagtruth::firmware
