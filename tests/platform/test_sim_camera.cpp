// SimCamera as a hal::Camera: lent frames from a fixed pool, end of stream, deterministic
// pixels, truth per sequence, and realtime pacing where a slow consumer sees drops as
// sequence gaps.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>
#include <vector>

#include "tagtruth/platform/sim/sim_camera.hpp"

namespace {

using namespace tagtruth;
using namespace tagtruth::platform::sim;
using hal::Status;

// The default scene at a quarter of the resolution: same geometry, cheap to build.
TestbedScenario smallScenario() {
  TestbedScenario s = defaultScenario();
  s.intrinsics.width = 320;
  s.intrinsics.height = 180;
  s.intrinsics.fx /= 4.0;
  s.intrinsics.fy /= 4.0;
  s.intrinsics.cx = (s.intrinsics.cx + 0.5) / 4.0 - 0.5;
  s.intrinsics.cy = (s.intrinsics.cy + 0.5) / 4.0 - 0.5;
  return s;
}

std::vector<std::uint8_t> copyOf(const hal::Frame& f) {
  std::vector<std::uint8_t> v(static_cast<std::size_t>(f.width) * f.height);
  for (int y = 0; y < f.height; ++y)
    std::memcpy(v.data() + static_cast<std::size_t>(y) * f.width, f.pixels + y * f.stride,
                static_cast<std::size_t>(f.width));
  return v;
}

TEST(SimCamera, AcquireBeforeStartIsAnError) {
  SimCamera cam(smallScenario(), {});
  hal::Frame f;
  EXPECT_EQ(cam.acquire(f, 10), Status::kInvalidArgument);
  EXPECT_STRNE(cam.lastError(), "");
}

TEST(SimCamera, FramesCarrySequenceSimulatedTimeAndGeometry) {
  const TestbedScenario s = smallScenario();
  SimCamera cam(s, {});
  ASSERT_EQ(cam.start(), Status::kOk);
  for (std::uint64_t k = 0; k < 5; ++k) {
    hal::Frame f;
    ASSERT_EQ(cam.acquire(f, 100), Status::kOk);
    EXPECT_EQ(f.sequence, k);
    EXPECT_EQ(f.capture_time_ns,
              static_cast<std::int64_t>(std::llround(static_cast<double>(k) * 1e9 / 30.0)));
    EXPECT_EQ(f.width, 320);
    EXPECT_EQ(f.height, 180);
    EXPECT_GE(f.stride, f.width);
    EXPECT_EQ(f.format, hal::PixelFormat::kGrey8);
    EXPECT_NE(f.pixels, nullptr);
    // The truth of a frame is the motion profile at its capture time.
    const Truth t = cam.truthForSequence(f.sequence);
    const Truth m = s.motion.at(static_cast<double>(f.capture_time_ns) * 1e-9);
    EXPECT_NEAR(t.attitude.yaw, m.attitude.yaw, 1e-9);
    EXPECT_NEAR(t.t_s, static_cast<double>(k) / 30.0, 1e-12);
    cam.release(f);
  }
  EXPECT_EQ(cam.stats().delivered, 5u);
  EXPECT_EQ(cam.stats().dropped, 0u);
}

TEST(SimCamera, PoolExhaustionIsAStatusNotACrash) {
  SimCameraOptions opt;
  opt.pool_size = 2;
  SimCamera cam(smallScenario(), opt);
  ASSERT_EQ(cam.start(), Status::kOk);
  hal::Frame a, b, c;
  ASSERT_EQ(cam.acquire(a, 10), Status::kOk);
  ASSERT_EQ(cam.acquire(b, 10), Status::kOk);
  EXPECT_NE(a.pixels, b.pixels);
  EXPECT_NE(a.buffer_index, b.buffer_index);
  EXPECT_EQ(cam.acquire(c, 10), Status::kWouldBlock);
  EXPECT_NE(std::strstr(cam.lastError(), "lent"), nullptr) << cam.lastError();
  // Nothing was consumed: the next frame after a release continues the sequence.
  cam.release(a);
  ASSERT_EQ(cam.acquire(c, 10), Status::kOk);
  EXPECT_EQ(c.sequence, 2u);
  EXPECT_EQ(c.pixels, a.pixels);  // the freed buffer is reused
  // A second release of the same frame, or of a foreign one, is refused and counted.
  cam.release(b);
  cam.release(b);
  hal::Frame foreign = c;
  foreign.buffer_index = 7;
  cam.release(foreign);
  EXPECT_EQ(cam.stats().errors, 2u);
  cam.release(c);
  EXPECT_EQ(cam.stats().delivered, 3u);
}

TEST(SimCamera, EndOfStreamAfterMaxFrames) {
  SimCameraOptions opt;
  opt.max_frames = 4;
  SimCamera cam(smallScenario(), opt);
  ASSERT_EQ(cam.start(), Status::kOk);
  hal::Frame f;
  for (int k = 0; k < 4; ++k) {
    ASSERT_EQ(cam.acquire(f, 10), Status::kOk);
    cam.release(f);
  }
  EXPECT_EQ(cam.acquire(f, 10), Status::kEndOfStream);
  EXPECT_EQ(cam.acquire(f, 10), Status::kEndOfStream);
  EXPECT_EQ(cam.stats().delivered, 4u);
  // start() rewinds.
  ASSERT_EQ(cam.start(), Status::kOk);
  ASSERT_EQ(cam.acquire(f, 10), Status::kOk);
  EXPECT_EQ(f.sequence, 0u);
  cam.release(f);
}

TEST(SimCamera, SameSeedSameBytesOtherSeedOtherNoise) {
  const TestbedScenario s = smallScenario();
  SimCamera a(s, {}), b(s, {});
  ASSERT_EQ(a.start(), Status::kOk);
  ASSERT_EQ(b.start(), Status::kOk);
  std::vector<std::vector<std::uint8_t>> frames;
  for (int k = 0; k < 3; ++k) {
    hal::Frame fa, fb;
    ASSERT_EQ(a.acquire(fa, 10), Status::kOk);
    ASSERT_EQ(b.acquire(fb, 10), Status::kOk);
    EXPECT_EQ(copyOf(fa), copyOf(fb)) << "frame " << k;
    frames.push_back(copyOf(fa));
    a.release(fa);
    b.release(fb);
  }
  // Consecutive frames differ (motion, noise); rendering one sequence twice does not.
  EXPECT_NE(frames[0], frames[1]);
  std::vector<std::uint8_t> again(frames[1].size());
  a.renderFrame(1, again.data(), s.intrinsics.width);
  EXPECT_EQ(again, frames[1]);
  // A different seed changes the noise (and background) but not the scene.
  TestbedScenario other = s;
  other.imaging.seed = s.imaging.seed + 1;
  SimCamera c(other, {});
  std::vector<std::uint8_t> px(frames[1].size());
  c.renderFrame(1, px.data(), s.intrinsics.width);
  EXPECT_NE(px, frames[1]);
}

TEST(SimCamera, NoiseHasTheConfiguredSpread) {
  // Same frame rendered with and without noise: the difference is the noise.
  TestbedScenario s = smallScenario();
  s.imaging.lighting_amplitude = 0.0;
  s.imaging.noise_sigma_dn = 4.0;
  TestbedScenario quiet = s;
  quiet.imaging.noise_sigma_dn = 0.0;
  SimCamera noisy(s, {}), clean(quiet, {});
  std::vector<std::uint8_t> a(320 * 180), b(320 * 180);
  noisy.renderFrame(10, a.data(), 320);
  clean.renderFrame(10, b.data(), 320);
  double sum = 0.0, sum_sq = 0.0;
  int n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (b[i] < 20 || b[i] > 235) continue;  // away from clipping
    const double d = static_cast<double>(a[i]) - b[i];
    sum += d;
    sum_sq += d * d;
    ++n;
  }
  const double mean = sum / n, sigma = std::sqrt(sum_sq / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.1);
  EXPECT_NEAR(sigma, 4.0, 0.3);  // quantisation adds 1/12 DN^2
}

TEST(SimCamera, LightingChangesSlowly) {
  TestbedScenario s = smallScenario();
  s.imaging.noise_sigma_dn = 0.0;
  s.imaging.lighting_amplitude = 0.2;
  s.imaging.lighting_period_s = 8.0;
  s.motion = MotionProfile::stationary({});
  SimCamera cam(s, {});
  auto mean = [&](std::uint64_t seq) {
    std::vector<std::uint8_t> px(320 * 180);
    cam.renderFrame(seq, px.data(), 320);
    double m = 0.0;
    for (std::uint8_t v : px) m += v;
    return m / static_cast<double>(px.size());
  };
  const double m0 = mean(0), peak = mean(60), trough = mean(180);  // t = 0, 2 s, 6 s
  EXPECT_GT(peak, m0 * 1.15);
  EXPECT_LT(trough, m0 * 0.85);
  EXPECT_NEAR(mean(1), m0, 0.03 * m0);  // one frame later: nearly the same
}

TEST(SimCamera, PlateModeIsStaticAndTestbedModeMoves) {
  TestbedScenario s = smallScenario();
  s.imaging.noise_sigma_dn = 0.0;
  s.imaging.lighting_amplitude = 0.0;
  SimCamera cam(s, {});
  std::vector<std::uint8_t> a(320 * 180), b(320 * 180), c(320 * 180);
  cam.renderFrame(400, a.data(), 320);
  cam.renderFrame(401, b.data(), 320);
  EXPECT_NE(a, b);  // slewing
  core::TagLayout plate;
  core::TagPlacement t;
  t.id = 100;
  t.size_m = 0.2;
  t.R_BT = core::Vec3(1, -1, -1).asDiagonal();
  ASSERT_TRUE(plate.add(t));
  cam.showCalibrationPlate(2, plate);
  cam.renderFrame(400, a.data(), 320);
  cam.renderFrame(401, b.data(), 320);
  EXPECT_EQ(a, b);  // the plate sits still
  cam.showCalibrationPlate(3, plate);
  cam.renderFrame(400, c.data(), 320);
  EXPECT_NE(a, c);  // another slot, another view
  cam.showTestbed();
  cam.renderFrame(400, b.data(), 320);
  EXPECT_NE(a, b);
}

TEST(SimCamera, RealtimeSlowConsumerSeesDropsAsSequenceGaps) {
  TestbedScenario s = smallScenario();
  s.fps = 100.0;
  SimCameraOptions opt;
  opt.realtime = true;
  SimCamera cam(s, opt);
  ASSERT_EQ(cam.start(), Status::kOk);
  const auto t0 = std::chrono::steady_clock::now();
  const std::int64_t start_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(t0.time_since_epoch()).count();
  std::uint64_t gaps = 0, last = 0, first = 0;
  std::int64_t last_time = 0;
  constexpr int kFrames = 8;
  for (int k = 0; k < kFrames; ++k) {
    hal::Frame f;
    ASSERT_EQ(cam.acquire(f, 1000), Status::kOk);
    if (k > 0) {
      ASSERT_GT(f.sequence, last);
      ASSERT_GT(f.capture_time_ns, last_time);
      gaps += f.sequence - last - 1;
    } else {
      first = f.sequence;
    }
    // Monotonic clock domain, never in the future.
    const std::int64_t now = std::chrono::duration_cast<std::chrono::nanoseconds>(
                                 std::chrono::steady_clock::now().time_since_epoch())
                                 .count();
    EXPECT_LE(f.capture_time_ns, now);
    EXPECT_GE(f.capture_time_ns, start_ns - 20'000'000);
    last = f.sequence;
    last_time = f.capture_time_ns;
    cam.release(f);
    // 35 ms per frame at a 10 ms frame period: at least 3 slots pass, 2 are lost.
    std::this_thread::sleep_for(std::chrono::milliseconds(35));
  }
  const hal::CameraStats st = cam.stats();
  EXPECT_EQ(st.delivered, static_cast<std::uint64_t>(kFrames));
  // Every lost slot is counted: the gaps, and any slots that passed before the first
  // acquire.
  EXPECT_EQ(st.dropped, gaps + first);
  EXPECT_GE(gaps, static_cast<std::uint64_t>(2 * (kFrames - 1)));
}

TEST(SimCamera, RealtimeFastConsumerWaitsForEachSlot) {
  TestbedScenario s = smallScenario();
  s.fps = 100.0;
  SimCameraOptions opt;
  opt.realtime = true;
  opt.max_frames = 6;
  SimCamera cam(s, opt);
  ASSERT_EQ(cam.start(), Status::kOk);
  std::uint64_t last = 0;
  int got = 0;
  hal::Frame f;
  Status st;
  while ((st = cam.acquire(f, 1000)) == Status::kOk) {
    if (got > 0) {
      EXPECT_GT(f.sequence, last);
    }
    last = f.sequence;
    ++got;
    cam.release(f);
  }
  EXPECT_EQ(st, Status::kEndOfStream);
  // The sequence numbers cover 0..5; delivered + dropped accounts for every slot.
  const hal::CameraStats stats = cam.stats();
  EXPECT_EQ(stats.delivered + stats.dropped, 6u);
  EXPECT_GE(got, 1);
  // A consumer that never sleeps cannot be served faster than the slots come.
  EXPECT_LE(last, 5u);
}

}  // namespace
