// Datagram link (UDP and the like): one call sends one whole datagram, never blocking.
//
// One interface per file, after ArduPilot's AP_HAL. Errors are reported as a Status for
// the caller's control flow plus a LinkError naming the cause, so the owner can count
// errors per kind and report each kind once instead of once per packet.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "tagtruth/hal/status.hpp"

namespace tagtruth::hal {

// Why the last call on a link failed. Counted per kind by the outputs.
enum class LinkError : std::uint8_t {
  kNone = 0,
  kRefused,      // ECONNREFUSED: ICMP port unreachable, nobody listening at the destination
  kUnreachable,  // ENETUNREACH / EHOSTUNREACH / ENETDOWN / EADDRNOTAVAIL: no route, network down
  kWouldBlock,   // EAGAIN / EWOULDBLOCK / ENOBUFS: buffer full, the item was dropped
  kDeviceGone,   // the device vanished (serial adapter unplugged, pty closed, ENXIO, ENODEV)
  kIo,           // EIO and other I/O errors
  kOther,        // anything else (the errno is kept in lastErrno())
  kUnresolved,   // the destination's host name does not resolve (yet): DNS down or no such name
};
inline constexpr int kLinkErrorKinds = 8;

[[nodiscard]] constexpr const char* linkErrorName(LinkError e) {
  switch (e) {
    case LinkError::kNone:
      return "none";
    case LinkError::kRefused:
      return "connection refused (nobody listening)";
    case LinkError::kUnreachable:
      return "network unreachable or down";
    case LinkError::kWouldBlock:
      return "buffer full (would block, dropped)";
    case LinkError::kDeviceGone:
      return "device gone";
    case LinkError::kIo:
      return "I/O error";
    case LinkError::kOther:
      return "other error";
    case LinkError::kUnresolved:
      return "host name does not resolve";
  }
  return "unknown";
}

class DatagramLink {
 public:
  virtual ~DatagramLink() = default;

  // Sends one datagram without blocking. kOk: handed to the network stack. kWouldBlock:
  // the socket buffer is full and the datagram was dropped. kIoError / kDeviceLost: the
  // datagram was lost and lastError() says why; the owner should reopen() with backoff.
  [[nodiscard]] virtual Status send(std::span<const std::uint8_t> datagram) = 0;

  // Closes (if open) and opens the link again; never blocks (a host name is resolved on a
  // thread of the link's own, never here). kOk or an error as for send(); kIoError with
  // lastError() kUnresolved while the destination's name has not resolved.
  [[nodiscard]] virtual Status reopen() = 0;

  // Takes one datagram that arrived from the destination, without blocking, into `buffer`
  // (a longer one is cut to its size). kOk with its size in `received`, kWouldBlock when
  // none is waiting, kNotSupported for a send-only link.
  [[nodiscard]] virtual Status receive(std::span<std::uint8_t> buffer, std::size_t& received) {
    (void)buffer;
    received = 0;
    return Status::kNotSupported;
  }

  // Waits up to timeout_ms until receive() has something to report: a datagram, or an
  // error the network sent back (ICMP port unreachable). kOk then, kTimeout when nothing
  // came (a closed link waits the whole time), kNotSupported for a send-only link. The
  // one call that blocks, for a second thread that answers requests (the TIMESYNC
  // responder, outputs/output_set.cpp): it may run while the owner's thread uses the
  // link; a wait across the owner's reopen() may end early or run to its timeout.
  [[nodiscard]] virtual Status waitReadable(int timeout_ms) {
    (void)timeout_ms;
    return Status::kNotSupported;
  }

  [[nodiscard]] virtual bool isOpen() const = 0;
  [[nodiscard]] virtual LinkError lastError() const = 0;
  [[nodiscard]] virtual int lastErrno() const = 0;
  // Words for the last error when an errno does not say it (a resolver's message);
  // empty otherwise.
  [[nodiscard]] virtual std::string_view lastErrorDetail() const { return {}; }
};

}  // namespace tagtruth::hal
