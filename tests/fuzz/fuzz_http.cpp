// The live page's request path in-process: the gate (firmware/src/liveview/http_gate.cpp),
// cpp-httplib's parser and our handlers (live_view.cpp), one LiveView for the whole run.
// Each input is one connection's bytes, sent over loopback and half-closed; the reply
// is read until the server closes. The page must answer /status.json afterwards (checked
// every 256 inputs), so an input that wedges or kills the server is a failure. Only our
// code is instrumented (Debian's httplib is a plain shared library): coverage counts the
// gate and the handlers; httplib faults show as crashes.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <string>

#include "liveview/live_view.hpp"

namespace {

int connectTo(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd < 0 || ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) std::abort();
  return fd;
}

// Sends, half-closes, reads until the peer closes, 2 s pass without data, or 3 s in all
// (an event stream never closes).
std::string exchange(int port, const std::uint8_t* data, std::size_t size) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(3);
  const int fd = connectTo(port);
  std::size_t sent = 0;
  while (sent < size) {
    const ssize_t n = ::send(fd, data + sent, size - sent, MSG_NOSIGNAL);
    if (n <= 0) break;  // the server may close on a bad head before reading it all
    sent += static_cast<std::size_t>(n);
  }
  ::shutdown(fd, SHUT_WR);
  std::string reply;
  char buf[4096];
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 2000) <= 0) break;
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    reply.append(buf, static_cast<std::size_t>(n));
    if (reply.size() > (1u << 20)) break;  // a stream: enough of it
    if (std::chrono::steady_clock::now() > deadline) break;
  }
  ::close(fd);
  return reply;
}

tagtruth::firmware::LiveView& view() {
  static std::unique_ptr<tagtruth::firmware::LiveView> v = [] {
    tagtruth::firmware::LiveViewConfig c;
    c.bind_address = "127.0.0.1";
    c.port = 0;
    c.token = "fuzz-token-0123";
    c.capture_dir = "/tmp/tagtruth-fuzz-captures";
    c.header_timeout_s = 0.5;
    c.max_width = 64;
    c.max_height = 48;
    tagtruth::core::CameraIntrinsics K;
    K.width = 64;
    K.height = 48;
    auto lv = std::make_unique<tagtruth::firmware::LiveView>(c, K, "");
    std::string error;
    if (!lv->start(error)) std::abort();
    return lv;
  }();
  return *v;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static std::uint64_t inputs = 0;
  tagtruth::firmware::LiveView& lv = view();
  static_cast<void>(exchange(lv.port(), data, size));
  if (++inputs % 256 == 0) {
    static const char kStatus[] = "GET /status.json HTTP/1.1\r\nHost: x\r\n\r\n";
    const std::string r =
        exchange(lv.port(), reinterpret_cast<const std::uint8_t*>(kStatus), sizeof kStatus - 1);
    if (r.rfind("HTTP/1.1 200", 0) != 0) std::abort();
  }
  return 0;
}
