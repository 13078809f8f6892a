// hal::DatagramLink over a Linux UDP socket: unicast or multicast, IPv4 or IPv6.
//
// The socket is non-blocking and connect()ed to its one destination, so the kernel
// reports ICMP port unreachable back to us as ECONNREFUSED (nobody listening) and a
// missing route as ENETUNREACH; send() never blocks (MSG_DONTWAIT). The destination is
// resolved once, in create(), so reopen() in the loop does no name lookup.
#pragma once

#include <sys/socket.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "tagtruth/hal/datagram_link.hpp"

namespace tagtruth::platform {

struct UdpLinkOptions {
  int multicast_ttl = 1;  // hop limit for multicast destinations (0..255)
  std::string interface;  // outgoing interface for multicast ("" = the routing table's)
};

// Splits "host:port", "[v6addr]:port" or "host" (then default_port). Returns false
// with a message on bad syntax or a port outside 1..65535.
[[nodiscard]] bool parseHostPort(std::string_view text, int default_port, std::string& host,
                                 int& port, std::string& error);

class UdpLink final : public hal::DatagramLink {
 public:
  // Resolves the destination and validates the options (unknown interface, bad TTL).
  // Opening the socket itself may fail later (e.g. no route): that is retried by the
  // owner through reopen(), not an error here. Returns nullptr and a message on error.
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

  [[nodiscard]] bool isMulticast() const { return multicast_; }
  [[nodiscard]] const std::string& address() const { return text_; }  // "127.0.0.1:47800"
  [[nodiscard]] int fd() const { return fd_; }

 private:
  UdpLink() = default;
  void close();
  hal::Status fail(int err);

  sockaddr_storage addr_{};
  socklen_t addr_len_ = 0;
  bool multicast_ = false;
  int ttl_ = 1;
  unsigned int if_index_ = 0;
  std::string text_;
  // Atomic: waitReadable() reads it on the responder thread while the owner reopens.
  std::atomic<int> fd_{-1};
  hal::LinkError last_error_ = hal::LinkError::kNone;
  int last_errno_ = 0;
};

// errno -> the kind of link error it is (shared with the serial port).
[[nodiscard]] hal::LinkError linkErrorFromErrno(int err);

}  // namespace tagtruth::platform
