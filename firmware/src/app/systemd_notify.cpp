#include "app/systemd_notify.hpp"

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace tagtruth::firmware {

SystemdNotifier SystemdNotifier::fromEnvironment() {
  const char* socket_path = std::getenv("NOTIFY_SOCKET");
  std::uint64_t watchdog_usec = 0;
  if (const char* usec = std::getenv("WATCHDOG_USEC")) {
    const char* pid = std::getenv("WATCHDOG_PID");
    // The watchdog belongs to the process systemd named (not a child we exec'd).
    if (pid == nullptr || std::strtoll(pid, nullptr, 10) == static_cast<long long>(getpid()))
      watchdog_usec = std::strtoull(usec, nullptr, 10);
  }
  return SystemdNotifier(socket_path, watchdog_usec);
}

SystemdNotifier::SystemdNotifier(const char* socket_path, std::uint64_t watchdog_usec) {
  if (socket_path == nullptr || socket_path[0] == '\0') return;
  const std::size_t n = std::strlen(socket_path);
  if ((socket_path[0] != '/' && socket_path[0] != '@') || n >= sizeof(address_)) return;
  std::memcpy(address_, socket_path, n);
  if (address_[0] == '@') address_[0] = '\0';  // abstract namespace
  address_length_ = n;
  fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  watchdog_ns_ = static_cast<std::int64_t>(watchdog_usec) * 1000;
}

SystemdNotifier::SystemdNotifier(SystemdNotifier&& other) noexcept
    : fd_(other.fd_),
      address_length_(other.address_length_),
      watchdog_ns_(other.watchdog_ns_),
      progress_(other.progress_),
      last_ping_ns_(other.last_ping_ns_),
      pinged_(other.pinged_) {
  std::memcpy(address_, other.address_, sizeof(address_));
  other.fd_ = -1;
}

SystemdNotifier::~SystemdNotifier() {
  if (fd_ >= 0) ::close(fd_);
}

bool SystemdNotifier::send(const char* message, std::size_t length) {
  if (fd_ < 0) return false;
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, address_, address_length_);
  const auto addr_len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + address_length_);
  // Never wait: a notify socket whose reader has stopped reading (its queue is short,
  // net.unix.max_dgram_qlen) must not stall the loop. A message that does not fit is lost.
  const ssize_t sent = ::sendto(fd_, message, length, MSG_NOSIGNAL | MSG_DONTWAIT,
                                reinterpret_cast<const sockaddr*>(&addr), addr_len);
  return sent == static_cast<ssize_t>(length);
}

bool SystemdNotifier::ready() {
  return send("READY=1", 7);
}
bool SystemdNotifier::stopping() {
  return send("STOPPING=1", 10);
}

bool SystemdNotifier::status(const char* text) {
  char message[256];
  const int n = std::snprintf(message, sizeof(message), "STATUS=%s", text);
  if (n < 0) return false;
  const std::size_t len = static_cast<std::size_t>(n) < sizeof(message)
                              ? static_cast<std::size_t>(n)
                              : sizeof(message) - 1;
  return send(message, len);
}

bool SystemdNotifier::feedIfHealthy(std::uint64_t iterations_since_last_call, std::int64_t now_ns) {
  if (!watchdogEnabled()) return false;
  progress_ += iterations_since_last_call;
  if (progress_ == 0) return false;  // no progress: let the watchdog expire
  if (pinged_ && now_ns - last_ping_ns_ < watchdog_ns_ / 2) return false;
  if (!send("WATCHDOG=1", 10)) return false;
  pinged_ = true;
  last_ping_ns_ = now_ns;
  progress_ = 0;
  return true;
}

}  // namespace tagtruth::firmware
