// ThreadedCamera: frames cross from a capture thread through the SPSC queue in order,
// the newest frame wins when the consumer falls behind, statuses are passed on, and
// every frame goes back to the inner camera.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "tagtruth/platform/linux/threaded_camera.hpp"
#include "tagtruth/platform/linux/v4l2_camera.hpp"
#include "tagtruth/platform/mock/sim_v4l2_driver.hpp"

namespace tagtruth::platform {
namespace {

// A camera with a few buffers that produces frames on demand, optionally a finite
// number, optionally failing once with a chosen status. Counts lends and returns.
class FakeCamera final : public hal::Camera {
 public:
  FakeCamera(int buffers, int total_frames) : buffers_(buffers), total_(total_frames) {}
  hal::Status start() override {
    started_ = true;
    return hal::Status::kOk;
  }
  void stop() override { stopped_ = true; }
  hal::Status acquire(hal::Frame& frame, int timeout_ms) override {
    calls_.fetch_add(1);
    if (fail_next_.load() != hal::Status::kOk) {
      const hal::Status s = fail_next_.exchange(hal::Status::kOk);
      return s;
    }
    if (total_ >= 0 && produced_ >= total_) return hal::Status::kEndOfStream;
    if (lent_.load() >= buffers_) {
      std::this_thread::sleep_for(std::chrono::milliseconds(timeout_ms < 5 ? timeout_ms : 5));
      return hal::Status::kWouldBlock;
    }
    frame = hal::Frame{};
    frame.pixels = pixels_;
    frame.width = 4;
    frame.height = 1;
    frame.stride = 4;
    frame.sequence = static_cast<std::uint64_t>(produced_++);
    frame.buffer_index = static_cast<int>(frame.sequence % 64);
    lent_.fetch_add(1);
    return hal::Status::kOk;
  }
  void release(const hal::Frame& frame) override {
    lent_.fetch_sub(1);
    released_sum_.fetch_add(frame.sequence + 1);
  }
  hal::CameraStats stats() const override { return {}; }
  const char* lastError() const override { return "fake camera unplugged"; }

  int lent() const { return lent_.load(); }
  int calls() const { return calls_.load(); }
  std::uint64_t releasedSum() const { return released_sum_.load(); }
  void failNext(hal::Status s) { fail_next_.store(s); }
  bool started_ = false;
  bool stopped_ = false;

 private:
  const std::uint8_t pixels_[4] = {1, 2, 3, 4};
  int buffers_;
  int total_;
  int produced_ = 0;
  std::atomic<int> lent_{0};
  std::atomic<int> calls_{0};
  std::atomic<std::uint64_t> released_sum_{0};
  std::atomic<hal::Status> fail_next_{hal::Status::kOk};
};

bool waitFor(const std::function<bool()>& done) {
  for (int i = 0; i < 2000; ++i) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return done();
}

TEST(ThreadedCamera, OneBufferGivesEveryFrameInOrderThenEndOfStream) {
  auto owned_inner = std::make_unique<FakeCamera>(1, 50);
  FakeCamera& inner = *owned_inner;
  ThreadedCamera cam(std::move(owned_inner));
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  EXPECT_TRUE(inner.started_);
  for (std::uint64_t i = 0; i < 50; ++i) {
    hal::Frame f;
    ASSERT_EQ(cam.acquire(f, 2000), hal::Status::kOk) << i;
    EXPECT_EQ(f.sequence, i);
    EXPECT_EQ(f.pixels[2], 3);
    cam.release(f);
  }
  hal::Frame f;
  EXPECT_EQ(cam.acquire(f, 2000), hal::Status::kEndOfStream);
  EXPECT_EQ(cam.stats().delivered, 50u);
  EXPECT_EQ(cam.newestWinsDrops(), 0u);
  cam.stop();
  EXPECT_TRUE(inner.stopped_);
  EXPECT_EQ(inner.lent(), 0);
}

TEST(ThreadedCamera, WhenTheConsumerFallsBehindTheNewestFrameWins) {
  auto owned_inner = std::make_unique<FakeCamera>(4, -1);
  FakeCamera& inner = *owned_inner;
  ThreadedCamera cam(std::move(owned_inner));
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  // The capture thread fills the queue with all four buffers while nobody consumes (a
  // fifth acquire, answered kWouldBlock, means the fourth frame was queued).
  ASSERT_TRUE(waitFor([&] { return inner.lent() == 4 && inner.calls() >= 5; }));
  hal::Frame f;
  ASSERT_EQ(cam.acquire(f, 1000), hal::Status::kOk);
  // The latest of frames 0..3, or later: the frames acquire() gives back while it empties
  // the queue can be refilled and queued behind (seen under load).
  EXPECT_GE(f.sequence, 3u) << "the latest of frames 0..3";
  EXPECT_EQ(cam.newestWinsDrops(), f.sequence) << "every older frame was dropped";
  EXPECT_EQ(cam.stats().dropped, f.sequence);
  // Frames 0 .. f.sequence-1 went back to the inner camera (sum of sequence+1).
  const std::uint64_t older_sum = f.sequence * (f.sequence + 1) / 2;
  ASSERT_TRUE(waitFor([&] { return inner.releasedSum() == older_sum; }));
  cam.release(f);
  hal::Frame g;
  ASSERT_EQ(cam.acquire(g, 1000), hal::Status::kOk);
  EXPECT_GT(g.sequence, f.sequence);
  cam.release(g);
  cam.stop();
  EXPECT_EQ(inner.lent(), 0) << "stop gives queued frames back";
}

TEST(ThreadedCamera, StatusesArePassedOnWithTheInnerCamerasMessage) {
  auto owned_inner = std::make_unique<FakeCamera>(1, -1);
  FakeCamera& inner = *owned_inner;
  ThreadedCamera cam(std::move(owned_inner));
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  hal::Frame f;
  ASSERT_EQ(cam.acquire(f, 1000), hal::Status::kOk);
  inner.failNext(hal::Status::kDeviceLost);  // takes effect once the buffer is back
  cam.release(f);
  hal::Status s = hal::Status::kOk;
  for (int i = 0; i < 100 && s == hal::Status::kOk; ++i) {
    s = cam.acquire(f, 1000);
    if (s == hal::Status::kOk) cam.release(f);
  }
  EXPECT_EQ(s, hal::Status::kDeviceLost);
  EXPECT_STREQ(cam.lastError(), "fake camera unplugged");
  ASSERT_EQ(cam.acquire(f, 1000), hal::Status::kOk) << "frames flow again afterwards";
  cam.release(f);
}

TEST(ThreadedCamera, TimesOutWhenNothingArrives) {
  ThreadedCamera cam(std::make_unique<FakeCamera>(1, 0));  // ends at once
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  hal::Frame f;
  EXPECT_EQ(cam.acquire(f, 1000), hal::Status::kEndOfStream);
  EXPECT_EQ(cam.acquire(f, 20), hal::Status::kTimeout);
}

// Gives a fixed script of statuses, one per acquire(), then kEndOfStream; counts calls.
class ScriptedStatusCamera final : public hal::Camera {
 public:
  explicit ScriptedStatusCamera(int skipped) : skipped_(skipped) {}
  hal::Status start() override { return hal::Status::kOk; }
  void stop() override {}
  hal::Status acquire(hal::Frame&, int) override {
    const int n = calls_.fetch_add(1);
    return n < skipped_ ? hal::Status::kSkipped : hal::Status::kEndOfStream;
  }
  void release(const hal::Frame&) override {}
  hal::CameraStats stats() const override { return {}; }
  const char* lastError() const override { return "scripted"; }
  int calls() const { return calls_.load(); }

 private:
  int skipped_;
  std::atomic<int> calls_{0};
};

// Statuses outnumbering the queue while the consumer is away: every one arrives, in
// order, the kEndOfStream at the end included (it used to be dropped with the overflow,
// and the consumer then waited for frames that never came).
TEST(ThreadedCamera, StatusesAreNeverDroppedWhenTheQueueIsFull) {
  constexpr int kSkipped = 3 * static_cast<int>(ThreadedCamera::kQueueCapacity);
  auto owned_inner = std::make_unique<ScriptedStatusCamera>(kSkipped);
  ScriptedStatusCamera& inner = *owned_inner;
  ThreadedCamera cam(std::move(owned_inner));
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  ASSERT_TRUE(
      waitFor([&] { return inner.calls() > static_cast<int>(ThreadedCamera::kQueueCapacity); }));
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // a slow consumer
  EXPECT_LE(inner.calls(), static_cast<int>(ThreadedCamera::kQueueCapacity) + 1)
      << "the capture thread waits for room instead of taking more statuses";
  for (int i = 0; i < kSkipped; ++i) {
    hal::Frame f;
    ASSERT_EQ(cam.acquire(f, 2000), hal::Status::kSkipped) << i;
  }
  hal::Frame f;
  EXPECT_EQ(cam.acquire(f, 2000), hal::Status::kEndOfStream);
  EXPECT_EQ(cam.acquire(f, 20), hal::Status::kTimeout) << "nothing after the end";
  cam.stop();
}

// The race behind the once-flaky unplug test below, made deterministic. The capture
// thread takes buffers as fast as the driver fills them; when the consumer is slow (a
// loaded machine) every buffer is out of the driver at once (queued in the threaded
// camera or held by the consumer). If the device is unplugged then, each buffer that
// comes back fails VIDIOC_QBUF with ENODEV, so none ever returns to the driver, and
// V4l2Camera used to answer kWouldBlock ("the loop holds every buffer") forever without
// touching the dead fd: the loss was never seen.
TEST(V4l2Camera, BuffersReturnedAfterAnUnplugReportTheLossWhenTheDriverHeldNone) {
  mock::SimV4l2Driver driver;
  V4l2CameraOptions o;
  o.width = 640;
  o.height = 480;
  o.format = V4l2PixelFormat::kGrey;
  o.log = nullptr;
  o.buffer_count = 3;
  o.backoff_initial_ms = 2;
  o.backoff_max_ms = 10;
  V4l2Camera cam(driver, o);
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  hal::Frame f[3];
  for (auto& x : f) ASSERT_EQ(cam.acquire(x, 50), hal::Status::kOk);
  driver.unplug("/dev/video0");
  for (auto& x : f) cam.release(x);  // every QBUF fails: the device is gone
  hal::Frame g;
  EXPECT_EQ(cam.acquire(g, 10), hal::Status::kDeviceLost) << cam.lastError();
  EXPECT_NE(std::string(cam.lastError()).find("lost"), std::string::npos) << cam.lastError();
  EXPECT_EQ(driver.liveMappings(), 0) << "the returned buffers were unmapped";
  driver.replug("/dev/video0");
  hal::Status s = hal::Status::kDeviceLost;
  for (int i = 0; i < 100 && s != hal::Status::kOk; ++i) s = cam.acquire(g, 10);
  ASSERT_EQ(s, hal::Status::kOk) << cam.lastError();
  EXPECT_GT(g.sequence, f[2].sequence);
  cam.release(g);
  cam.stop();
  EXPECT_EQ(driver.openFiles(), 0);
  EXPECT_EQ(driver.badMunmaps(), 0);
}

// The same through the capture thread: the consumer takes nothing until the capture
// thread holds every buffer (the driver produced exactly buffer_count frames), then the
// device goes away. kDeviceLost must reach the consumer.
TEST(ThreadedCamera, AnUnplugWhileTheQueueHoldsEveryBufferReachesTheConsumer) {
  mock::SimV4l2Driver driver;
  V4l2CameraOptions o;
  o.width = 640;
  o.height = 480;
  o.format = V4l2PixelFormat::kGrey;
  o.log = nullptr;
  o.buffer_count = 4;
  o.backoff_initial_ms = 2;
  o.backoff_max_ms = 10;
  ThreadedCameraOptions to;
  to.inner_timeout_ms = 20;
  ThreadedCamera cam(std::make_unique<V4l2Camera>(driver, o), to);
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  ASSERT_TRUE(waitFor([&] { return driver.framesProduced() == 4u; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(30));  // nothing more can come
  ASSERT_EQ(driver.framesProduced(), 4u) << "the capture thread holds all four buffers";
  driver.unplug("/dev/video0");
  bool saw_lost = false;
  int frames = 0;
  for (int i = 0; i < 100 && !saw_lost; ++i) {
    hal::Frame f;
    const hal::Status s = cam.acquire(f, 50);
    if (s == hal::Status::kOk) {
      ++frames;
      cam.release(f);
    }
    saw_lost = s == hal::Status::kDeviceLost;
  }
  EXPECT_TRUE(saw_lost) << "last status: " << cam.lastError();
  EXPECT_GE(frames, 1) << "the newest queued frame comes first";
  EXPECT_EQ(static_cast<std::uint64_t>(frames) + cam.newestWinsDrops(), 4u)
      << "the four frames from before the unplug, then the loss";
  cam.stop();
  EXPECT_EQ(driver.liveMappings(), 0);
  EXPECT_EQ(driver.openFiles(), 0);
  EXPECT_EQ(driver.badMunmaps(), 0);
}

TEST(ThreadedCamera, V4l2CaptureOnItsOwnThreadSurvivesAnUnplug) {
  mock::SimV4l2Driver driver;
  V4l2CameraOptions o;
  o.width = 640;
  o.height = 480;
  o.format = V4l2PixelFormat::kGrey;
  o.log = nullptr;
  o.backoff_initial_ms = 2;
  o.backoff_max_ms = 10;
  ThreadedCameraOptions to;
  to.inner_timeout_ms = 20;
  ThreadedCamera cam(std::make_unique<V4l2Camera>(driver, o), to);
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  std::uint64_t last = 0;
  int frames = 0;
  for (; frames < 30; ++frames) {
    hal::Frame f;
    // 5 s: a stuck pipeline never delivers, while an ASan build on two busy cores once
    // took over 1 s (1 in 200 runs with two CPU hogs beside it).
    ASSERT_EQ(cam.acquire(f, 5000), hal::Status::kOk)
        << cam.lastError() << " (frame " << frames << " of 30, newest-wins drops "
        << cam.newestWinsDrops() << ")";
    EXPECT_EQ(f.pixels[5], mock::simPatternValue(5, 0, f.sequence));
    if (frames > 0) {
      EXPECT_GT(f.sequence, last);
    }
    last = f.sequence;
    cam.release(f);
  }
  driver.unplug("/dev/video0");
  bool saw_lost = false;
  for (int i = 0; i < 200 && !saw_lost; ++i) {
    hal::Frame f;
    const hal::Status s = cam.acquire(f, 50);
    if (s == hal::Status::kOk) cam.release(f);
    saw_lost = s == hal::Status::kDeviceLost;
  }
  ASSERT_TRUE(saw_lost);
  EXPECT_NE(std::string(cam.lastError()).find("lost"), std::string::npos) << cam.lastError();
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // ~6 frame periods away
  driver.replug("/dev/video0");
  hal::Status s = hal::Status::kDeviceLost;
  hal::Frame f;
  for (int i = 0; i < 200 && s != hal::Status::kOk; ++i) s = cam.acquire(f, 50);
  ASSERT_EQ(s, hal::Status::kOk) << cam.lastError();
  EXPECT_GT(f.sequence, last + 1) << "the outage shows as a sequence gap";
  cam.release(f);
  cam.stop();
  EXPECT_EQ(driver.liveMappings(), 0);
  EXPECT_EQ(driver.openFiles(), 0);
  EXPECT_EQ(driver.badMunmaps(), 0);
}

TEST(ThreadedCamera, CaptureThreadRealtimeRequestIsReported) {
  ThreadedCameraOptions to;
  to.capture_thread.cpu = 0;
  std::vector<std::string> reports;
  to.on_capture_thread_report = [&](const std::string& r) { reports.push_back(r); };
  ThreadedCamera cam(std::make_unique<FakeCamera>(1, -1), to);
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  EXPECT_NE(cam.captureThreadReport().find("pinned to CPU 0"), std::string::npos)
      << cam.captureThreadReport();
  ASSERT_EQ(reports.size(), 1u) << "start() hands the report over once";
  EXPECT_EQ(reports[0], cam.captureThreadReport());
}

TEST(ThreadedCamera, NothingAskedNothingReported) {
  ThreadedCameraOptions to;
  int reports = 0;
  to.on_capture_thread_report = [&](const std::string&) { ++reports; };
  ThreadedCamera cam(std::make_unique<FakeCamera>(1, -1), to);
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  EXPECT_EQ(reports, 0);
  EXPECT_TRUE(cam.captureThreadReport().empty());
}

// A camera that says when it is destroyed.
class DestructionWitness final : public hal::Camera {
 public:
  DestructionWitness(bool& destroyed, bool& stopped) : destroyed_(destroyed), stopped_(stopped) {}
  ~DestructionWitness() override { destroyed_ = true; }
  hal::Status start() override { return hal::Status::kOk; }
  void stop() override { stopped_ = true; }
  hal::Status acquire(hal::Frame&, int timeout_ms) override {
    std::this_thread::sleep_for(std::chrono::milliseconds(timeout_ms < 2 ? timeout_ms : 2));
    return hal::Status::kTimeout;
  }
  void release(const hal::Frame&) override {}
  hal::CameraStats stats() const override { return {}; }
  const char* lastError() const override { return ""; }

 private:
  bool& destroyed_;
  bool& stopped_;
};

TEST(ThreadedCamera, OwnsItsInnerCameraAndStopsItBeforeDestroyingIt) {
  bool destroyed = false, stopped = false;
  {
    auto inner = std::make_unique<DestructionWitness>(destroyed, stopped);
    hal::Camera* raw = inner.get();
    ThreadedCamera cam(std::move(inner));
    EXPECT_EQ(&cam.inner(), raw);
    ASSERT_EQ(cam.start(), hal::Status::kOk);
    EXPECT_FALSE(destroyed);
  }
  EXPECT_TRUE(stopped) << "the destructor stops capture first";
  EXPECT_TRUE(destroyed) << "and then destroys the inner camera";
}

}  // namespace
}  // namespace tagtruth::platform
