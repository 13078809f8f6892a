// The capture path allocates nothing per frame: V4l2Camera (GREY lent from the mmap
// buffer, YUYV de-interleaved into the pool) behind the V4l2Io seam, alone and on a
// ThreadedCamera capture thread (SPSC queues, eventfds), including sequence gaps,
// poll timeouts and EAGAIN on the way. The counter sees every thread's allocations.
// (MJPEG is left out: libjpeg allocates inside every decode.)
#include <gtest/gtest.h>

#include <memory>
#include <thread>
#include <vector>

#include "alloc_counter.hpp"
#include "tagtruth/platform/linux/threaded_camera.hpp"
#include "tagtruth/platform/linux/v4l2_camera.hpp"
#include "tagtruth/platform/mock/sim_v4l2_driver.hpp"

namespace tagtruth::platform {
namespace {

V4l2CameraOptions options(V4l2PixelFormat format) {
  V4l2CameraOptions o;
  o.width = 640;
  o.height = 480;
  o.format = format;
  o.log = nullptr;
  return o;
}

TEST(CaptureAlloc, CounterSeesAllocationsOnAnyThread) {  // positive control
  const testing::AllocationScope scope;
  std::thread t([] { auto p = std::make_unique<std::vector<int>>(100); });
  t.join();
  EXPECT_GE(scope.allocations(), 2u);
}

void expectNoAllocationsPerFrame(V4l2PixelFormat format) {
  mock::SimV4l2Driver driver;
  V4l2Camera cam(driver, options(format));
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  hal::Frame f;
  for (int i = 0; i < 20; ++i) {  // warm-up
    ASSERT_EQ(cam.acquire(f, 100), hal::Status::kOk);
    cam.release(f);
  }
  const testing::AllocationScope scope;
  int frames = 0;
  for (int i = 0; i < 5000; ++i) {
    if (i % 1000 == 500) {
      driver.injectSequenceGap(3);
      driver.injectPollTimeouts(1);
      driver.injectEagain(2);
    }
    const hal::Status s = cam.acquire(f, 100);
    if (s == hal::Status::kOk) {
      ++frames;
      cam.release(f);
    }
  }
  const std::uint64_t allocations = scope.allocations();
  EXPECT_EQ(allocations, 0u) << "over " << frames << " frames";
  EXPECT_GT(frames, 4900);
  EXPECT_EQ(cam.stats().dropped, 15u);
}

TEST(CaptureAlloc, V4l2GreyAllocatesNothingPerFrame) {
  expectNoAllocationsPerFrame(V4l2PixelFormat::kGrey);
}
TEST(CaptureAlloc, V4l2YuyvAllocatesNothingPerFrame) {
  expectNoAllocationsPerFrame(V4l2PixelFormat::kYuyv);
}

TEST(CaptureAlloc, ThreadedV4l2CaptureAllocatesNothingPerFrame) {
  mock::SimV4l2Driver driver;
  ThreadedCamera cam(std::make_unique<V4l2Camera>(driver, options(V4l2PixelFormat::kGrey)));
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  hal::Frame f;
  for (int i = 0; i < 50; ++i) {
    ASSERT_EQ(cam.acquire(f, 1000), hal::Status::kOk);
    cam.release(f);
  }
  const testing::AllocationScope scope;
  int frames = 0;
  for (int i = 0; i < 10000; ++i) {
    if (cam.acquire(f, 1000) == hal::Status::kOk) {
      ++frames;
      cam.release(f);
    }
  }
  const std::uint64_t allocations = scope.allocations();
  cam.stop();
  EXPECT_EQ(allocations, 0u) << "over " << frames << " frames (both threads)";
  EXPECT_EQ(frames, 10000);
}

}  // namespace
}  // namespace tagtruth::platform
