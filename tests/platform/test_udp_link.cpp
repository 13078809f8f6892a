// UdpLink on real loopback sockets: unicast IPv4 and IPv6, multicast, and the faults a
// lab network produces (nobody listening, no route).
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <net/if.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sched.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "tagtruth/platform/linux/udp_link.hpp"

namespace tagtruth::platform {
namespace {

using Bytes = std::vector<std::uint8_t>;

// A UDP receiver on an ephemeral loopback port.
class Receiver {
 public:
  explicit Receiver(int family = AF_INET) {
    fd_ = ::socket(family, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    if (family == AF_INET) {
      sockaddr_in a{};
      a.sin_family = AF_INET;
      a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      ok_ = ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    } else {
      sockaddr_in6 a{};
      a.sin6_family = AF_INET6;
      a.sin6_addr = in6addr_loopback;
      ok_ = ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
    }
    sockaddr_storage s{};
    socklen_t len = sizeof s;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&s), &len);
    port_ = ntohs(family == AF_INET ? reinterpret_cast<sockaddr_in*>(&s)->sin_port
                                    : reinterpret_cast<sockaddr_in6*>(&s)->sin6_port);
  }
  ~Receiver() { close(); }
  void close() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  [[nodiscard]] bool ok() const { return ok_; }
  [[nodiscard]] int port() const { return port_; }
  [[nodiscard]] int fd() const { return fd_; }

  // One datagram, or empty after timeout_ms.
  Bytes receive(int timeout_ms = 1000) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) <= 0) return {};
    Bytes b(65536);
    const ssize_t n = ::recv(fd_, b.data(), b.size(), 0);
    b.resize(n > 0 ? static_cast<std::size_t>(n) : 0);
    return b;
  }

 private:
  int fd_ = -1;
  int port_ = 0;
  bool ok_ = false;
};

Bytes payload(std::uint8_t seed) {
  Bytes b(208);
  for (std::size_t i = 0; i < b.size(); ++i) b[i] = static_cast<std::uint8_t>(seed + i * 7);
  return b;
}

TEST(ParseHostPort, AcceptsTheDocumentedFormsAndRejectsTheRest) {
  std::string host, error;
  int port = 0;
  ASSERT_TRUE(parseHostPort("127.0.0.1:47800", 1, host, port, error));
  EXPECT_EQ(host, "127.0.0.1");
  EXPECT_EQ(port, 47800);
  ASSERT_TRUE(parseHostPort("[::1]:14550", 1, host, port, error));
  EXPECT_EQ(host, "::1");
  EXPECT_EQ(port, 14550);
  ASSERT_TRUE(parseHostPort("239.255.0.1", 47800, host, port, error));
  EXPECT_EQ(port, 47800);
  ASSERT_TRUE(parseHostPort("[ff02::1]", 9, host, port, error));
  EXPECT_EQ(port, 9);
  EXPECT_FALSE(parseHostPort("::1:5000", 1, host, port, error));
  EXPECT_NE(error.find("brackets"), std::string::npos);
  EXPECT_FALSE(parseHostPort("host:0", 1, host, port, error));
  EXPECT_FALSE(parseHostPort("host:70000", 1, host, port, error));
  EXPECT_FALSE(parseHostPort("host:12ab", 1, host, port, error));
  EXPECT_FALSE(parseHostPort("host:", 1, host, port, error));
  EXPECT_FALSE(parseHostPort(":5000", 1, host, port, error));
  EXPECT_FALSE(parseHostPort("[::1", 1, host, port, error));
  EXPECT_FALSE(parseHostPort("[::1]5000", 1, host, port, error));
}

TEST(UdpLink, CreateRejectsBadOptionsWithAMessage) {
  std::string error;
  UdpLinkOptions bad_if;
  bad_if.interface = "nosuchif0";
  EXPECT_EQ(UdpLink::create("239.255.0.1:5000", 1, bad_if, error), nullptr);
  EXPECT_NE(error.find("nosuchif0"), std::string::npos);
  UdpLinkOptions bad_ttl;
  bad_ttl.multicast_ttl = 300;
  EXPECT_EQ(UdpLink::create("239.255.0.1:5000", 1, bad_ttl, error), nullptr);
  EXPECT_NE(error.find("ttl"), std::string::npos);
}

// A loopback address for an injected resolver to hand out.
sockaddr_storage loopbackAddress(int port, socklen_t& length) {
  sockaddr_storage s{};
  auto* a = reinterpret_cast<sockaddr_in*>(&s);
  a->sin_family = AF_INET;
  a->sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a->sin_port = htons(static_cast<std::uint16_t>(port));
  length = sizeof(sockaddr_in);
  return s;
}

// Polls reopen() (as the output's backoff does) until it opens or ~10 s have gone.
hal::Status reopenUntilOpen(UdpLink& link) {
  hal::Status st = link.reopen();
  for (int i = 0; i < 2000 && st != hal::Status::kOk; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    st = link.reopen();
  }
  return st;
}

TEST(UdpLink, AHostNameThatDoesNotResolveIsNotAnErrorAtCreate) {
  // Before: "cannot resolve" was fatal at start, while a missing serial device was
  // retried. ".invalid" never resolves (RFC 6761).
  std::string error;
  auto link = UdpLink::create("no-such-host.invalid:5000", 1, {}, error);
  ASSERT_NE(link, nullptr) << error;
  EXPECT_FALSE(link->isResolved());
  EXPECT_EQ(link->address(), "no-such-host.invalid:5000");
  EXPECT_EQ(link->reopen(), hal::Status::kIoError);
  EXPECT_EQ(link->lastError(), hal::LinkError::kUnresolved);
  EXPECT_FALSE(link->lastErrorDetail().empty());
  EXPECT_FALSE(link->isOpen());
  EXPECT_EQ(link->send(payload(1)), hal::Status::kDeviceLost);
}

TEST(UdpLink, ANameThatResolvesLaterOpensTheLinkThen) {
  Receiver rx;
  ASSERT_TRUE(rx.ok());
  auto calls = std::make_shared<std::atomic<int>>(0);
  UdpLinkOptions options;
  options.first_retry_ms = 5;
  const int port = rx.port();
  // The DNS answers "try again" twice (the network is still coming up), then the address.
  options.resolver = [calls, port](const std::string& host, const std::string& service,
                                   sockaddr_storage& address, socklen_t& length) {
    EXPECT_EQ(host, "ground.lab");
    EXPECT_EQ(service, std::to_string(port));
    if (calls->fetch_add(1) < 2) return EAI_AGAIN;
    address = loopbackAddress(port, length);
    return 0;
  };
  std::string error;
  auto link = UdpLink::create("ground.lab:" + std::to_string(port), 1, options, error);
  ASSERT_NE(link, nullptr) << error;
  ASSERT_FALSE(link->isResolved());
  ASSERT_EQ(link->reopen(), hal::Status::kIoError);
  EXPECT_EQ(link->lastError(), hal::LinkError::kUnresolved);
  ASSERT_EQ(reopenUntilOpen(*link), hal::Status::kOk);
  EXPECT_TRUE(link->isResolved());
  EXPECT_GE(calls->load(), 3);
  for (std::uint8_t i = 0; i < 5; ++i) {
    ASSERT_EQ(link->send(payload(i)), hal::Status::kOk);
    EXPECT_EQ(rx.receive(), payload(i));
  }
}

TEST(UdpLink, ReopenNeverWaitsForAResolverThatHangs) {
  // A DNS server that does not answer: create() waits its bounded moment, and reopen()
  // answers "unresolved" at once while the lookup still hangs on its own thread.
  Receiver rx;
  ASSERT_TRUE(rx.ok());
  auto release = std::make_shared<std::atomic<bool>>(false);
  UdpLinkOptions options;
  options.resolve_wait_ms = 20;
  const int port = rx.port();
  options.resolver = [release, port](const std::string&, const std::string&,
                                     sockaddr_storage& address, socklen_t& length) {
    while (!release->load()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    address = loopbackAddress(port, length);
    return 0;
  };
  std::string error;
  auto link = UdpLink::create("slow-dns.lab", port, options, error);
  ASSERT_NE(link, nullptr) << error;
  for (int i = 0; i < 100; ++i) {
    ASSERT_EQ(link->reopen(), hal::Status::kIoError);
    ASSERT_FALSE(release->load());  // the lookup is still hanging: reopen() did not wait on it
  }
  EXPECT_EQ(link->lastError(), hal::LinkError::kUnresolved);
  EXPECT_EQ(link->lastErrorDetail(), "no answer from the resolver yet");
  release->store(true);
  ASSERT_EQ(reopenUntilOpen(*link), hal::Status::kOk);
  ASSERT_EQ(link->send(payload(7)), hal::Status::kOk);
  EXPECT_EQ(rx.receive(), payload(7));
}

TEST(UdpLink, TheResolverStopsAskingWhenTheLinkIsGone) {
  auto calls = std::make_shared<std::atomic<int>>(0);
  UdpLinkOptions options;
  options.resolve_wait_ms = 50;
  options.first_retry_ms = 2;
  options.max_retry_ms = 2;
  options.resolver = [calls](const std::string&, const std::string&, sockaddr_storage&,
                             socklen_t&) {
    calls->fetch_add(1);
    return EAI_NONAME;
  };
  std::string error;
  auto link = UdpLink::create("gone.lab:5000", 1, options, error);
  ASSERT_NE(link, nullptr) << error;
  while (calls->load() < 3) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  ASSERT_EQ(link->reopen(), hal::Status::kIoError);
  EXPECT_EQ(link->lastErrorDetail(), std::string_view(::gai_strerror(EAI_NONAME)));
  link.reset();
  std::this_thread::sleep_for(std::chrono::milliseconds(30));
  const int after = calls->load();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(calls->load(), after);  // one in flight at the reset may finish; then none
}

TEST(UdpLink, SendsDatagramsToIpv4Loopback) {
  Receiver rx;
  ASSERT_TRUE(rx.ok());
  std::string error;
  auto link = UdpLink::create("127.0.0.1:" + std::to_string(rx.port()), 1, {}, error);
  ASSERT_NE(link, nullptr) << error;
  EXPECT_FALSE(link->isOpen());
  EXPECT_EQ(link->send(payload(1)), hal::Status::kDeviceLost);  // not opened yet
  ASSERT_EQ(link->reopen(), hal::Status::kOk);
  EXPECT_FALSE(link->isMulticast());
  for (std::uint8_t i = 0; i < 20; ++i) {
    ASSERT_EQ(link->send(payload(i)), hal::Status::kOk);
    EXPECT_EQ(rx.receive(), payload(i));
  }
  // The socket does not block: its flags say so.
  EXPECT_NE(::fcntl(link->fd(), F_GETFL) & O_NONBLOCK, 0);
}

TEST(UdpLink, SendsDatagramsToIpv6Loopback) {
  Receiver rx(AF_INET6);
  if (!rx.ok()) GTEST_SKIP() << "no IPv6 loopback on this host";
  std::string error;
  auto link = UdpLink::create("[::1]:" + std::to_string(rx.port()), 1, {}, error);
  ASSERT_NE(link, nullptr) << error;
  EXPECT_EQ(link->address(), "[::1]:" + std::to_string(rx.port()));
  ASSERT_EQ(link->reopen(), hal::Status::kOk);
  ASSERT_EQ(link->send(payload(9)), hal::Status::kOk);
  EXPECT_EQ(rx.receive(), payload(9));
}

TEST(UdpLink, MulticastGoesToAGroupMemberWithTheConfiguredTtlAndInterface) {
  constexpr const char* kGroup = "239.255.47.81";
  const unsigned lo = ::if_nametoindex("lo");
  ASSERT_NE(lo, 0u);
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  ::inet_pton(AF_INET, kGroup, &a.sin_addr);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ip_mreqn mreq{};
  ::inet_pton(AF_INET, kGroup, &mreq.imr_multiaddr);
  mreq.imr_ifindex = static_cast<int>(lo);
  ASSERT_EQ(::setsockopt(fd, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof mreq), 0);

  std::string error;
  UdpLinkOptions options;
  options.multicast_ttl = 3;
  options.interface = "lo";
  auto link = UdpLink::create(std::string(kGroup) + ":" + std::to_string(ntohs(a.sin_port)), 1,
                              options, error);
  ASSERT_NE(link, nullptr) << error;
  ASSERT_TRUE(link->isMulticast());
  ASSERT_EQ(link->reopen(), hal::Status::kOk);
  int ttl = 0;
  len = sizeof ttl;
  ASSERT_EQ(::getsockopt(link->fd(), IPPROTO_IP, IP_MULTICAST_TTL, &ttl, &len), 0);
  EXPECT_EQ(ttl, 3);
  ASSERT_EQ(link->send(payload(5)), hal::Status::kOk);
  pollfd p{fd, POLLIN, 0};
  ASSERT_EQ(::poll(&p, 1, 1000), 1);
  Bytes b(512);
  const ssize_t n = ::recv(fd, b.data(), b.size(), 0);
  b.resize(static_cast<std::size_t>(n));
  EXPECT_EQ(b, payload(5));
  ::close(fd);
}

TEST(UdpLink, NobodyListeningIsReportedAsRefusedWithoutBlocking) {
  Receiver rx;
  const int port = rx.port();
  rx.close();  // the port is now closed: the kernel answers with ICMP port unreachable
  std::string error;
  auto link = UdpLink::create("127.0.0.1:" + std::to_string(port), 1, {}, error);
  ASSERT_NE(link, nullptr) << error;
  ASSERT_EQ(link->reopen(), hal::Status::kOk);
  int refused = 0;
  int ok = 0;
  for (int i = 0; i < 50; ++i) {
    const hal::Status st = link->send(payload(1));
    if (st == hal::Status::kOk) {
      ++ok;
    } else {
      EXPECT_EQ(st, hal::Status::kIoError);
      EXPECT_EQ(link->lastError(), hal::LinkError::kRefused);
      EXPECT_EQ(link->lastErrno(), ECONNREFUSED);
      ++refused;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_GT(refused, 10);
  EXPECT_GT(ok, 0);  // the datagram that provokes the ICMP reply goes out
}

// Runs `body` on a thread in a new network namespace (only a loopback interface, no
// routes): a network with nothing reachable, made without touching the host's.
template <typename F>
bool inFreshNetworkNamespace(F body, std::string& why) {
  bool entered = false;
  std::thread t([&] {
    if (::unshare(CLONE_NEWNET) != 0) {
      why = std::string("unshare(CLONE_NEWNET): ") + std::strerror(errno);
      return;
    }
    entered = true;
    body();
  });
  t.join();
  return entered;
}

TEST(UdpLink, NoRouteIsReportedAsUnreachable) {
  std::string why;
  hal::Status st = hal::Status::kOk;
  hal::LinkError kind = hal::LinkError::kNone;
  const bool ran = inFreshNetworkNamespace(
      [&] {
        std::string error;
        auto link = UdpLink::create("10.200.0.1:47800", 1, {}, error);
        if (!link) return;
        st = link->reopen();
        kind = link->lastError();
      },
      why);
  if (!ran) GTEST_SKIP() << "needs CAP_SYS_ADMIN for a network namespace: " << why;
  EXPECT_EQ(st, hal::Status::kIoError);
  EXPECT_EQ(kind, hal::LinkError::kUnreachable);
}

}  // namespace
}  // namespace tagtruth::platform
