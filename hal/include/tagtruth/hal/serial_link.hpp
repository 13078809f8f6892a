// Serial link (UART, USB serial, pty): a byte stream written without ever blocking.
//
// write() takes one whole frame and either accepts all of it or none of it, so a frame
// is never cut by a partial write: the implementation keeps a fixed transmit buffer
// (allocated when the link is created) and drains it whenever the device takes bytes.
// A reader resynchronises on the frame delimiter (COBS, README.md).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

#include "tagtruth/hal/datagram_link.hpp"
#include "tagtruth/hal/status.hpp"

namespace tagtruth::hal {

class SerialLink {
 public:
  virtual ~SerialLink() = default;

  // Queues the whole frame and writes as much as the device takes now. kOk: accepted.
  // kWouldBlock: the transmit buffer cannot hold the frame (device not draining), the
  // frame was dropped whole. kDeviceLost / kIoError: lastError() says why; reopen().
  [[nodiscard]] virtual Status write(std::span<const std::uint8_t> frame) = 0;

  // Writes queued bytes the device can take now; never blocks.
  [[nodiscard]] virtual Status flush() = 0;

  // Closes (if open) and opens the device again, without blocking. Queued bytes of
  // the old connection are discarded (a half-sent frame would be garbage anyway).
  [[nodiscard]] virtual Status reopen() = 0;

  // Takes the bytes that arrived from the device, without blocking. kOk with their number
  // in `received` (at least 1), kWouldBlock when none are waiting, kNotSupported for a
  // write-only link; kDeviceLost / kIoError as for write().
  [[nodiscard]] virtual Status read(std::span<std::uint8_t> buffer, std::size_t& received) {
    (void)buffer;
    received = 0;
    return Status::kNotSupported;
  }

  // Waits up to timeout_ms until read() has bytes to take. kOk then, kTimeout when none
  // came (a closed link, or a hung-up device that has no bytes, waits the whole time: the
  // owner's next write() finds the error), kNotSupported for a write-only link. The
  // one call that blocks, for a second thread that answers requests (the TIMESYNC
  // responder, outputs/output_set.cpp): it may run while the owner's thread uses the
  // link; a wait across the owner's reopen() may end early or run to its timeout.
  [[nodiscard]] virtual Status waitReadable(int timeout_ms) {
    (void)timeout_ms;
    return Status::kNotSupported;
  }

  [[nodiscard]] virtual bool isOpen() const = 0;
  [[nodiscard]] virtual std::size_t pendingBytes() const = 0;
  [[nodiscard]] virtual LinkError lastError() const = 0;
  [[nodiscard]] virtual int lastErrno() const = 0;
};

}  // namespace tagtruth::hal
