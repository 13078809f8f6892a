// A frame's time is the middle of its exposure, on the loop's clock (DESIGN.md "Time is
// part of the measurement"). Drivers stamp frames at other instants; this turns their
// stamp into that one, for every camera (V4L2, libcamera).
//
// "The frame's time" is the mid-exposure of the middle row: with a rolling shutter
// (readout_ns > 0) row y is exposed readout_ns * (y / h - 0.5) after it (the convention of
// [camera] readout_s and of the rolling-shutter correction, core/rolling_shutter.hpp).
//   - start of exposure of the first row (V4L2_BUF_FLAG_TSTAMP_SRC_SOE; libcamera's
//     SensorTimestamp, "the time when the first row of the image sensor active array is
//     exposed", libcamera control_ids.yaml): + exposure / 2 + readout / 2;
//   - end of frame, the last row read out (V4L2_BUF_FLAG_TSTAMP_SRC_EOF, the kernel's
//     default, and the dequeue time when the driver's clock is unknown):
//     - exposure / 2 - readout / 2.
// An unknown exposure (0) leaves the stamp where the driver put it, apart from the readout.
#pragma once

#include <cstdint>

namespace tagtruth::platform {

enum class TimestampSource {
  kStartOfExposure,  // the first row starts exposing
  kEndOfFrame,       // the last row has been read out
};

[[nodiscard]] constexpr std::int64_t midExposureNs(std::int64_t stamp_ns, TimestampSource source,
                                                   std::int64_t exposure_ns,
                                                   std::int64_t readout_ns) {
  const std::int64_t half = exposure_ns / 2 + readout_ns / 2;
  return source == TimestampSource::kStartOfExposure ? stamp_ns + half : stamp_ns - half;
}

}  // namespace tagtruth::platform
