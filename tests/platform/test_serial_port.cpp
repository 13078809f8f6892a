// SerialPort on real ptys: raw bytes arrive unchanged, a reader that stops draining
// never blocks the writer and never gets a cut frame, a vanished device is reported
// and the port comes back when the device does.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <stdlib.h>
#include <termios.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "tagtruth/platform/linux/serial_port.hpp"

namespace tagtruth::platform {
namespace {

using Bytes = std::vector<std::uint8_t>;

// A pty pair: the test holds the master, the code under test opens the slave by path.
class Pty {
 public:
  Pty() {
    master_ = ::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
    if (master_ < 0 || ::grantpt(master_) != 0 || ::unlockpt(master_) != 0) return;
    char name[128] = {};
    if (::ptsname_r(master_, name, sizeof name) != 0) return;
    path_ = name;
    ::fcntl(master_, F_SETFL, ::fcntl(master_, F_GETFL) | O_NONBLOCK);
  }
  ~Pty() { closeMaster(); }
  void closeMaster() {
    if (master_ >= 0) ::close(master_);
    master_ = -1;
  }
  [[nodiscard]] const std::string& path() const { return path_; }

  // Everything readable within timeout_ms of quiet.
  Bytes drain(int timeout_ms = 200) {
    Bytes out;
    std::uint8_t buf[4096];
    for (;;) {
      pollfd p{master_, POLLIN, 0};
      if (::poll(&p, 1, timeout_ms) <= 0) break;
      const ssize_t n = ::read(master_, buf, sizeof buf);
      if (n <= 0) break;
      out.insert(out.end(), buf, buf + n);
    }
    return out;
  }

 private:
  int master_ = -1;
  std::string path_;
};

Bytes frame(std::uint8_t seed, std::size_t n) {
  Bytes b(n);
  for (std::size_t i = 0; i < n; ++i) b[i] = static_cast<std::uint8_t>(seed + i);
  return b;
}

TEST(SerialPort, CreateRejectsUnsupportedBaudAndEmptyPath) {
  std::string error;
  EXPECT_EQ(SerialPort::create("/dev/ttyS0", 12345, 1024, error), nullptr);
  EXPECT_NE(error.find("12345"), std::string::npos);
  EXPECT_EQ(SerialPort::create("", 115200, 1024, error), nullptr);
  speed_t s{};
  EXPECT_TRUE(baudToSpeed(115200, s));
  EXPECT_EQ(s, static_cast<speed_t>(B115200));
  EXPECT_TRUE(baudToSpeed(921600, s));
  EXPECT_FALSE(baudToSpeed(0, s));
}

TEST(SerialPort, RawModeDeliversEveryByteValueUnchanged) {
  Pty pty;
  ASSERT_FALSE(pty.path().empty());
  std::string error;
  auto port = SerialPort::create(pty.path(), 57600, 4096, error);
  ASSERT_NE(port, nullptr) << error;
  ASSERT_EQ(port->reopen(), hal::Status::kOk);
  // All 256 byte values, including \n, \r, XON/XOFF and ^C, which a cooked tty would alter.
  Bytes all(256);
  for (int i = 0; i < 256; ++i) all[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(i);
  ASSERT_EQ(port->write(all), hal::Status::kOk);
  EXPECT_EQ(pty.drain(), all);
  termios tio{};
  const int fd = ::open(pty.path().c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::tcgetattr(fd, &tio), 0);
  EXPECT_EQ(::cfgetospeed(&tio), static_cast<speed_t>(B57600));
  EXPECT_EQ(tio.c_lflag & ICANON, 0u);
  EXPECT_EQ(tio.c_oflag & OPOST, 0u);
  ::close(fd);
}

TEST(SerialPort, AReaderThatStopsDrainingNeverBlocksAndFramesStayWhole) {
  Pty pty;
  std::string error;
  auto port = SerialPort::create(pty.path(), 115200, 1000, error);
  ASSERT_NE(port, nullptr) << error;
  ASSERT_EQ(port->reopen(), hal::Status::kOk);
  // Nobody reads the master: the pty buffer fills, then our 1000-byte buffer.
  constexpr std::size_t kFrame = 300;
  int accepted = 0;
  int dropped = 0;
  for (int i = 0; i < 2000; ++i) {
    const hal::Status st = port->write(frame(static_cast<std::uint8_t>(i), kFrame));
    if (st == hal::Status::kOk) {
      ++accepted;
    } else {
      ASSERT_EQ(st, hal::Status::kWouldBlock);
      EXPECT_EQ(port->lastError(), hal::LinkError::kWouldBlock);
      ++dropped;
    }
  }
  // (A blocking write would hang here; ctest's timeout would report it.)
  EXPECT_GT(dropped, 0);
  EXPECT_GT(accepted, 0);
  EXPECT_LE(port->pendingBytes(), 1000u);
  // Drain: the bytes that arrive are whole frames, in order, none cut short.
  Bytes got = pty.drain();
  for (int k = 0; k < 20 && port->pendingBytes() > 0; ++k) {
    ASSERT_EQ(port->flush(), hal::Status::kOk);
    const Bytes more = pty.drain(50);
    got.insert(got.end(), more.begin(), more.end());
  }
  EXPECT_EQ(port->pendingBytes(), 0u);
  ASSERT_EQ(got.size(), static_cast<std::size_t>(accepted) * kFrame);
  for (std::size_t f = 0; f + kFrame <= got.size(); f += kFrame) {
    const std::uint8_t seed = got[f];
    ASSERT_EQ(
        Bytes(got.begin() + static_cast<long>(f), got.begin() + static_cast<long>(f + kFrame)),
        frame(seed, kFrame))
        << "frame at byte " << f;
  }
  // After draining, writes are accepted again.
  EXPECT_EQ(port->write(frame(1, kFrame)), hal::Status::kOk);
}

TEST(SerialPort, DeviceGoneIsReportedAndTheDeviceComesBackThroughReopen) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("tagtruth_serial_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::filesystem::path link = dir / "ttyLAB0";  // like /dev/serial/by-id/...
  auto pty = std::make_unique<Pty>();
  std::filesystem::create_symlink(pty->path(), link);
  std::string error;
  auto port = SerialPort::create(link.string(), 115200, 4096, error);
  ASSERT_NE(port, nullptr) << error;
  ASSERT_EQ(port->reopen(), hal::Status::kOk);
  ASSERT_EQ(port->write(frame(1, 10)), hal::Status::kOk);
  EXPECT_EQ(pty->drain(), frame(1, 10));

  pty->closeMaster();  // the adapter is unplugged
  const hal::Status st = port->write(frame(2, 10));
  EXPECT_EQ(st, hal::Status::kDeviceLost);
  EXPECT_EQ(port->lastError(), hal::LinkError::kIo);  // EIO from a hung-up tty
  pty.reset();
  // While it is gone, reopening fails without blocking.
  const hal::Status again = port->reopen();
  EXPECT_NE(again, hal::Status::kOk);
  EXPECT_FALSE(port->isOpen());

  // Plugged in again (a new pty behind the same name): reopen works, bytes flow.
  Pty fresh;
  std::filesystem::remove(link);
  std::filesystem::create_symlink(fresh.path(), link);
  ASSERT_EQ(port->reopen(), hal::Status::kOk);
  ASSERT_EQ(port->write(frame(3, 10)), hal::Status::kOk);
  EXPECT_EQ(fresh.drain(), frame(3, 10));
  std::filesystem::remove_all(dir);
}

TEST(SerialPort, APlainFileIsNotASerialDevice) {
  const std::filesystem::path f =
      std::filesystem::temp_directory_path() / ("tagtruth_notatty_" + std::to_string(::getpid()));
  {
    std::FILE* fp = std::fopen(f.c_str(), "w");
    ASSERT_NE(fp, nullptr);
    std::fclose(fp);
  }
  std::string error;
  auto port = SerialPort::create(f.string(), 115200, 64, error);
  ASSERT_NE(port, nullptr);
  EXPECT_NE(port->reopen(), hal::Status::kOk);
  EXPECT_EQ(port->lastErrno(), ENOTTY);
  std::filesystem::remove(f);
}

}  // namespace
}  // namespace tagtruth::platform
