// The per-frame path of the loop allocates nothing except inside the AprilTag library
// (issue 3 item 5; STYLE.md "Fixed allocation"). Counting allocator: tests/support.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <vector>

#include "alloc_counter.hpp"
#include "config.hpp"
#include "pipeline.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/sim/scenario.hpp"

namespace tagtruth::firmware {
namespace {

struct DetectCounter {
  std::uint64_t at_start = 0;
  std::uint64_t library = 0;  // allocations made between before_detect and after_detect
};

void beforeDetect(void* c) {
  static_cast<DetectCounter*>(c)->at_start = testing::allocationCount();
}
void afterDetect(void* c) {
  auto* d = static_cast<DetectCounter*>(c);
  d->library += testing::allocationCount() - d->at_start;
}

TEST(LoopAlloc, PositiveControlCountsAVectorAllocation) {
  testing::AllocationScope scope;
  std::vector<int>* v = new std::vector<int>(100);
  EXPECT_GE(scope.allocations(), 2u);
  delete v;
}

TEST(LoopAlloc, PerFramePathAllocatesOnlyInsideTheAprilTagLibrary) {
  const std::string csv =
      (std::filesystem::temp_directory_path() / "tagtruth_alloc_loop.csv").string();
  Config config = defaultConfig();
  OutputConfig udp;
  udp.kind = "udp";
  udp.format = "mavlink";
  udp.destination = "127.0.0.1:14599";
  config.outputs.push_back(udp);
  OutputConfig native = udp;
  native.format = "native";
  native.destination = "127.0.0.1:47899";
  config.outputs.push_back(native);
  // Every per-frame path: the rolling-shutter correction, and the pivot prior from the
  // first frame (the simulator turns about B's origin), with its refits from frame 45.
  config.camera.readout_s = 0.02;
  const platform::sim::TestbedScenario scene = simScenario(config);
  config.pivot.body_m = core::Vec3::Zero();
  config.pivot.camera_m = -(scene.R_IC.transpose() * scene.p_I_camera);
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
  DetectCounter counter;
  StageHooks hooks;
  hooks.before_detect = beforeDetect;
  hooks.after_detect = afterDetect;
  hooks.context = &counter;
  p->setHooks(hooks);

  // Warm-up: the filter initialises, stdio and the sockets settle.
  for (int i = 0; i < 10; ++i) ASSERT_EQ(p->step(1000), StepResult::kFrame);
  counter.library = 0;
  constexpr int kFrames = 40;
  testing::AllocationScope scope;
  for (int i = 0; i < kFrames; ++i) ASSERT_EQ(p->step(1000), StepResult::kFrame);
  const std::uint64_t total = scope.allocations();
  const std::uint64_t ours = total - counter.library;
  std::printf(
      "per frame: %.1f allocations inside the AprilTag library, %.2f in the rest of the "
      "loop (%d frames, %llu measured)\n",
      static_cast<double>(counter.library) / kFrames, static_cast<double>(ours) / kFrames, kFrames,
      static_cast<unsigned long long>(p->stats().measured));
  EXPECT_EQ(ours, 0u);
  EXPECT_GT(counter.library, 0u) << "the library is known to allocate; the hooks must see it";
  EXPECT_GE(p->stats().measured, 45u);
  EXPECT_EQ(p->csv().rows(), 50u);
  EXPECT_GE(p->stats().pivot_prior, 40u);  // the prior path ran
  p->stop();
  std::filesystem::remove(csv);
}

}  // namespace
}  // namespace tagtruth::firmware
