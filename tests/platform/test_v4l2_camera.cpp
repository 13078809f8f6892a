// V4l2Camera against the simulated V4L2 driver: negotiation, lending, controls, and
// every injected fault (EAGAIN, poll timeouts, stalls, sequence gaps, corrupt MJPEG,
// driver-flagged buffers, unplug/replug).
#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <string>

#include "tagtruth/platform/linux/v4l2_camera.hpp"
#include "tagtruth/platform/mock/sim_v4l2_driver.hpp"

namespace tagtruth::platform {
namespace {

using mock::simPatternValue;
using mock::SimV4l2DeviceConfig;
using mock::SimV4l2Driver;

// Reads back everything written to a temporary log stream.
class LogCapture {
 public:
  LogCapture() : file_(std::tmpfile()) {}
  ~LogCapture() { std::fclose(file_); }
  std::FILE* file() { return file_; }
  std::string text() {
    std::fflush(file_);
    std::rewind(file_);
    std::string out;
    char buf[512];
    while (std::fgets(buf, sizeof(buf), file_) != nullptr) out += buf;
    return out;
  }

 private:
  std::FILE* file_;
};

V4l2CameraOptions options640(V4l2PixelFormat format, std::FILE* log = nullptr) {
  V4l2CameraOptions o;
  o.device = "/dev/video0";
  o.width = 640;
  o.height = 480;
  o.fps = 30;
  o.format = format;
  o.log = log;
  o.backoff_initial_ms = 2;
  o.backoff_max_ms = 8;
  return o;
}

std::int64_t nowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

// Counts pixels that differ from the default pattern by more than `tolerance`.
int patternMismatches(const hal::Frame& f, int tolerance) {
  int bad = 0;
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x) {
      const int got = f.pixels[y * f.stride + x];
      const int want = simPatternValue(x, y, f.sequence);
      if (std::abs(got - want) > tolerance) ++bad;
    }
  return bad;
}

TEST(V4l2Camera, GreyFramesAreLentFromTheMappedBufferWithItsStride) {
  SimV4l2DeviceConfig cfg;
  cfg.grey_padding = 64;  // bytesperline 704: a copy into a packed frame would lose it
  SimV4l2Driver driver({cfg});
  V4l2Camera cam(driver, options640(V4l2PixelFormat::kAuto));
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  EXPECT_EQ(cam.fourcc(), V4L2_PIX_FMT_GREY) << "auto prefers GREY: no conversion at all";
  hal::Frame a;
  hal::Frame b;
  ASSERT_EQ(cam.acquire(a, 100), hal::Status::kOk);
  ASSERT_EQ(cam.acquire(b, 100), hal::Status::kOk);
  EXPECT_TRUE(cam.driverTimestampsMonotonic());
  EXPECT_EQ(a.stride, 704);
  EXPECT_EQ(a.width, 640);
  EXPECT_EQ(a.height, 480);
  EXPECT_NE(a.pixels, b.pixels) << "two lent frames are two driver buffers";
  EXPECT_EQ(a.sequence, 0u);
  EXPECT_EQ(b.sequence, 1u);
  EXPECT_EQ(patternMismatches(a, 0), 0);
  EXPECT_EQ(patternMismatches(b, 0), 0);
  // Driver timestamps: one frame period apart, CLOCK_MONOTONIC, in the recent past.
  EXPECT_NEAR(static_cast<double>(b.capture_time_ns - a.capture_time_ns), 33333333.0, 1000.0);
  EXPECT_NEAR(static_cast<double>(a.capture_time_ns), static_cast<double>(nowNs()), 1e9);
  cam.release(a);
  cam.release(b);
  // The buffers go back to the driver: many more frames than buffers flow.
  for (int i = 0; i < 20; ++i) {
    hal::Frame f;
    ASSERT_EQ(cam.acquire(f, 100), hal::Status::kOk);
    EXPECT_EQ(f.sequence, static_cast<std::uint64_t>(i + 2));
    cam.release(f);
  }
  EXPECT_EQ(cam.stats().delivered, 22u);
  EXPECT_EQ(cam.stats().dropped, 0u);
  cam.stop();
  EXPECT_EQ(driver.liveMappings(), 0);
  EXPECT_EQ(driver.openFiles(), 0);
  EXPECT_EQ(driver.badMunmaps(), 0);
}

TEST(V4l2Camera, WhenTheLoopHoldsEveryBufferAcquireWouldBlock) {
  SimV4l2Driver driver;
  V4l2CameraOptions o = options640(V4l2PixelFormat::kGrey);
  o.buffer_count = 3;
  V4l2Camera cam(driver, o);
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  hal::Frame f[3];
  for (auto& x : f) ASSERT_EQ(cam.acquire(x, 50), hal::Status::kOk);
  hal::Frame extra;
  EXPECT_EQ(cam.acquire(extra, 50), hal::Status::kWouldBlock);
  cam.release(f[1]);
  EXPECT_EQ(cam.acquire(extra, 50), hal::Status::kOk);
  EXPECT_EQ(extra.pixels, f[1].pixels) << "the released buffer is the one refilled";
}

TEST(V4l2Camera, YuyvLumaIsDeinterleavedIntoAPackedFrame) {
  SimV4l2Driver driver;
  V4l2Camera cam(driver, options640(V4l2PixelFormat::kYuyv));
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  EXPECT_EQ(cam.fourcc(), V4L2_PIX_FMT_YUYV);
  for (int i = 0; i < 5; ++i) {
    hal::Frame f;
    ASSERT_EQ(cam.acquire(f, 100), hal::Status::kOk);
    EXPECT_EQ(f.stride, 640);
    EXPECT_EQ(patternMismatches(f, 0), 0) << "frame " << i;
    cam.release(f);
  }
}

TEST(V4l2Camera, MjpegIsDecodedToGrey) {
  SimV4l2Driver driver;
  V4l2Camera cam(driver, options640(V4l2PixelFormat::kMjpeg));
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  EXPECT_EQ(cam.fourcc(), V4L2_PIX_FMT_MJPEG);
  hal::Frame f;
  ASSERT_EQ(cam.acquire(f, 100), hal::Status::kOk) << cam.lastError();
  // JPEG is lossy: nearly every pixel within a few grey levels of the rendered one.
  EXPECT_LT(patternMismatches(f, 8), 640 * 480 / 100);
  cam.release(f);
}

TEST(V4l2Camera, AutoFallsBackToYuyvAndThenMjpeg) {
  SimV4l2DeviceConfig yuyv_mjpeg;
  yuyv_mjpeg.formats.erase(yuyv_mjpeg.formats.begin());  // no GREY, like a C920
  SimV4l2DeviceConfig mjpeg_only;
  mjpeg_only.formats = {yuyv_mjpeg.formats[1]};
  {
    SimV4l2Driver driver({yuyv_mjpeg});
    V4l2Camera cam(driver, options640(V4l2PixelFormat::kAuto));
    ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
    EXPECT_EQ(cam.fourcc(), V4L2_PIX_FMT_YUYV);
  }
  {
    SimV4l2Driver driver({mjpeg_only});
    V4l2Camera cam(driver, options640(V4l2PixelFormat::kAuto));
    ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
    EXPECT_EQ(cam.fourcc(), V4L2_PIX_FMT_MJPEG);
    // Forcing a format the device lacks names what it has.
    V4l2Camera grey(driver, options640(V4l2PixelFormat::kGrey));
    cam.stop();
    EXPECT_EQ(grey.start(), hal::Status::kNotSupported);
    EXPECT_NE(std::string(grey.lastError()).find("MJPG"), std::string::npos) << grey.lastError();
  }
}

TEST(V4l2Camera, ASizeTheDriverDoesNotOfferIsAnErrorNamingBothSizes) {
  SimV4l2Driver driver;
  V4l2CameraOptions o = options640(V4l2PixelFormat::kGrey);
  o.width = 800;
  o.height = 600;
  V4l2Camera cam(driver, o);
  EXPECT_EQ(cam.start(), hal::Status::kInvalidArgument);
  const std::string err = cam.lastError();
  EXPECT_NE(err.find("800x600"), std::string::npos) << err;
  EXPECT_NE(err.find("640x480"), std::string::npos) << err;
  EXPECT_EQ(driver.openFiles(), 0) << "a failed start closes the device";
  EXPECT_EQ(driver.liveMappings(), 0);
}

TEST(V4l2Camera, FrameRateIsNegotiatedAndAMismatchReported) {
  SimV4l2Driver driver;
  LogCapture log;
  V4l2CameraOptions o = options640(V4l2PixelFormat::kYuyv, log.file());
  o.fps = 60;  // YUYV is offered at 30 and 15 only
  V4l2Camera cam(driver, o);
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  EXPECT_DOUBLE_EQ(cam.fps(), 30.0);
  EXPECT_NE(log.text().find("asked for 60 fps, the driver runs at 30 fps"), std::string::npos)
      << log.text();
  V4l2CameraOptions g = options640(V4l2PixelFormat::kGrey);
  g.fps = 60;
  cam.stop();
  V4l2Camera grey(driver, g);
  ASSERT_EQ(grey.start(), hal::Status::kOk) << grey.lastError();
  EXPECT_DOUBLE_EQ(grey.fps(), 60.0);
  hal::Frame a;
  hal::Frame b;
  ASSERT_EQ(grey.acquire(a, 50), hal::Status::kOk);
  ASSERT_EQ(grey.acquire(b, 50), hal::Status::kOk);
  EXPECT_NEAR(static_cast<double>(b.capture_time_ns - a.capture_time_ns), 16666667.0, 1000.0);
}

TEST(V4l2Camera, ControlsAreSetInOrderAndReadBack) {
  SimV4l2Driver driver;
  V4l2CameraOptions o = options640(V4l2PixelFormat::kGrey);
  o.focus_absolute = 30;
  o.exposure_100us = 100;
  o.gain = 12;
  V4l2Camera cam(driver, o);
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  // The simulated driver refuses manual focus/exposure while the auto mode is on
  // (uvcvideo does): these values prove the auto modes were switched off first.
  EXPECT_EQ(driver.controlValue("/dev/video0", V4L2_CID_FOCUS_AUTO), 0);
  EXPECT_EQ(driver.controlValue("/dev/video0", V4L2_CID_FOCUS_ABSOLUTE), 30);
  EXPECT_EQ(driver.controlValue("/dev/video0", V4L2_CID_EXPOSURE_AUTO), V4L2_EXPOSURE_MANUAL);
  EXPECT_EQ(driver.controlValue("/dev/video0", V4L2_CID_EXPOSURE_ABSOLUTE), 100);
  EXPECT_EQ(driver.controlValue("/dev/video0", V4L2_CID_GAIN), 12);
  ASSERT_EQ(cam.controlResults().size(), 5u);
  for (const V4l2ControlResult& r : cam.controlResults()) {
    EXPECT_TRUE(r.supported) << r.name;
    EXPECT_TRUE(r.ok) << r.name << " asked " << r.requested << " got " << r.actual;
  }
}

TEST(V4l2Camera, ControlReadBackMismatchesAreReported) {
  SimV4l2DeviceConfig cfg;
  for (auto& c : cfg.controls)
    if (c.id == V4L2_CID_GAIN) c.stuck_value = 0;  // firmware ignores the gain
  cfg.controls.erase(
      std::remove_if(cfg.controls.begin(), cfg.controls.end(),
                     [](const mock::SimV4l2Control& c) { return c.id == V4L2_CID_FOCUS_ABSOLUTE; }),
      cfg.controls.end());
  SimV4l2Driver driver({cfg});
  LogCapture log;
  V4l2CameraOptions o = options640(V4l2PixelFormat::kGrey, log.file());
  o.focus_absolute = 30;  // this device has no focus_absolute
  o.gain = 40;
  V4l2Camera cam(driver, o);
  ASSERT_EQ(cam.start(), hal::Status::kOk) << cam.lastError();
  const std::string text = log.text();
  EXPECT_NE(text.find("gain: asked for 40, the device reports 0"), std::string::npos) << text;
  EXPECT_NE(text.find("no control focus_absolute"), std::string::npos) << text;
  bool saw_gain = false;
  for (const V4l2ControlResult& r : cam.controlResults()) {
    if (r.id == V4L2_CID_GAIN) {
      saw_gain = true;
      EXPECT_TRUE(r.supported);
      EXPECT_FALSE(r.ok);
      EXPECT_EQ(r.actual, 0);
    }
    if (r.id == V4L2_CID_FOCUS_ABSOLUTE) {
      EXPECT_FALSE(r.supported);
    }
  }
  EXPECT_TRUE(saw_gain);
}

TEST(V4l2Camera, ControlValueOffTheStepGridIsReportedAsTheDriversValue) {
  SimV4l2Driver driver;
  LogCapture log;
  V4l2CameraOptions o = options640(V4l2PixelFormat::kGrey, log.file());
  o.focus_absolute = 37;  // step 5: the driver rounds to 35
  V4l2Camera cam(driver, o);
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  EXPECT_EQ(driver.controlValue("/dev/video0", V4L2_CID_FOCUS_ABSOLUTE), 35);
  EXPECT_NE(log.text().find("focus_absolute: asked for 37, the device reports 35"),
            std::string::npos)
      << log.text();
}

TEST(V4l2Camera, EagainIsRetriedWithinTheTimeout) {
  SimV4l2Driver driver;
  V4l2Camera cam(driver, options640(V4l2PixelFormat::kGrey));
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  driver.injectEagain(3);
  hal::Frame f;
  ASSERT_EQ(cam.acquire(f, 200), hal::Status::kOk);
  EXPECT_EQ(f.sequence, 0u);
  EXPECT_EQ(cam.stats().errors, 0u);
}

TEST(V4l2Camera, PollTimeoutReturnsTimeoutAndStreamingGoesOn) {
  SimV4l2Driver driver;
  V4l2Camera cam(driver, options640(V4l2PixelFormat::kGrey));
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  hal::Frame f;
  ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
  cam.release(f);
  driver.injectPollTimeouts(2);
  EXPECT_EQ(cam.acquire(f, 20), hal::Status::kTimeout);
  EXPECT_EQ(cam.acquire(f, 20), hal::Status::kTimeout);
  ASSERT_EQ(cam.acquire(f, 20), hal::Status::kOk);
  EXPECT_EQ(f.sequence, 1u) << "a timeout loses no frame";
  EXPECT_EQ(cam.reconnects(), 0);
  EXPECT_EQ(driver.streamOnCalls(), 1) << "short timeouts do not restart the stream";
}

TEST(V4l2Camera, AStallLongerThanStallMsReopensTheDevice) {
  SimV4l2Driver driver;
  LogCapture log;
  V4l2CameraOptions o = options640(V4l2PixelFormat::kGrey, log.file());
  o.stall_ms = 100;
  V4l2Camera cam(driver, o);
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  hal::Frame f;
  ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
  cam.release(f);
  driver.injectPollTimeouts(5);
  EXPECT_EQ(cam.acquire(f, 40), hal::Status::kTimeout);
  EXPECT_EQ(cam.acquire(f, 40), hal::Status::kTimeout);
  EXPECT_EQ(cam.acquire(f, 40), hal::Status::kDeviceLost) << "120 ms without a frame";
  EXPECT_NE(log.text().find("stalled"), std::string::npos) << log.text();
  hal::Status s = hal::Status::kDeviceLost;
  for (int i = 0; i < 50 && s != hal::Status::kOk; ++i) s = cam.acquire(f, 20);
  ASSERT_EQ(s, hal::Status::kOk) << cam.lastError();
  EXPECT_EQ(cam.reconnects(), 1);
  EXPECT_EQ(driver.streamOnCalls(), 2);
}

TEST(V4l2Camera, SequenceGapsAreCountedAsDrops) {
  SimV4l2Driver driver;
  V4l2Camera cam(driver, options640(V4l2PixelFormat::kGrey));
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  hal::Frame f;
  ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
  cam.release(f);
  driver.injectSequenceGap(5);
  ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
  EXPECT_EQ(f.sequence, 6u);
  EXPECT_EQ(cam.stats().dropped, 5u);
  EXPECT_EQ(patternMismatches(f, 0), 0) << "the frame itself is the driver's frame 6";
  cam.release(f);
}

TEST(V4l2Camera, CorruptMjpegIsSkippedAndCounted) {
  SimV4l2Driver driver;
  LogCapture log;
  V4l2Camera cam(driver, options640(V4l2PixelFormat::kMjpeg, log.file()));
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  driver.injectCorruptJpeg(2);
  hal::Frame f;
  EXPECT_EQ(cam.acquire(f, 50), hal::Status::kSkipped);
  EXPECT_NE(std::string(cam.lastError()).find("MJPEG does not decode"), std::string::npos)
      << cam.lastError();
  EXPECT_EQ(cam.acquire(f, 50), hal::Status::kSkipped);
  ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk) << cam.lastError();
  EXPECT_EQ(f.sequence, 2u);
  EXPECT_EQ(cam.stats().errors, 2u);
  EXPECT_EQ(cam.stats().dropped, 0u) << "a skipped frame is an error, not a drop";
  EXPECT_EQ(cam.stats().delivered, 1u);
  cam.release(f);
  // Skipped frames gave their buffers back: streaming continues for many frames.
  for (int i = 0; i < 12; ++i) {
    ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
    cam.release(f);
  }
}

TEST(V4l2Camera, DriverFlaggedBuffersAreSkipped) {
  SimV4l2Driver driver;
  V4l2Camera cam(driver, options640(V4l2PixelFormat::kGrey));
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  driver.injectBufferErrors(1);
  hal::Frame f;
  EXPECT_EQ(cam.acquire(f, 50), hal::Status::kSkipped);
  ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
  EXPECT_EQ(f.sequence, 1u);
  EXPECT_EQ(cam.stats().errors, 1u);
  EXPECT_EQ(cam.stats().dropped, 0u);
}

TEST(V4l2Camera, UnplugThenReplugResumesWithTheGapInTheSequence) {
  SimV4l2Driver driver;
  LogCapture log;
  V4l2CameraOptions o = options640(V4l2PixelFormat::kGrey, log.file());
  o.backoff_initial_ms = 5;
  o.backoff_max_ms = 20;
  V4l2Camera cam(driver, o);
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  hal::Frame held;
  ASSERT_EQ(cam.acquire(held, 50), hal::Status::kOk);
  hal::Frame f;
  ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
  cam.release(f);
  const std::uint64_t last_seq = f.sequence;
  const std::int64_t last_t = f.capture_time_ns;

  driver.unplug("/dev/video0");
  EXPECT_EQ(cam.acquire(f, 10), hal::Status::kDeviceLost);
  EXPECT_NE(std::string(cam.lastError()).find("No such device"), std::string::npos)
      << cam.lastError();
  // The frame the loop still holds stays readable after the unplug.
  EXPECT_EQ(patternMismatches(held, 0), 0);
  EXPECT_EQ(driver.openFiles(), 0) << "the dead fd is closed at once";

  // While it is away: kDeviceLost, each call waiting out its timeout, with reopen
  // attempts spaced by the growing backoff (5, 10, 20, 20 ... ms), not one per call.
  const auto t0 = std::chrono::steady_clock::now();
  int calls = 0;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(200)) {
    EXPECT_EQ(cam.acquire(f, 2), hal::Status::kDeviceLost);
    ++calls;
  }
  EXPECT_GE(cam.reopenAttempts(), 2);
  EXPECT_LT(cam.reopenAttempts(), calls / 2) << "backoff spaces the attempts";
  EXPECT_LE(cam.reopenAttempts(), 1 + 200 / 5);

  cam.release(held);  // an orphan: unmapped, not queued to the new device
  EXPECT_EQ(driver.liveMappings(), 0);

  driver.replug("/dev/video0");
  hal::Status s = hal::Status::kDeviceLost;
  for (int i = 0; i < 100 && s != hal::Status::kOk; ++i) s = cam.acquire(f, 10);
  ASSERT_EQ(s, hal::Status::kOk) << cam.lastError();
  EXPECT_EQ(cam.reconnects(), 1);
  // The outage shows as a jump in the sequence of about (outage / frame period) frames,
  // counted as drops.
  const double outage_frames = static_cast<double>(f.capture_time_ns - last_t) / 33333333.0;
  EXPECT_GT(f.sequence, last_seq + 1);
  EXPECT_NEAR(static_cast<double>(f.sequence - last_seq), outage_frames, 1.01);
  EXPECT_EQ(cam.stats().dropped, f.sequence - last_seq - 1);
  cam.release(f);
  EXPECT_NE(log.text().find("reopened after"), std::string::npos) << log.text();
  cam.stop();
  EXPECT_EQ(driver.liveMappings(), 0);
  EXPECT_EQ(driver.openFiles(), 0);
  EXPECT_EQ(driver.badMunmaps(), 0);
}

TEST(V4l2Camera, UnknownDriverTimestampsFallBackToTheDequeueTime) {
  SimV4l2DeviceConfig cfg;
  cfg.monotonic_timestamps = false;
  SimV4l2Driver driver({cfg});
  V4l2Camera cam(driver, options640(V4l2PixelFormat::kGrey));
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  const std::int64_t before = nowNs();
  hal::Frame f;
  ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
  EXPECT_FALSE(cam.driverTimestampsMonotonic());
  // The dequeue time, taken as an end-of-frame stamp: half the exposure earlier.
  const std::int64_t half_exposure = cam.exposureNs() / 2;
  EXPECT_EQ(cam.exposureNs(), 25'000'000);  // the device's default, 250 x 100 us
  EXPECT_GE(f.capture_time_ns, before - half_exposure);
  EXPECT_LE(f.capture_time_ns, nowNs() - half_exposure);
}

// The frame's time is the middle of its exposure (DESIGN.md "Time is part of the
// measurement"), whatever instant the driver stamps. The simulated driver's own clock is
// the true mid-exposure; its stamps are where a real driver puts them.
TEST(V4l2Camera, StartOfExposureStampsBecomeMidExposureTimes) {
  SimV4l2DeviceConfig cfg;
  cfg.start_of_exposure_stamps = true;
  SimV4l2Driver driver({cfg});
  V4l2CameraOptions o = options640(V4l2PixelFormat::kGrey);
  o.exposure_100us = 100;  // 10 ms
  V4l2Camera cam(driver, o);
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  EXPECT_EQ(cam.exposureNs(), 10'000'000);
  for (int i = 0; i < 3; ++i) {
    hal::Frame f;
    ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
    EXPECT_TRUE(cam.timestampsAtStartOfExposure());
    // timeval stamps carry microseconds.
    EXPECT_NEAR(static_cast<double>(f.capture_time_ns - driver.lastMidExposureNs()), 0.0, 1000.0);
    cam.release(f);
  }
}

TEST(V4l2Camera, EndOfFrameStampsWithARollingShutterBecomeTheMiddleRowsMidExposure) {
  SimV4l2DeviceConfig cfg;
  cfg.start_of_exposure_stamps = false;
  cfg.readout_ns = 20'000'000;
  SimV4l2Driver driver({cfg});
  V4l2CameraOptions o = options640(V4l2PixelFormat::kGrey);
  o.exposure_100us = 80;  // 8 ms
  o.readout_s = 0.020;
  V4l2Camera cam(driver, o);
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  for (int i = 0; i < 3; ++i) {
    hal::Frame f;
    ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
    EXPECT_FALSE(cam.timestampsAtStartOfExposure());
    EXPECT_NEAR(static_cast<double>(f.capture_time_ns - driver.lastMidExposureNs()), 0.0, 1000.0);
    cam.release(f);
  }
}

TEST(V4l2Camera, UnderAutoExposureTheExposureIsReadAgainAndTimesFollowIt) {
  SimV4l2Driver driver;  // auto exposure on, 25 ms
  V4l2Camera cam(driver, options640(V4l2PixelFormat::kGrey));
  ASSERT_EQ(cam.start(), hal::Status::kOk);
  EXPECT_EQ(cam.exposureNs(), 25'000'000);
  hal::Frame f;
  ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
  EXPECT_NEAR(static_cast<double>(f.capture_time_ns - driver.lastMidExposureNs()), 0.0, 1000.0);
  cam.release(f);
  // The camera's auto exposure shortens the exposure to 5 ms; within a second of frames
  // (30 at 30 fps) the times follow.
  driver.setControlValue("/dev/video0", V4L2_CID_EXPOSURE_ABSOLUTE, 50);
  for (int i = 0; i < 31; ++i) {
    ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
    cam.release(f);
  }
  EXPECT_EQ(cam.exposureNs(), 5'000'000);
  ASSERT_EQ(cam.acquire(f, 50), hal::Status::kOk);
  EXPECT_NEAR(static_cast<double>(f.capture_time_ns - driver.lastMidExposureNs()), 0.0, 1000.0);
  cam.release(f);
}

TEST(V4l2Camera, AMetadataNodeOrAMissingDeviceIsAClearError) {
  SimV4l2DeviceConfig meta;
  meta.path = "/dev/video1";
  meta.capture_node = false;
  SimV4l2Driver driver({meta});
  V4l2CameraOptions o = options640(V4l2PixelFormat::kAuto);
  o.device = "/dev/video1";
  V4l2Camera cam(driver, o);
  EXPECT_EQ(cam.start(), hal::Status::kIoError);
  EXPECT_NE(std::string(cam.lastError()).find("not a streaming video capture node"),
            std::string::npos)
      << cam.lastError();
  o.device = "/dev/video7";
  V4l2Camera missing(driver, o);
  EXPECT_EQ(missing.start(), hal::Status::kIoError);
  EXPECT_NE(std::string(missing.lastError()).find("cannot open /dev/video7"), std::string::npos)
      << missing.lastError();
  EXPECT_EQ(driver.openFiles(), 0);
}

TEST(V4l2Camera, RealKernelSeamOpensNothingOnAMachineWithoutCameras) {
  // The real seam against a path that is certainly not a V4L2 device.
  V4l2CameraOptions o = options640(V4l2PixelFormat::kAuto);
  o.device = "/dev/null";
  V4l2Camera cam(systemV4l2Io(), o);
  EXPECT_EQ(cam.start(), hal::Status::kIoError);
  EXPECT_NE(std::string(cam.lastError()).find("VIDIOC_QUERYCAP"), std::string::npos)
      << cam.lastError();
}

TEST(V4l2PixelFormatNames, ParseAcceptsTheUsualSpellings) {
  V4l2PixelFormat f{};
  EXPECT_TRUE(parseV4l2PixelFormat("mjpeg", f));
  EXPECT_EQ(f, V4l2PixelFormat::kMjpeg);
  EXPECT_TRUE(parseV4l2PixelFormat("YUYV", f));
  EXPECT_EQ(f, V4l2PixelFormat::kYuyv);
  EXPECT_TRUE(parseV4l2PixelFormat("grey", f));
  EXPECT_EQ(f, V4l2PixelFormat::kGrey);
  EXPECT_FALSE(parseV4l2PixelFormat("NV12", f));
}

}  // namespace
}  // namespace tagtruth::platform
