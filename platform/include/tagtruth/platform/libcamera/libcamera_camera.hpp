// hal::Camera for libcamera (`libcamera:N`, the N-th camera libcamera lists): Raspberry Pi
// camera modules. Built only when pkg-config finds libcamera (TAGTRUTH_HAVE_LIBCAMERA);
// this header does not include libcamera's, so callers compile without it.
//
// One YUV420 stream; its luma plane (the first plane of each dmabuf, mapped once at
// start) is lent to the loop with the stream's stride, no copy. libcamera completes
// requests on its own thread and allocates there; completed requests are handed to the
// caller's thread through a fixed-capacity SPSC queue and an eventfd. release() reuses
// the request (Request::ReuseBuffers) and queues it again.
//
// Capture time: the middle of the exposure (of the middle row, with readout_s), from the
// request's SensorTimestamp control (start of exposure of the first line, nanoseconds;
// libcamera takes it from the V4L2 buffer timestamp, CLOCK_MONOTONIC, on the pipelines we
// know) plus half the request's ExposureTime (platform/frame_time.hpp), else from the
// buffer's metadata timestamp taken as an end-of-frame stamp. Sequence gaps in the
// buffer metadata count as drops; a buffer that did not complete (FrameError) is an error
// and acquire() returns kSkipped.
//
// Written against Debian 12's libcamera 0.0.3; Raspberry Pi OS ships newer ones whose API
// changed in places (see README.md). Not run against a real camera here.
#pragma once

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "tagtruth/hal/camera.hpp"

namespace tagtruth::platform {

struct LibcameraCameraOptions {
  int index = 0;
  int width = 1280;
  int height = 720;
  double fps = 30.0;
  int buffer_count = 4;
  // Rolling-shutter readout time (first to last row), seconds ([camera] readout_s): the
  // frame's time is the middle row's mid-exposure. 0: a global shutter, or unknown.
  double readout_s = 0.0;
  std::FILE* log = stderr;
};

class LibcameraCamera final : public hal::Camera {
 public:
  explicit LibcameraCamera(LibcameraCameraOptions options);
  ~LibcameraCamera() override;
  LibcameraCamera(const LibcameraCamera&) = delete;
  LibcameraCamera& operator=(const LibcameraCamera&) = delete;

  [[nodiscard]] hal::Status start() override;
  void stop() override;
  [[nodiscard]] hal::Status acquire(hal::Frame& frame, int timeout_ms) override;
  void release(const hal::Frame& frame) override;
  [[nodiscard]] hal::CameraStats stats() const override;
  [[nodiscard]] const char* lastError() const override;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The ids of the cameras libcamera finds. False (with `error`) if its camera manager
// does not start.
[[nodiscard]] bool listLibcameraCameras(std::vector<std::string>& ids, std::string& error);

}  // namespace tagtruth::platform
