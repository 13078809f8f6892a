// Soak: 100,000 frames through the whole loop (Pipeline: acquire, AprilTag detect, body
// pose, EKF, release) from the simulated V4L2 driver, captured by V4l2Camera on a
// ThreadedCamera capture thread, with an unplug and replug half way. Resident memory
// (VmRSS) is sampled every 10,000 frames and must stay flat.
//
// The frames are small (160x120 GREY, 2000 fps paced by the clock) with a moving square
// and no tags, so detection is cheap and the test takes about a minute; the loop runs predict-only
// throughout (no tag measurement), which exercises every stage but the filter update.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <memory>
#include <thread>
#include <vector>

#include "loop/pipeline.hpp"
#include "tagtruth/core/calibration/calibration_plate.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/linux/threaded_camera.hpp"
#include "tagtruth/platform/linux/v4l2_camera.hpp"
#include "tagtruth/platform/mock/sim_v4l2_driver.hpp"

namespace tagtruth {
namespace {

long residentKb() {
  std::FILE* f = std::fopen("/proc/self/status", "r");
  if (f == nullptr) return -1;
  char line[256];
  long kb = -1;
  while (std::fgets(line, sizeof(line), f) != nullptr)
    if (std::sscanf(line, "VmRSS: %ld kB", &kb) == 1) break;
  std::fclose(f);
  return kb;
}

constexpr int kWidth = 160;
constexpr int kHeight = 120;

// Owns the whole capture chain so the Pipeline can own it as one hal::Camera.
class SimulatedV4l2Chain final : public hal::Camera {
 public:
  SimulatedV4l2Chain()
      : driver_({config()}),
        threaded_(std::make_unique<platform::V4l2Camera>(driver_, options())) {}
  hal::Status start() override { return threaded_.start(); }
  void stop() override { threaded_.stop(); }
  hal::Status acquire(hal::Frame& f, int timeout_ms) override {
    return threaded_.acquire(f, timeout_ms);
  }
  void release(const hal::Frame& f) override { threaded_.release(f); }
  hal::CameraStats stats() const override { return threaded_.stats(); }
  const char* lastError() const override { return threaded_.lastError(); }
  platform::mock::SimV4l2Driver& driver() { return driver_; }
  platform::V4l2Camera& v4l2() { return static_cast<platform::V4l2Camera&>(threaded_.inner()); }
  platform::ThreadedCamera& threaded() { return threaded_; }

 private:
  static platform::mock::SimV4l2DeviceConfig config() {
    platform::mock::SimV4l2DeviceConfig c;
    // Paced by the clock like a real camera, at 2000 fps so 100,000 frames take a minute.
    c.formats = {{0x59455247 /* GREY */, {{kWidth, kHeight}}, {2000}}};
    c.paced = true;
    c.renderer = [](std::uint8_t* luma, int w, int h, int stride, std::uint64_t seq) {
      const int sx = static_cast<int>(seq % static_cast<std::uint64_t>(w - 24));
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          luma[y * stride + x] = (x >= sx && x < sx + 20 && y >= 40 && y < 60) ? 230 : 90;
    };
    return c;
  }
  static platform::V4l2CameraOptions options() {
    platform::V4l2CameraOptions o;
    o.width = kWidth;
    o.height = kHeight;
    o.fps = 2000;
    o.format = platform::V4l2PixelFormat::kGrey;
    o.backoff_initial_ms = 20;
    o.backoff_max_ms = 200;
    return o;
  }
  platform::mock::SimV4l2Driver driver_;
  platform::ThreadedCamera threaded_;  // owns the V4L2 camera
};

TEST(Soak, HundredThousandFramesFlatMemoryAndAnUnplugSurvived) {
  auto chain = std::make_unique<SimulatedV4l2Chain>();
  SimulatedV4l2Chain* cam = chain.get();
  firmware::PipelineParts parts;
  parts.camera = std::move(chain);
  parts.intrinsics.width = kWidth;
  parts.intrinsics.height = kHeight;
  parts.intrinsics.fx = parts.intrinsics.fy = 150.0;
  parts.intrinsics.cx = 79.5;
  parts.intrinsics.cy = 59.5;
  parts.layout = core::defaultCalibrationPlate();
  parts.calibrated = false;
  parts.detector.decimate = 1.0;
  platform::SystemClock clock;
  std::string error;
  std::unique_ptr<firmware::Pipeline> loop =
      firmware::Pipeline::create(std::move(parts), clock, error);
  ASSERT_NE(loop, nullptr) << error;
  ASSERT_TRUE(loop->start(error)) << error;

  constexpr std::uint64_t kFrames = 100000;
  std::vector<long> rss;
  std::uint64_t frames = 0;
  std::uint64_t lost_results = 0;
  std::uint64_t last_sequence = 0;
  std::uint64_t outage_gap = 0;
  bool after_outage = false;
  bool unplugged = false;
  bool replugged = false;
  auto unplug_time = std::chrono::steady_clock::now();
  int guard = 0;
  while (frames < kFrames && guard < 1000000) {
    ++guard;
    if (frames == kFrames / 2 && !unplugged) {
      cam->driver().unplug("/dev/video0");
      unplugged = true;
      unplug_time = std::chrono::steady_clock::now();
    }
    if (unplugged && !replugged &&
        std::chrono::steady_clock::now() - unplug_time > std::chrono::milliseconds(300)) {
      cam->driver().replug("/dev/video0");
      replugged = true;
    }
    const firmware::StepResult r = loop->step(100);
    if (r == firmware::StepResult::kDeviceLost) {
      ++lost_results;
      after_outage = true;
      continue;
    }
    if (r != firmware::StepResult::kFrame) continue;
    const std::uint64_t seq = loop->lastSample().sequence;
    if (after_outage && seq > last_sequence) outage_gap = seq - last_sequence - 1;
    after_outage = false;
    last_sequence = seq;
    ++frames;
    if (frames % 10000 == 0) rss.push_back(residentKb());
  }
  loop->stop();
  ASSERT_EQ(frames, kFrames);
  std::printf("soak: %llu frames; VmRSS kB every 10000 frames:",
              static_cast<unsigned long long>(frames));
  for (long kb : rss) std::printf(" %ld", kb);
  std::printf(
      "\nsoak: device-lost results %llu, reconnects %d, reopen attempts %d, sequence "
      "gap across the outage %llu frames, loop stats dropped %llu, newest-wins drops %llu\n",
      static_cast<unsigned long long>(lost_results), cam->v4l2().reconnects(),
      cam->v4l2().reopenAttempts(), static_cast<unsigned long long>(outage_gap),
      static_cast<unsigned long long>(loop->stats().dropped),
      static_cast<unsigned long long>(cam->threaded().newestWinsDrops()));
  ASSERT_EQ(rss.size(), 10u);
  // Flat: after the first 10,000 frames (allocator warm-up), resident memory grows by
  // less than 256 kB over the remaining 90,000 frames.
  const long lo = *std::min_element(rss.begin() + 1, rss.end());
  const long hi = *std::max_element(rss.begin() + 1, rss.end());
  EXPECT_LT(hi - lo, 256) << "VmRSS moved by " << (hi - lo) << " kB";
  EXPECT_LE(rss.back() - rss[1], 256);
  // The unplug: reported, survived, and visible as a gap of about 300 ms of frames
  // (600 at 2000 fps; more while the backoff waits).
  EXPECT_GT(lost_results, 0u);
  EXPECT_EQ(cam->v4l2().reconnects(), 1);
  EXPECT_GE(outage_gap, 500u);
  EXPECT_EQ(cam->driver().badMunmaps(), 0);
}

}  // namespace
}  // namespace tagtruth
