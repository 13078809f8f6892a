// SystemdNotifier against a real unix datagram socket standing in for systemd's.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <string>

#include "app/systemd_notify.hpp"

namespace tagtruth::firmware {
namespace {

// A bound datagram socket: what systemd listens on.
class FakeSystemd {
 public:
  explicit FakeSystemd(bool abstract) {
    fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    if (abstract) {
      name_ = "@tagtruth-test-notify-" + std::to_string(getpid());
      std::memcpy(addr.sun_path + 1, name_.data() + 1, name_.size() - 1);
    } else {
      name_ = "/tmp/tagtruth-test-notify-" + std::to_string(getpid());
      unlink(name_.c_str());
      std::memcpy(addr.sun_path, name_.data(), name_.size());
    }
    const auto len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + name_.size());
    bound_ = bind(fd_, reinterpret_cast<sockaddr*>(&addr), len) == 0;
  }
  ~FakeSystemd() {
    ::close(fd_);
    if (name_[0] == '/') unlink(name_.c_str());
  }
  const std::string& name() const { return name_; }
  bool bound() const { return bound_; }
  // The next datagram, or "" if none is waiting.
  std::string receive() {
    char buf[512];
    const ssize_t n = recv(fd_, buf, sizeof(buf), 0);
    return n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string();
  }

 private:
  int fd_ = -1;
  bool bound_ = false;
  std::string name_;
};

TEST(SystemdNotify, ReadyStatusStoppingArriveAsDatagrams) {
  FakeSystemd systemd(false);
  ASSERT_TRUE(systemd.bound());
  SystemdNotifier n(systemd.name().c_str(), 0);
  ASSERT_TRUE(n.active());
  EXPECT_TRUE(n.ready());
  EXPECT_EQ(systemd.receive(), "READY=1");
  EXPECT_TRUE(n.status("tracking 4 tags"));
  EXPECT_EQ(systemd.receive(), "STATUS=tracking 4 tags");
  EXPECT_TRUE(n.stopping());
  EXPECT_EQ(systemd.receive(), "STOPPING=1");
  EXPECT_EQ(systemd.receive(), "");
}

TEST(SystemdNotify, WatchdogIsFedOnlyByAProgressingLoopAndRateLimited) {
  FakeSystemd systemd(false);
  ASSERT_TRUE(systemd.bound());
  SystemdNotifier n(systemd.name().c_str(), 2'000'000);  // WatchdogSec=2s
  ASSERT_TRUE(n.watchdogEnabled());
  const std::int64_t t0 = 1'000'000'000;
  EXPECT_FALSE(n.feedIfHealthy(0, t0)) << "no iterations: no ping";
  EXPECT_EQ(systemd.receive(), "");
  EXPECT_TRUE(n.feedIfHealthy(1, t0));
  EXPECT_EQ(systemd.receive(), "WATCHDOG=1");
  // Progress within half the interval: no second ping yet.
  EXPECT_FALSE(n.feedIfHealthy(30, t0 + 500'000'000));
  EXPECT_EQ(systemd.receive(), "");
  EXPECT_TRUE(n.feedIfHealthy(1, t0 + 1'000'000'000));
  EXPECT_EQ(systemd.receive(), "WATCHDOG=1");
  // A loop that stopped iterating never pings again, however late it is asked.
  EXPECT_FALSE(n.feedIfHealthy(0, t0 + 5'000'000'000));
  EXPECT_FALSE(n.feedIfHealthy(0, t0 + 9'000'000'000));
  EXPECT_EQ(systemd.receive(), "");
}

TEST(SystemdNotify, AbstractSocketNamesWork) {
  FakeSystemd systemd(true);
  ASSERT_TRUE(systemd.bound());
  SystemdNotifier n(systemd.name().c_str(), 0);
  EXPECT_TRUE(n.ready());
  EXPECT_EQ(systemd.receive(), "READY=1");
}

TEST(SystemdNotify, EnvironmentDecidesAndAForeignWatchdogPidDisablesIt) {
  FakeSystemd systemd(false);
  ASSERT_TRUE(systemd.bound());
  setenv("NOTIFY_SOCKET", systemd.name().c_str(), 1);
  setenv("WATCHDOG_USEC", "3000000", 1);
  setenv("WATCHDOG_PID", std::to_string(getpid()).c_str(), 1);
  {
    SystemdNotifier n = SystemdNotifier::fromEnvironment();
    EXPECT_TRUE(n.watchdogEnabled());
    EXPECT_EQ(n.watchdogIntervalNs(), 3'000'000'000);
    EXPECT_TRUE(n.ready());
    EXPECT_EQ(systemd.receive(), "READY=1");
  }
  setenv("WATCHDOG_PID", "1", 1);
  {
    SystemdNotifier n = SystemdNotifier::fromEnvironment();
    EXPECT_TRUE(n.active());
    EXPECT_FALSE(n.watchdogEnabled());
  }
  unsetenv("NOTIFY_SOCKET");
  unsetenv("WATCHDOG_USEC");
  unsetenv("WATCHDOG_PID");
  SystemdNotifier off = SystemdNotifier::fromEnvironment();
  EXPECT_FALSE(off.active());
  EXPECT_FALSE(off.ready());
  EXPECT_FALSE(off.feedIfHealthy(10, 0));
}

}  // namespace
}  // namespace tagtruth::firmware
