// hal::SerialLink on a Linux tty (UART, USB serial adapter, pty) through termios.
//
// Raw mode (cfmakeraw: no echo, no CR/LF translation, 8N1), no flow control, CLOCAL,
// non-blocking. Frames go into a fixed transmit buffer allocated in create() and are
// written as the device drains, so a slow or stalled reader never blocks the loop and
// never receives half a frame followed by the next one.
#pragma once

#include <termios.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tagtruth/hal/serial_link.hpp"

namespace tagtruth::platform {

// termios speed constant for a baud rate, or false if the rate is not supported.
[[nodiscard]] bool baudToSpeed(int baud, speed_t& speed);

class SerialPort final : public hal::SerialLink {
 public:
  // Validates the baud rate and allocates the transmit buffer; does not open the
  // device (the owner calls reopen(), and retries with backoff while it is absent).
  static std::unique_ptr<SerialPort> create(std::string path, int baud, std::size_t tx_capacity,
                                            std::string& error);
  ~SerialPort() override;
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;

  [[nodiscard]] hal::Status write(std::span<const std::uint8_t> frame) override;
  [[nodiscard]] hal::Status flush() override;
  [[nodiscard]] hal::Status reopen() override;
  [[nodiscard]] hal::Status read(std::span<std::uint8_t> buffer, std::size_t& received) override;
  [[nodiscard]] hal::Status waitReadable(int timeout_ms) override;
  [[nodiscard]] bool isOpen() const override { return fd_ >= 0; }
  [[nodiscard]] std::size_t pendingBytes() const override { return end_ - begin_; }
  [[nodiscard]] hal::LinkError lastError() const override { return last_error_; }
  [[nodiscard]] int lastErrno() const override { return last_errno_; }

  [[nodiscard]] const std::string& path() const { return path_; }
  [[nodiscard]] int fd() const { return fd_; }

 private:
  SerialPort() = default;
  void close();
  hal::Status fail(int err);

  std::string path_;
  speed_t speed_ = B115200;
  std::vector<std::uint8_t> tx_;  // fixed capacity; [begin_, end_) waits for the device
  std::size_t begin_ = 0;
  std::size_t end_ = 0;
  // Atomic: waitReadable() reads it on the responder thread while the owner reopens.
  std::atomic<int> fd_{-1};
  hal::LinkError last_error_ = hal::LinkError::kNone;
  int last_errno_ = 0;
};

}  // namespace tagtruth::platform
