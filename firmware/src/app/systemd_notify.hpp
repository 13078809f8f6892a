// systemd's service notification protocol (sd_notify(3)), written by hand: one unix
// datagram per message to $NOTIFY_SOCKET (a path, or "@name" for the abstract namespace).
// READY=1 when the loop runs, WATCHDOG=1 only while the loop makes progress, STOPPING=1
// on shutdown. With Type=notify and WatchdogSec= in packaging/tagtruth.service, systemd
// restarts a loop that hangs.
//
// Without NOTIFY_SOCKET (not started by systemd) every call is a no-op returning false.
// The socket is opened once; sending allocates nothing.
#pragma once

#include <cstddef>
#include <cstdint>

namespace tagtruth::firmware {

class SystemdNotifier {
 public:
  // From $NOTIFY_SOCKET, $WATCHDOG_USEC and $WATCHDOG_PID (the watchdog is on only when
  // WATCHDOG_USEC is set and WATCHDOG_PID is unset or this process).
  [[nodiscard]] static SystemdNotifier fromEnvironment();
  // socket_path nullptr or empty: inactive. watchdog_usec 0: no watchdog.
  SystemdNotifier(const char* socket_path, std::uint64_t watchdog_usec);
  ~SystemdNotifier();
  SystemdNotifier(SystemdNotifier&& other) noexcept;
  SystemdNotifier& operator=(SystemdNotifier&&) = delete;
  SystemdNotifier(const SystemdNotifier&) = delete;
  SystemdNotifier& operator=(const SystemdNotifier&) = delete;

  [[nodiscard]] bool active() const { return fd_ >= 0; }
  [[nodiscard]] bool watchdogEnabled() const { return active() && watchdog_ns_ > 0; }
  [[nodiscard]] std::int64_t watchdogIntervalNs() const { return watchdog_ns_; }

  bool ready();                   // READY=1
  bool stopping();                // STOPPING=1
  bool status(const char* text);  // STATUS=<text> (shown by systemctl status)
  // Call once per loop iteration with the iterations completed since the previous call
  // (frames processed, predict-only steps included). Sends WATCHDOG=1 at most every half
  // watchdog interval, and only if there was progress since the last ping: a loop that
  // stops iterating stops feeding the watchdog and systemd restarts it. Returns true when
  // a ping was sent.
  bool feedIfHealthy(std::uint64_t iterations_since_last_call, std::int64_t now_ns);

 private:
  bool send(const char* message, std::size_t length);

  int fd_ = -1;
  char address_[110] = {};  // sockaddr_un.sun_path contents
  std::size_t address_length_ = 0;
  std::int64_t watchdog_ns_ = 0;
  std::uint64_t progress_ = 0;
  std::int64_t last_ping_ns_ = 0;
  bool pinged_ = false;
};

}  // namespace tagtruth::firmware
