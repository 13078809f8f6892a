// Status results for hot paths: no exceptions (libcamera's rules).
#pragma once

namespace tagtruth::hal {

enum class Status {
  kOk = 0,
  kTimeout,      // nothing arrived in time; try again
  kWouldBlock,   // non-blocking call had nothing to do
  kEndOfStream,  // a finite source (replay) has no more frames
  kSkipped,      // one input item was bad and skipped; the source goes on
  kDeviceLost,   // the device vanished (unplugged): reopen with backoff
  kInvalidArgument,
  kIoError,
  kNotSupported,
};

[[nodiscard]] constexpr const char* statusName(Status s) {
  switch (s) {
    case Status::kOk:
      return "ok";
    case Status::kTimeout:
      return "timeout";
    case Status::kWouldBlock:
      return "would block";
    case Status::kEndOfStream:
      return "end of stream";
    case Status::kSkipped:
      return "skipped";
    case Status::kDeviceLost:
      return "device lost";
    case Status::kInvalidArgument:
      return "invalid argument";
    case Status::kIoError:
      return "I/O error";
    case Status::kNotSupported:
      return "not supported";
  }
  return "unknown";
}

}  // namespace tagtruth::hal
