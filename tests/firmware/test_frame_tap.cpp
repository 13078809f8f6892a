// FrameTap: copies only when wanted, never tears a frame, counts what the read-outs show.
#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

#include "liveview/frame_tap.hpp"
#include "tagtruth/posix/monotonic_ns.hpp"

namespace tagtruth::firmware {
namespace {

struct Source {
  int w, h, stride;
  std::vector<std::uint8_t> pixels;
  hal::Frame frame;
  core::AttitudeSample sample;
  core::DetectionSet detections;
  Source(int width, int height, int pad = 0)
      : w(width),
        h(height),
        stride(width + pad),
        pixels(static_cast<std::size_t>(stride) * height, 0) {
    frame.pixels = pixels.data();
    frame.width = w;
    frame.height = h;
    frame.stride = stride;
  }
  // Every pixel and the sample carry the sequence number, so a torn copy shows.
  void set(std::uint64_t seq) {
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) pixels[y * stride + x] = static_cast<std::uint8_t>(seq);
    frame.sequence = seq;
    frame.capture_time_ns = static_cast<std::int64_t>(seq) * 1000;
    sample.sequence = seq;
    sample.attitude.roll = static_cast<double>(seq);
    detections.clear();
    core::TagDetection d;
    for (core::Vec2& c : d.corners_px) c.setZero();
    d.id = static_cast<int>(seq % 50);
    (void)detections.push(d);
  }
};

TEST(FrameTap, CopiesEveryFrameWithZeroIntervalAndKeepsTheNewest) {
  FrameTap tap(64, 48);
  tap.setInterval(0);
  Source s(64, 48, 5);
  EXPECT_EQ(tap.takeLatest(), nullptr);
  for (std::uint64_t k = 1; k <= 3; ++k) {
    s.set(k);
    tap.offer(s.frame, s.sample, s.detections);
  }
  const TapFrame* f = tap.takeLatest();
  ASSERT_NE(f, nullptr);
  EXPECT_EQ(f->sequence, 3u);
  EXPECT_TRUE(f->has_pixels);
  EXPECT_EQ(f->width, 64);
  EXPECT_EQ(f->pixels[47 * 64 + 63], 3);  // stride removed, last pixel right
  EXPECT_EQ(f->detections.count, 1u);
  EXPECT_EQ(f->detections.items[0].id, 3);
  EXPECT_EQ(tap.takeLatest(), nullptr);  // nothing new
  const TapCounters c = tap.counters();
  EXPECT_EQ(c.offered, 3u);
  EXPECT_EQ(c.copied, 3u);
  EXPECT_EQ(c.overwritten, 2u);  // frames 1 and 2 were never taken
}

TEST(FrameTap, IntervalLimitsCopiesAndARequestOverridesIt) {
  FrameTap tap(32, 32);
  tap.setInterval(3'600'000'000'000LL);  // an hour
  Source s(32, 32);
  for (std::uint64_t k = 1; k <= 50; ++k) {
    s.set(k);
    tap.offer(s.frame, s.sample, s.detections);
  }
  EXPECT_EQ(tap.counters().copied, 1u);  // only the first
  ASSERT_NE(tap.takeLatest(), nullptr);
  tap.requestFrame();
  s.set(51);
  tap.offer(s.frame, s.sample, s.detections);
  const TapFrame* f = tap.takeLatest();
  ASSERT_NE(f, nullptr);
  EXPECT_EQ(f->sequence, 51u);
  s.set(52);
  tap.offer(s.frame, s.sample, s.detections);  // the request was used up
  EXPECT_EQ(tap.takeLatest(), nullptr);
}

TEST(FrameTap, WithoutPixelsOnlyTheSampleIsCopied) {
  FrameTap tap(32, 32);
  tap.setInterval(0);
  tap.setWantPixels(false);
  Source s(32, 32);
  s.set(7);
  tap.offer(s.frame, s.sample, s.detections);
  const TapFrame* f = tap.takeLatest();
  ASSERT_NE(f, nullptr);
  EXPECT_FALSE(f->has_pixels);
  EXPECT_EQ(f->sample.sequence, 7u);
  // A frame larger than the buffers is published without pixels rather than overflowing.
  tap.setWantPixels(true);
  Source big(64, 64);
  big.set(8);
  tap.offer(big.frame, big.sample, big.detections);
  f = tap.takeLatest();
  ASSERT_NE(f, nullptr);
  EXPECT_FALSE(f->has_pixels);
}

TEST(FrameTap, CountsGapsOutliersAndLatency) {
  FrameTap tap(16, 16);
  Source s(16, 16);
  for (std::uint64_t k : {1, 2, 3, 7, 8, 10}) {
    s.set(k);
    s.sample.flags = k == 8 ? core::kFlagOutlierRejected : 0u;
    s.frame.capture_time_ns = posix::monotonicNs() - 5'000'000;  // captured 5 ms ago
    tap.offer(s.frame, s.sample, s.detections);
  }
  const TapCounters c = tap.counters();
  EXPECT_EQ(c.offered, 6u);
  EXPECT_EQ(c.gaps, 3u + 1u);  // 4,5,6 and 9
  EXPECT_EQ(c.outliers, 1u);
  EXPECT_GE(c.last_latency_ns, 5'000'000);
}

// A producer and a consumer at full speed: every frame taken is whole (all pixels and the
// sample from the same offer) and sequences only go forward.
TEST(FrameTap, ConcurrentUseNeverTearsAFrame) {
  FrameTap tap(128, 96);
  tap.setInterval(0);
  std::atomic<bool> done{false};
  std::thread producer([&] {
    Source s(128, 96, 3);
    for (std::uint64_t k = 1; k <= 20000; ++k) {
      s.set(k);
      tap.offer(s.frame, s.sample, s.detections);
    }
    done = true;
  });
  std::uint64_t last = 0, taken = 0, torn = 0;
  while (!done || taken == 0) {
    const TapFrame* f = tap.takeLatest();
    if (f == nullptr) continue;
    ++taken;
    EXPECT_GT(f->sequence, last);
    last = f->sequence;
    const std::uint8_t v = static_cast<std::uint8_t>(f->sequence);
    if (f->sample.sequence != f->sequence || f->pixels[0] != v || f->pixels[128 * 96 - 1] != v ||
        f->pixels[50 * 128 + 64] != v ||
        f->detections.items[0].id != static_cast<int>(f->sequence % 50))
      ++torn;
  }
  producer.join();
  EXPECT_GT(taken, 0u);
  EXPECT_EQ(torn, 0u);
  EXPECT_EQ(tap.counters().offered, 20000u);
}

}  // namespace
}  // namespace tagtruth::firmware
