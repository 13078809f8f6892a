// hal::Camera for V4L2 devices (`v4l2:/dev/videoN`): USB webcams such as the paper's
// Logitech C920, and any other V4L2 capture node.
//
// Negotiation: the first of the preferred pixel formats the device offers (GREY, then
// YUYV, then MJPEG unless one is forced), the configured size exactly (the intrinsics
// belong to one size: a driver that picks another size is an error), the frame rate
// through VIDIOC_S_PARM (a driver that picks another rate is reported, not an error).
//
// Streaming: memory-mapped buffers (VIDIOC_REQBUFS/QUERYBUF/QBUF/DQBUF/STREAMON).
// - GREY frames are lent straight from the mmap buffer (no copy); release() requeues it.
// - YUYV frames: the luma bytes are de-interleaved into a pool buffer (the loop's frame is
//   8-bit grey with a byte stride; YUYV's luma has a 2-byte pitch), the V4L2 buffer is
//   requeued at once.
// - MJPEG frames are decoded to grey with libturbojpeg into a pool buffer (libjpeg
//   allocates internally per image: only this format allocates per frame). A frame that
//   does not decode is counted in stats().errors and acquire() returns kSkipped.
// Capture time is the middle of the exposure (of the middle row, with readout_s) on
// CLOCK_MONOTONIC (platform/frame_time.hpp): the driver's buffer timestamp when the driver
// says it is CLOCK_MONOTONIC (V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC), otherwise the dequeue
// time (taken as an end-of-frame stamp), moved by half the exposure (and half the
// readout) forward from a start-of-exposure stamp (V4L2_BUF_FLAG_TSTAMP_SRC_SOE, what
// uvcvideo reports) or back from an end-of-frame one (V4L2_BUF_FLAG_TSTAMP_SRC_EOF). The
// exposure is the exposure_time_absolute control, read back at start() and after every
// reopen; while the device's auto exposure is on it is read again once a second (a truth
// system should fix it with exposure_100us). A device without that control: exposure 0,
// said on the log.
// Sequence: the driver's sequence; gaps are counted as drops. Across a reopen the
// sequence goes on from the last one plus the frames the outage must have cost
// (outage / frame period), so the output shows the gap.
//
// Controls set at start() and read back (VIDIOC_S_CTRL, then VIDIOC_G_CTRL): continuous
// auto-focus off, then the fixed focus; auto-exposure to manual, then the exposure time;
// the gain. Mismatches are reported on the log and in controlResults().
//
// Faults: EAGAIN and EINTR are retried within the timeout; a poll timeout returns
// kTimeout; ENODEV (unplugged), a stream that stalls for stall_ms, or any other failing
// streaming ioctl returns kDeviceLost once, closes the device, and later acquire() calls
// try to reopen it with exponential backoff (backoff_initial_ms doubling up to
// backoff_max_ms), returning kDeviceLost until it is back. acquire() waits out its
// timeout while the device is away, so a loop calling it keeps its pace (predict-only).
//
// Memory: every buffer (mmap buffers, the pool, the decoder) is set up in start() or a
// reopen; acquire()/release() for GREY and YUYV allocate nothing.
// Threading: one thread at a time (wrap it in ThreadedCamera for a capture thread).
#pragma once

#include <array>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "tagtruth/hal/camera.hpp"
#include "tagtruth/platform/linux/v4l2_io.hpp"

namespace tagtruth::platform {

enum class V4l2PixelFormat { kAuto, kGrey, kYuyv, kMjpeg };

// "auto", "GREY", "YUYV", "MJPG" (also "MJPEG"), case-insensitive. False if unknown.
[[nodiscard]] bool parseV4l2PixelFormat(const std::string& text, V4l2PixelFormat& out);

struct V4l2CameraOptions {
  std::string device = "/dev/video0";
  int width = 1280;
  int height = 720;
  double fps = 30.0;
  V4l2PixelFormat format = V4l2PixelFormat::kAuto;
  int buffer_count = 4;  // mmap buffers requested (the driver may grant more)
  int pool_size = 3;     // decoded frames lent at once (YUYV, MJPEG)
  // Controls (negative: leave the device's setting alone).
  int focus_absolute = -1;  // sets focus_automatic_continuous = 0 first
  int exposure_100us = -1;  // exposure_time_absolute; sets auto_exposure = manual first
  int gain = -1;
  // Rolling-shutter readout time (first to last row), seconds: the stamp is moved to the
  // middle row's mid-exposure ([camera] readout_s). 0: a global shutter, or unknown.
  double readout_s = 0.0;
  bool autofocus_off = true;  // focus_automatic_continuous = 0 even without a focus value
  // Fault handling.
  int stall_ms = 2000;  // no frame for this long while streaming = device lost
  int backoff_initial_ms = 100;
  int backoff_max_ms = 5000;
  std::FILE* log = stderr;  // negotiation results, control mismatches, unplug/replug
};

struct V4l2ControlResult {
  const char* name = "";
  std::uint32_t id = 0;
  int requested = 0;
  int actual = 0;
  bool supported = false;  // the device has this control
  bool ok = false;         // set, and the read-back value equals the request
};

class V4l2Camera final : public hal::Camera {
 public:
  V4l2Camera(V4l2Io& io, V4l2CameraOptions options);
  ~V4l2Camera() override;
  V4l2Camera(const V4l2Camera&) = delete;
  V4l2Camera& operator=(const V4l2Camera&) = delete;

  // Opens, negotiates, sets controls, maps buffers, starts streaming. Errors
  // (kIoError: cannot open or not a capture device; kNotSupported: no usable format;
  // kInvalidArgument: the driver refuses the size) leave a message in lastError().
  [[nodiscard]] hal::Status start() override;
  void stop() override;
  [[nodiscard]] hal::Status acquire(hal::Frame& frame, int timeout_ms) override;
  void release(const hal::Frame& frame) override;
  [[nodiscard]] hal::CameraStats stats() const override { return stats_; }
  [[nodiscard]] const char* lastError() const override { return last_error_.data(); }

  // After start(): what was negotiated.
  [[nodiscard]] std::uint32_t fourcc() const { return fourcc_; }
  [[nodiscard]] double fps() const { return fps_; }
  [[nodiscard]] int bufferCount() const { return buffer_count_; }
  [[nodiscard]] bool driverTimestampsMonotonic() const { return monotonic_timestamps_; }
  // The exposure time used for the last frame's mid-exposure time (0: unknown), and
  // whether the driver stamped that frame at the start of exposure (else end of frame).
  [[nodiscard]] std::int64_t exposureNs() const { return exposure_ns_; }
  [[nodiscard]] bool timestampsAtStartOfExposure() const { return stamp_soe_; }
  [[nodiscard]] const std::vector<V4l2ControlResult>& controlResults() const { return controls_; }
  // Outages so far (device lost, then streaming again) and reopen attempts.
  [[nodiscard]] int reconnects() const { return reconnects_; }
  [[nodiscard]] int reopenAttempts() const { return reopen_attempts_; }
  [[nodiscard]] bool streaming() const { return fd_ >= 0 && streaming_; }

 private:
  static constexpr int kMaxBuffers = 16;
  static constexpr int kMaxPool = 8;
  static constexpr int kPoolIndexBase = 1000;  // Frame::buffer_index of pool frames

  struct Mapping {
    void* start = nullptr;
    std::size_t length = 0;
    bool lent = false;  // GREY: the loop holds it; YUYV/MJPEG: never
  };

  hal::Status openDevice();     // open..STREAMON; closes again on failure
  void closeDevice(bool lost);  // STREAMOFF, unmap (lent GREY buffers become orphans)
  hal::Status negotiate();
  void applyControls();
  // Reads the exposure time (exposure_time_absolute) and whether auto exposure is on.
  void readExposure();
  hal::Status mapBuffers();
  hal::Status loseDevice(const char* why, int err);
  hal::Status waitForReopen(int timeout_ms);
  hal::Status deliver(hal::Frame& frame, int index, std::uint32_t bytesused, std::uint32_t sequence,
                      std::int64_t timestamp_ns);
  bool requeue(int index);
  int freePoolSlot() const;
  void setError(const char* fmt, ...) __attribute__((format(printf, 2, 3)));
  void logLine(const char* fmt, ...) __attribute__((format(printf, 2, 3)));

  V4l2Io& io_;
  V4l2CameraOptions options_;
  int fd_ = -1;
  bool streaming_ = false;
  bool started_ = false;
  std::uint32_t fourcc_ = 0;
  int stride_ = 0;  // bytesperline of the V4L2 buffer
  double fps_ = 0.0;
  std::int64_t frame_period_ns_ = 0;
  bool monotonic_timestamps_ = false;
  bool timestamp_warned_ = false;
  std::int64_t exposure_ns_ = 0;
  bool auto_exposure_ = false;
  bool exposure_warned_ = false;
  bool stamp_soe_ = false;
  int frames_since_exposure_read_ = 0;
  int buffer_count_ = 0;
  int queued_ = 0;                // buffers owned by the driver
  int requeue_failed_errno_ = 0;  // a released buffer's QBUF failed (device gone?)
  std::array<Mapping, kMaxBuffers> maps_{};
  std::array<Mapping, kMaxBuffers> orphans_{};  // lent when the device vanished
  std::vector<std::uint8_t> pool_;              // pool_size frames of width*height, made in start()
  std::array<bool, kMaxPool> pool_lent_{};
  void* jpeg_ = nullptr;  // tjhandle
  std::vector<V4l2ControlResult> controls_;

  // Sequence bookkeeping.
  bool have_last_ = false;
  std::uint32_t last_driver_sequence_ = 0;
  std::uint64_t sequence_base_ = 0;  // added to the driver's sequence
  std::uint64_t last_sequence_ = 0;
  std::int64_t last_capture_ns_ = 0;
  bool rebase_pending_ = false;  // first frame after a reopen
  int stalled_ms_ = 0;

  // Reopen with backoff.
  bool lost_ = false;
  std::int64_t next_reopen_ns_ = 0;
  int backoff_ms_ = 0;
  int reconnects_ = 0;
  int reopen_attempts_ = 0;

  hal::CameraStats stats_{};
  std::array<char, 256> last_error_{};
};

}  // namespace tagtruth::platform
