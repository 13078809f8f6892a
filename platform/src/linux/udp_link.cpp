#include "tagtruth/platform/linux/udp_link.hpp"

#include <arpa/inet.h>
#include <net/if.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <system_error>
#include <thread>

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

// What the link and its resolver thread share. The thread writes the address once and
// then sets `resolved` (release); the link reads it after seeing `resolved` (acquire).
struct UdpLink::Resolution {
  std::string host;
  std::string service;
  UdpResolver resolver;
  int first_retry_ms = 500;
  int max_retry_ms = 10'000;
  std::mutex mutex;
  std::condition_variable wake;
  bool stop = false;      // under mutex: the link is gone
  bool answered = false;  // under mutex: the first attempt came back
  sockaddr_storage address{};
  socklen_t length = 0;
  std::atomic<bool> resolved{false};
  std::atomic<int> code{0};  // the last attempt's EAI_* error, 0 before the first answer
};

namespace {

int systemResolve(const std::string& host, const std::string& service, sockaddr_storage& address,
                  socklen_t& length) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* res = nullptr;
  const int rc = ::getaddrinfo(host.c_str(), service.c_str(), &hints, &res);
  if (rc != 0) return rc;
  if (res == nullptr || res->ai_addrlen > sizeof address) {
    if (res != nullptr) ::freeaddrinfo(res);
    return EAI_NONAME;
  }
  std::memcpy(&address, res->ai_addr, res->ai_addrlen);
  length = res->ai_addrlen;
  ::freeaddrinfo(res);
  return 0;
}

// A numeric address needs no lookup: getaddrinfo() with AI_NUMERICHOST never blocks.
bool numericAddress(const std::string& host, const std::string& service, sockaddr_storage& address,
                    socklen_t& length) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_DGRAM;
  hints.ai_flags = AI_NUMERICHOST | AI_NUMERICSERV;
  addrinfo* res = nullptr;
  if (::getaddrinfo(host.c_str(), service.c_str(), &hints, &res) != 0 || res == nullptr)
    return false;
  const bool fits = res->ai_addrlen <= sizeof address;
  if (fits) {
    std::memcpy(&address, res->ai_addr, res->ai_addrlen);
    length = res->ai_addrlen;
  }
  ::freeaddrinfo(res);
  return fits;
}

// The resolver thread: asks until the name resolves or the link is gone, with backoff.
void resolveUntilAnswered(const std::shared_ptr<UdpLink::Resolution>& r) {
  int wait_ms = r->first_retry_ms;
  for (;;) {
    sockaddr_storage address{};
    socklen_t length = 0;
    int rc = r->resolver(r->host, r->service, address, length);
    if (rc == 0 && (length == 0 || length > sizeof address)) rc = EAI_NONAME;
    std::unique_lock<std::mutex> lock(r->mutex);
    r->answered = true;
    if (rc == 0) {
      r->address = address;
      r->length = length;
      r->code.store(0);
      r->resolved.store(true, std::memory_order_release);
      r->wake.notify_all();
      return;
    }
    r->code.store(rc);
    r->wake.notify_all();
    if (r->wake.wait_for(lock, std::chrono::milliseconds(wait_ms), [&] { return r->stop; })) return;
    wait_ms = wait_ms * 2 > r->max_retry_ms ? r->max_retry_ms : wait_ms * 2;
  }
}

}  // namespace

std::unique_ptr<UdpLink> UdpLink::create(std::string_view destination, int default_port,
                                         const UdpLinkOptions& options, std::string& error) {
  std::string host;
  int port = 0;
  if (!parseHostPort(destination, default_port, host, port, error)) return nullptr;
  if (options.multicast_ttl < 0 || options.multicast_ttl > 255) {
    error = "ttl " + std::to_string(options.multicast_ttl) + " is outside 0..255";
    return nullptr;
  }
  std::unique_ptr<UdpLink> link(new UdpLink());
  link->ttl_ = options.multicast_ttl;
  if (!options.interface.empty()) {
    link->if_index_ = ::if_nametoindex(options.interface.c_str());
    if (link->if_index_ == 0) {
      error = "unknown network interface '" + options.interface + "'";
      return nullptr;
    }
  }
  const std::string service = std::to_string(port);
  sockaddr_storage address{};
  socklen_t length = 0;
  if (numericAddress(host, service, address, length)) {
    link->adopt(address, length);
    return link;
  }

  auto r = std::make_shared<Resolution>();
  r->host = host;
  r->service = service;
  r->resolver = options.resolver ? options.resolver : UdpResolver(systemResolve);
  r->first_retry_ms = options.first_retry_ms > 0 ? options.first_retry_ms : 1;
  r->max_retry_ms =
      options.max_retry_ms > r->first_retry_ms ? options.max_retry_ms : r->first_retry_ms;
  try {
    std::thread([r] { resolveUntilAnswered(r); }).detach();
  } catch (const std::system_error& e) {  // no thread to be had (resource limits)
    error = "cannot start the name lookup of '" + host + "': " + e.what();
    return nullptr;
  }
  {
    std::unique_lock<std::mutex> lock(r->mutex);
    r->wake.wait_for(
        lock, std::chrono::milliseconds(options.resolve_wait_ms > 0 ? options.resolve_wait_ms : 0),
        [&] { return r->answered; });
  }
  if (r->resolved.load(std::memory_order_acquire)) {
    link->adopt(r->address, r->length);
    return link;
  }
  link->text_ = host + ":" + service;
  link->resolution_ = std::move(r);
  return link;
}

void UdpLink::adopt(const sockaddr_storage& address, socklen_t length) {
  addr_ = address;
  addr_len_ = length;
  resolved_ = true;
  if (addr_.ss_family == AF_INET) {
    const auto* a = reinterpret_cast<const sockaddr_in*>(&addr_);
    multicast_ = IN_MULTICAST(ntohl(a->sin_addr.s_addr));
  } else {
    auto* a = reinterpret_cast<sockaddr_in6*>(&addr_);
    multicast_ = IN6_IS_ADDR_MULTICAST(&a->sin6_addr);
    if (if_index_ != 0 && a->sin6_scope_id == 0) a->sin6_scope_id = if_index_;
  }
  if (!text_.empty()) return;  // named at create(); no allocation in the loop
  char buf[INET6_ADDRSTRLEN] = {};
  if (addr_.ss_family == AF_INET) {
    const auto* a = reinterpret_cast<const sockaddr_in*>(&addr_);
    ::inet_ntop(AF_INET, &a->sin_addr, buf, sizeof buf);
    text_ = std::string(buf) + ":" + std::to_string(ntohs(a->sin_port));
  } else {
    const auto* a = reinterpret_cast<const sockaddr_in6*>(&addr_);
    ::inet_ntop(AF_INET6, &a->sin6_addr, buf, sizeof buf);
    text_ = "[" + std::string(buf) + "]:" + std::to_string(ntohs(a->sin6_port));
  }
}

std::string_view UdpLink::lastErrorDetail() const {
  if (last_error_ != hal::LinkError::kUnresolved || !resolution_) return {};
  const int code = resolution_->code.load();
  if (code == 0) return "no answer from the resolver yet";
  return ::gai_strerror(code);
}

UdpLink::~UdpLink() {
  close();
  if (resolution_) {
    // The thread may be inside a lookup; it sees `stop` when that returns, and owns
    // what it uses, so the link need not wait for it.
    const std::lock_guard<std::mutex> lock(resolution_->mutex);
    resolution_->stop = true;
    resolution_->wake.notify_all();
  }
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
  if (!resolved_) {
    if (!resolution_ || !resolution_->resolved.load(std::memory_order_acquire)) {
      last_error_ = hal::LinkError::kUnresolved;
      last_errno_ = 0;
      return hal::Status::kIoError;
    }
    adopt(resolution_->address, resolution_->length);
  }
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
