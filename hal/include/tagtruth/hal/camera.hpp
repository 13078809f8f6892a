// Camera interface: a camera lends frames and takes them back (ArduPilot's
// VideoIn::get_frame/put_frame, libcamera's request recycling). No pixel copies.
#pragma once

#include <cstddef>
#include <cstdint>

#include "tagtruth/hal/status.hpp"

namespace tagtruth::hal {

enum class PixelFormat { kGrey8 };  // the loop consumes 8-bit luma only

// A lent frame. The pixel memory belongs to the camera until release().
struct Frame {
  const std::uint8_t* pixels = nullptr;
  int width = 0;
  int height = 0;
  int stride = 0;  // bytes between rows
  PixelFormat format = PixelFormat::kGrey8;
  std::int64_t capture_time_ns = 0;  // CLOCK_MONOTONIC (simulated time for sim/replay)
  // Unix time (ns) of the same instant when the source carries it (replay: timestamps.csv's
  // utc_s); 0: the source does not say (live sources: the loop maps its clock to UTC).
  std::int64_t utc_ns = 0;
  std::uint64_t sequence = 0;  // increments per delivered frame; gaps = drops
  int buffer_index = -1;       // the camera's own bookkeeping
  const char* name = nullptr;  // replay: image file name; else nullptr
};

struct CameraStats {
  std::uint64_t delivered = 0;
  std::uint64_t dropped = 0;  // frames the source lost or skipped (sequence gaps)
  std::uint64_t errors = 0;   // bad input items (unreadable file, corrupt image, ...)
};

class Camera {
 public:
  virtual ~Camera() = default;
  [[nodiscard]] virtual Status start() = 0;
  virtual void stop() = 0;
  // Waits up to timeout_ms for the next frame and lends it. kEndOfStream when a finite
  // source is exhausted; kSkipped when one item was bad (the camera logged and counted it).
  [[nodiscard]] virtual Status acquire(Frame& frame, int timeout_ms) = 0;
  // Gives a lent frame back. Every acquired frame must be released exactly once.
  virtual void release(const Frame& frame) = 0;
  [[nodiscard]] virtual CameraStats stats() const = 0;
  // Human-readable description of the last error (stable until the next call).
  [[nodiscard]] virtual const char* lastError() const { return ""; }
};

}  // namespace tagtruth::hal
