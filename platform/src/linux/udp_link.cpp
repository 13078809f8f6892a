#include "tagtruth/platform/linux/udp_link.hpp"

#include <arpa/inet.h>
#include <net/if.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstring>

namespace tagtruth::platform {

hal::LinkError linkErrorFromErrno(int err) {
  switch (err) {
    case 0:
      return hal::LinkError::kNone;
    case ECONNREFUSED:
      return hal::LinkError::kRefused;
    case ENETUNREACH:
    case EHOSTUNREACH:
    case ENETDOWN:
    case EHOSTDOWN:
    case EADDRNOTAVAIL:
      return hal::LinkError::kUnreachable;
    case EAGAIN:
#if EWOULDBLOCK != EAGAIN
    case EWOULDBLOCK:
#endif
    case ENOBUFS:
      return hal::LinkError::kWouldBlock;
    case ENODEV:
    case ENXIO:
    case ENOENT:
    case EBADF:
    case EPIPE:
      return hal::LinkError::kDeviceGone;
    case EIO:
      return hal::LinkError::kIo;
    default:
      return hal::LinkError::kOther;
  }
}

bool parseHostPort(std::string_view text, int default_port, std::string& host, int& port,
                   std::string& error) {
  const std::string quoted = "'" + std::string(text) + "'";
  std::string_view h = text;
  std::string_view p;
  bool has_port = false;
  if (!text.empty() && text.front() == '[') {
    const std::size_t close = text.find(']');
    if (close == std::string_view::npos) {
      error = quoted + ": missing ']' after the IPv6 address";
      return false;
    }
    h = text.substr(1, close - 1);
    const std::string_view rest = text.substr(close + 1);
    if (!rest.empty()) {
      if (rest.front() != ':') {
        error = quoted + ": expected ':port' after ']'";
        return false;
      }
      p = rest.substr(1);
      has_port = true;
    }
  } else if (const std::size_t colon = text.rfind(':'); colon != std::string_view::npos) {
    if (text.find(':') != colon) {
      error = quoted + ": write IPv6 addresses in brackets, [addr]:port";
      return false;
    }
    h = text.substr(0, colon);
    p = text.substr(colon + 1);
    has_port = true;
  }
  if (h.empty()) {
    error = quoted + ": no host";
    return false;
  }
  port = default_port;
  if (has_port) {
    int value = 0;
    const auto [end, ec] = std::from_chars(p.data(), p.data() + p.size(), value);
    if (p.empty() || ec != std::errc{} || end != p.data() + p.size() || value < 1 ||
        value > 65535) {
      error = quoted + ": port must be a number in 1..65535";
      return false;
    }
    port = value;
  }
  host = std::string(h);
  return true;
}

std::unique_ptr<UdpLink> UdpLink::create(std::string_view destination, int default_port,
                                         const UdpLinkOptions& options, std::string& error) {
  std::string host;
  int port = 0;
  if (!parseHostPort(destination, default_port, host, port, error)) return nullptr;
  if (options.multicast_ttl < 0 || options.multicast_ttl > 255) {
    error = "ttl " + std::to_string(options.multicast_ttl) + " is outside 0..255";
    return nullptr;
  }
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* res = nullptr;
  const std::string service = std::to_string(port);
  const int rc = ::getaddrinfo(host.c_str(), service.c_str(), &hints, &res);
  if (rc != 0 || res == nullptr) {
    error = "cannot resolve '" + host + "': " + ::gai_strerror(rc);
    return nullptr;
  }
  std::unique_ptr<UdpLink> link(new UdpLink());
  std::memcpy(&link->addr_, res->ai_addr, res->ai_addrlen);
  link->addr_len_ = res->ai_addrlen;
  ::freeaddrinfo(res);

  link->ttl_ = options.multicast_ttl;
  if (link->addr_.ss_family == AF_INET) {
    const auto* a = reinterpret_cast<const sockaddr_in*>(&link->addr_);
    link->multicast_ = IN_MULTICAST(ntohl(a->sin_addr.s_addr));
  } else {
    const auto* a = reinterpret_cast<const sockaddr_in6*>(&link->addr_);
    link->multicast_ = IN6_IS_ADDR_MULTICAST(&a->sin6_addr);
  }
  if (!options.interface.empty()) {
    link->if_index_ = ::if_nametoindex(options.interface.c_str());
    if (link->if_index_ == 0) {
      error = "unknown network interface '" + options.interface + "'";
      return nullptr;
    }
    if (link->addr_.ss_family == AF_INET6) {
      auto* a = reinterpret_cast<sockaddr_in6*>(&link->addr_);
      if (a->sin6_scope_id == 0) a->sin6_scope_id = link->if_index_;
    }
  }
  char buf[INET6_ADDRSTRLEN] = {};
  if (link->addr_.ss_family == AF_INET) {
    ::inet_ntop(AF_INET, &reinterpret_cast<const sockaddr_in*>(&link->addr_)->sin_addr, buf,
                sizeof buf);
    link->text_ = std::string(buf) + ":" + service;
  } else {
    ::inet_ntop(AF_INET6, &reinterpret_cast<const sockaddr_in6*>(&link->addr_)->sin6_addr, buf,
                sizeof buf);
    link->text_ = "[" + std::string(buf) + "]:" + service;
  }
  return link;
}

UdpLink::~UdpLink() {
  close();
}

void UdpLink::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

hal::Status UdpLink::fail(int err) {
  last_errno_ = err;
  last_error_ = linkErrorFromErrno(err);
  if (last_error_ == hal::LinkError::kWouldBlock) return hal::Status::kWouldBlock;
  if (last_error_ == hal::LinkError::kDeviceGone) return hal::Status::kDeviceLost;
  return hal::Status::kIoError;
}

hal::Status UdpLink::reopen() {
  close();
  const int family = addr_.ss_family;
  const int fd = ::socket(family, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) return fail(errno);
  bool ok = true;
  if (multicast_ && family == AF_INET) {
    const int ttl = ttl_;
    const int loop = 1;  // local listeners (and the tests) see the group too
    ok = ::setsockopt(fd, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof ttl) == 0 &&
         ::setsockopt(fd, IPPROTO_IP, IP_MULTICAST_LOOP, &loop, sizeof loop) == 0;
    if (ok && if_index_ != 0) {
      ip_mreqn mreq{};
      mreq.imr_ifindex = static_cast<int>(if_index_);
      ok = ::setsockopt(fd, IPPROTO_IP, IP_MULTICAST_IF, &mreq, sizeof mreq) == 0;
    }
  } else if (multicast_) {
    const int hops = ttl_;
    const int loop = 1;
    ok = ::setsockopt(fd, IPPROTO_IPV6, IPV6_MULTICAST_HOPS, &hops, sizeof hops) == 0 &&
         ::setsockopt(fd, IPPROTO_IPV6, IPV6_MULTICAST_LOOP, &loop, sizeof loop) == 0;
    if (ok && if_index_ != 0) {
      const unsigned int index = if_index_;
      ok = ::setsockopt(fd, IPPROTO_IPV6, IPV6_MULTICAST_IF, &index, sizeof index) == 0;
    }
  }
  // A connected UDP socket gets the ICMP errors of its destination (ECONNREFUSED).
  if (ok) ok = ::connect(fd, reinterpret_cast<const sockaddr*>(&addr_), addr_len_) == 0;
  if (!ok) {
    const int err = errno;
    ::close(fd);
    return fail(err);
  }
  fd_ = fd;
  return hal::Status::kOk;
}

hal::Status UdpLink::send(std::span<const std::uint8_t> datagram) {
  if (fd_ < 0) {
    last_error_ = hal::LinkError::kDeviceGone;
    last_errno_ = EBADF;
    return hal::Status::kDeviceLost;
  }
  const ssize_t n = ::send(fd_, datagram.data(), datagram.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
  if (n < 0) return fail(errno);
  if (static_cast<std::size_t>(n) != datagram.size()) return fail(EMSGSIZE);
  return hal::Status::kOk;
}

hal::Status UdpLink::receive(std::span<std::uint8_t> buffer, std::size_t& received) {
  received = 0;
  if (fd_ < 0) return hal::Status::kWouldBlock;
  const ssize_t n = ::recv(fd_, buffer.data(), buffer.size(), MSG_DONTWAIT | MSG_TRUNC);
  if (n < 0) {
    const int err = errno;
    if (err == EAGAIN || err == EWOULDBLOCK) return hal::Status::kWouldBlock;
    return fail(err);  // ECONNREFUSED from an earlier send shows here too
  }
  received =
      static_cast<std::size_t>(n) < buffer.size() ? static_cast<std::size_t>(n) : buffer.size();
  return hal::Status::kOk;
}

hal::Status UdpLink::waitReadable(int timeout_ms) {
  // POLLERR counts: a pending ICMP error is what receive() reports next. A closed link
  // (fd -1) is ignored by poll(), which then just waits.
  pollfd p{fd_.load(), POLLIN, 0};
  return ::poll(&p, 1, timeout_ms) > 0 ? hal::Status::kOk : hal::Status::kTimeout;
}

}  // namespace tagtruth::platform
