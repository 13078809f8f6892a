#include "tagtruth/platform/linux/serial_port.hpp"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "tagtruth/platform/linux/udp_link.hpp"  // linkErrorFromErrno

namespace tagtruth::platform {

bool baudToSpeed(int baud, speed_t& speed) {
  struct Entry {
    int baud;
    speed_t speed;
  };
  static constexpr Entry kTable[] = {
      {1200, B1200},       {2400, B2400},       {4800, B4800},       {9600, B9600},
      {19200, B19200},     {38400, B38400},     {57600, B57600},     {115200, B115200},
      {230400, B230400},   {460800, B460800},   {500000, B500000},   {576000, B576000},
      {921600, B921600},   {1000000, B1000000}, {1152000, B1152000}, {1500000, B1500000},
      {2000000, B2000000}, {2500000, B2500000}, {3000000, B3000000}, {3500000, B3500000},
      {4000000, B4000000},
  };
  for (const Entry& e : kTable) {
    if (e.baud == baud) {
      speed = e.speed;
      return true;
    }
  }
  return false;
}

std::unique_ptr<SerialPort> SerialPort::create(std::string path, int baud, std::size_t tx_capacity,
                                               std::string& error) {
  std::unique_ptr<SerialPort> port(new SerialPort());
  if (path.empty()) {
    error = "no serial device path";
    return nullptr;
  }
  if (!baudToSpeed(baud, port->speed_)) {
    error =
        "baud " + std::to_string(baud) +
        " is not a supported rate (1200, 2400, ..., 115200, 230400, 460800, 921600, ... 4000000)";
    return nullptr;
  }
  if (tx_capacity == 0) {
    error = "serial transmit buffer of zero bytes";
    return nullptr;
  }
  port->path_ = std::move(path);
  port->tx_.resize(tx_capacity);
  return port;
}

SerialPort::~SerialPort() {
  close();
}

void SerialPort::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

hal::Status SerialPort::fail(int err) {
  last_errno_ = err;
  last_error_ = linkErrorFromErrno(err);
  if (last_error_ == hal::LinkError::kWouldBlock) return hal::Status::kWouldBlock;
  // On a tty, EIO means the other end hung up (pty master closed, adapter unplugged).
  if (last_error_ == hal::LinkError::kDeviceGone || last_error_ == hal::LinkError::kIo)
    return hal::Status::kDeviceLost;
  return hal::Status::kIoError;
}

hal::Status SerialPort::reopen() {
  close();
  begin_ = end_ = 0;
  const int fd = ::open(path_.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return fail(errno);
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) {
    const int err = errno;  // ENOTTY: a plain file or a FIFO is not a serial device
    ::close(fd);
    return fail(err);
  }
  ::cfmakeraw(&tio);
  tio.c_cflag |= CLOCAL | CREAD;
  tio.c_cflag &= ~static_cast<tcflag_t>(CRTSCTS | CSTOPB | PARENB);
  tio.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  if (::cfsetispeed(&tio, speed_) != 0 || ::cfsetospeed(&tio, speed_) != 0 ||
      ::tcsetattr(fd, TCSANOW, &tio) != 0) {
    const int err = errno;
    ::close(fd);
    return fail(err);
  }
  fd_ = fd;
  return hal::Status::kOk;
}

hal::Status SerialPort::flush() {
  if (fd_ < 0) return fail(EBADF);
  while (begin_ < end_) {
    const ssize_t n = ::write(fd_, tx_.data() + begin_, end_ - begin_);
    if (n < 0) {
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) return hal::Status::kOk;  // drains later
      return fail(errno);
    }
    begin_ += static_cast<std::size_t>(n);
  }
  begin_ = end_ = 0;
  return hal::Status::kOk;
}

hal::Status SerialPort::read(std::span<std::uint8_t> buffer, std::size_t& received) {
  received = 0;
  if (fd_ < 0) return fail(EBADF);
  for (;;) {
    const ssize_t n = ::read(fd_, buffer.data(), buffer.size());
    if (n > 0) {
      received = static_cast<std::size_t>(n);
      return hal::Status::kOk;
    }
    if (n == 0) return hal::Status::kWouldBlock;  // VMIN = 0: nothing waiting
    if (errno == EINTR) continue;
    if (errno == EAGAIN || errno == EWOULDBLOCK) return hal::Status::kWouldBlock;
    return fail(errno);  // EIO: the other end hung up
  }
}

hal::Status SerialPort::waitReadable(int timeout_ms) {
  pollfd p{fd_.load(), POLLIN, 0};
  if (::poll(&p, 1, timeout_ms) <= 0) return hal::Status::kTimeout;
  if ((p.revents & POLLIN) != 0) return hal::Status::kOk;
  // A hung-up tty polls as ready for ever (POLLHUP without bytes): wait out the timeout
  // rather than spin; the owner's next write() finds the error and reopens.
  ::poll(nullptr, 0, timeout_ms);
  return hal::Status::kTimeout;
}

hal::Status SerialPort::write(std::span<const std::uint8_t> frame) {
  if (fd_ < 0) return fail(EBADF);
  if (const hal::Status st = flush(); st != hal::Status::kOk) return st;
  if (pendingBytes() + frame.size() > tx_.size()) {
    // Not draining: drop the whole frame rather than queue part of it.
    last_error_ = hal::LinkError::kWouldBlock;
    last_errno_ = EAGAIN;
    return hal::Status::kWouldBlock;
  }
  std::size_t done = 0;
  if (begin_ == end_) {  // nothing queued: write straight through
    while (done < frame.size()) {
      const ssize_t n = ::write(fd_, frame.data() + done, frame.size() - done);
      if (n < 0) {
        if (errno == EINTR) continue;
        if (errno == EAGAIN || errno == EWOULDBLOCK) break;
        return fail(errno);
      }
      done += static_cast<std::size_t>(n);
    }
  }
  const std::size_t rest = frame.size() - done;
  if (rest > 0) {
    if (end_ + rest > tx_.size()) {  // compact: move the queued bytes to the front
      std::memmove(tx_.data(), tx_.data() + begin_, end_ - begin_);
      end_ -= begin_;
      begin_ = 0;
    }
    std::memcpy(tx_.data() + end_, frame.data() + done, rest);
    end_ += rest;
  }
  return hal::Status::kOk;
}

}  // namespace tagtruth::platform
