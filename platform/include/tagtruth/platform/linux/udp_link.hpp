// hal::DatagramLink over a Linux UDP socket: unicast or multicast, IPv4 or IPv6.
//
// The socket is non-blocking and connect()ed to its one destination, so the kernel
// reports ICMP port unreachable back to us as ECONNREFUSED (nobody listening) and a
// missing route as ENETUNREACH; send() never blocks (MSG_DONTWAIT).
//
// A host name is resolved on a thread of the link's own, never in the loop: create()
// waits a moment for the first answer (so a name in /etc/hosts or a working DNS is
// resolved before the first frame, as a numeric address always is), and when none
// comes, or the name does not resolve yet (the board booted before the network, a DNS
// server that is down), the link starts unresolved and the thread keeps asking with
// backoff. reopen() fails with LinkError::kUnresolved until an answer is in, exactly as
// it fails for a missing route, so the owner retries it the same way. The name is
// resolved once: a later change of its address is not followed.
#pragma once

#include <sys/socket.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "tagtruth/hal/datagram_link.hpp"

namespace tagtruth::platform {

// Resolves host and service to one socket address. Returns 0, or a getaddrinfo()
// error code (EAI_*) whose gai_strerror() says what went wrong. It runs on the link's
// resolver thread and may still be running after the link is gone, so it must own what
// it uses (capture by value).
using UdpResolver = std::function<int(const std::string& host, const std::string& service,
                                      sockaddr_storage& address, socklen_t& length)>;

struct UdpLinkOptions {
  int multicast_ttl = 1;  // hop limit for multicast destinations (0..255)
  std::string interface;  // outgoing interface for multicast ("" = the routing table's)
  // Name resolution (for a host name; a numeric address needs none). Empty: getaddrinfo().
  UdpResolver resolver;
  int resolve_wait_ms = 2000;  // how long create() waits for the first answer
  int first_retry_ms = 500;    // then the resolver thread asks again after this,
  int max_retry_ms = 10'000;   // doubling up to this
};

// Splits "host:port", "[v6addr]:port" or "host" (then default_port). Returns false
// with a message on bad syntax or a port outside 1..65535.
[[nodiscard]] bool parseHostPort(std::string_view text, int default_port, std::string& host,
                                 int& port, std::string& error);

class UdpLink final : public hal::DatagramLink {
 public:
  // Parses the destination and validates the options (bad syntax, unknown interface, bad
  // TTL): nullptr and a message on error. A host name that does not resolve is not an
  // error here (see above); neither is a socket that cannot open yet (no route). Both
  // are retried by the owner through reopen().
  static std::unique_ptr<UdpLink> create(std::string_view destination, int default_port,
                                         const UdpLinkOptions& options, std::string& error);
  ~UdpLink() override;
  UdpLink(const UdpLink&) = delete;
  UdpLink& operator=(const UdpLink&) = delete;

  [[nodiscard]] hal::Status send(std::span<const std::uint8_t> datagram) override;
  [[nodiscard]] hal::Status reopen() override;
  // A connected socket receives only from its destination: a ground station answering
  // from the port we send to (MAVLink's convention), never strangers.
  [[nodiscard]] hal::Status receive(std::span<std::uint8_t> buffer, std::size_t& received) override;
  [[nodiscard]] hal::Status waitReadable(int timeout_ms) override;
  [[nodiscard]] bool isOpen() const override { return fd_ >= 0; }
  [[nodiscard]] hal::LinkError lastError() const override { return last_error_; }
  [[nodiscard]] int lastErrno() const override { return last_errno_; }
  // The resolver's message while the name does not resolve.
  [[nodiscard]] std::string_view lastErrorDetail() const override;

  // Whether the destination's address is known (always, for a numeric address).
  [[nodiscard]] bool isResolved() const { return resolved_; }
  [[nodiscard]] bool isMulticast() const { return multicast_; }
  // "127.0.0.1:47800" once resolved; "name:port" for a name not resolved at create().
  [[nodiscard]] const std::string& address() const { return text_; }
  [[nodiscard]] int fd() const { return fd_; }

  struct Resolution;  // shared with the resolver thread

 private:
  UdpLink() = default;
  void close();
  hal::Status fail(int err);
  // Takes the resolved address in: multicast or not, the interface's scope.
  void adopt(const sockaddr_storage& address, socklen_t length);

  sockaddr_storage addr_{};
  socklen_t addr_len_ = 0;
  bool multicast_ = false;
  int ttl_ = 1;
  unsigned int if_index_ = 0;
  std::string text_;
  bool resolved_ = false;
  std::shared_ptr<Resolution> resolution_;  // while a name is being resolved
  // Atomic: waitReadable() reads it on the responder thread while the owner reopens.
  std::atomic<int> fd_{-1};
  hal::LinkError last_error_ = hal::LinkError::kNone;
  int last_errno_ = 0;
};

// errno -> the kind of link error it is (shared with the serial port).
[[nodiscard]] hal::LinkError linkErrorFromErrno(int err);

}  // namespace tagtruth::platform
