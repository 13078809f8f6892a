#include "liveview/http_gate.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <string_view>

namespace tagtruth::firmware {

namespace {

constexpr std::size_t kRelayBufferBytes = 64 * 1024;
constexpr int kPollMs = 100;

std::int64_t nowMs() {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000 + ts.tv_nsec / 1'000'000;
}

void setNonBlocking(int fd) {
  const int flags = ::fcntl(fd, F_GETFL, 0);
  if (flags >= 0) ::fcntl(fd, F_SETFL, flags | O_NONBLOCK);
}

// A short reply written by the gate itself, best effort (the socket is closed next).
void reply(int fd, const char* status_line, const char* text) {
  char msg[256];
  const int n = std::snprintf(msg, sizeof(msg),
                              "HTTP/1.1 %s\r\nContent-Type: text/plain\r\nContent-Length: %zu\r\n"
                              "Connection: close\r\n\r\n%s",
                              status_line, std::strlen(text), text);
  if (n > 0) {
    const ssize_t ignored = ::send(fd, msg, static_cast<std::size_t>(n), MSG_NOSIGNAL);
    static_cast<void>(ignored);
  }
}

// The head ends at the first empty line (RFC 9112 section 2.1; a bare LF is accepted as
// a line terminator, section 2.2).
bool headComplete(const std::string& head) {
  return head.find("\r\n\r\n") != std::string::npos || head.find("\n\n") != std::string::npos;
}

// A request that says it has a body but not how long it is: a POST (or PUT, PATCH) with
// neither Content-Length nor Transfer-Encoding. cpp-httplib would read such a body until
// the connection closes, i.e. until its 5 s read timeout, before answering 400; the gate
// answers 411 at once instead (RFC 9110 section 15.5.12). `curl -X POST URL` sends such a
// request; browsers send Content-Length: 0.
bool bodyLengthMissing(const std::string& head) {
  const std::size_t line_end = head.find('\n');
  const std::string_view request_line(head.data(),
                                      line_end == std::string::npos ? head.size() : line_end);
  const bool has_body = request_line.starts_with("POST ") || request_line.starts_with("PUT ") ||
                        request_line.starts_with("PATCH ");
  if (!has_body) return false;
  // Each header line: a name, a colon; names are case-insensitive (RFC 9110 section 5.1).
  auto starts_with_name = [](std::string_view line, std::string_view name) {
    if (line.size() <= name.size() || line[name.size()] != ':') return false;
    for (std::size_t i = 0; i < name.size(); ++i)
      if (std::tolower(static_cast<unsigned char>(line[i])) != name[i]) return false;
    return true;
  };
  std::size_t at = line_end == std::string::npos ? head.size() : line_end + 1;
  while (at < head.size()) {
    std::size_t end = head.find('\n', at);
    if (end == std::string::npos) end = head.size();
    const std::string_view line(head.data() + at, end - at);
    if (starts_with_name(line, "content-length") || starts_with_name(line, "transfer-encoding"))
      return false;
    at = end + 1;
  }
  return true;
}

int connectLoopback(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  setNonBlocking(fd);
  return fd;
}

}  // namespace

HttpGate::~HttpGate() {
  stop();
}

bool HttpGate::start(const std::string& bind_address, int port, int upstream_port,
                     const HttpGateConfig& config, std::string& error) {
  config_ = config;
  upstream_port_ = upstream_port;
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  const int gai = ::getaddrinfo(bind_address.empty() ? nullptr : bind_address.c_str(),
                                service.c_str(), &hints, &found);
  if (gai != 0) {
    error = "cannot resolve '" + bind_address + "': " + ::gai_strerror(gai);
    return false;
  }
  int fd = -1;
  int last_errno = 0;
  for (addrinfo* ai = found; ai != nullptr && fd < 0; ai = ai->ai_next) {
    fd = ::socket(ai->ai_family, ai->ai_socktype | SOCK_CLOEXEC, ai->ai_protocol);
    if (fd < 0) {
      last_errno = errno;
      continue;
    }
    int yes = 1;
    ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    if (::bind(fd, ai->ai_addr, ai->ai_addrlen) != 0 || ::listen(fd, 64) != 0) {
      last_errno = errno;
      ::close(fd);
      fd = -1;
    }
  }
  ::freeaddrinfo(found);
  if (fd < 0) {
    error = std::string("cannot listen: ") + std::strerror(last_errno);
    return false;
  }
  sockaddr_storage bound{};
  socklen_t len = sizeof bound;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &len);
  port_ = bound.ss_family == AF_INET6
              ? ntohs(reinterpret_cast<const sockaddr_in6*>(&bound)->sin6_port)
              : ntohs(reinterpret_cast<const sockaddr_in*>(&bound)->sin_port);
  setNonBlocking(fd);
  if (::pipe2(wake_, O_CLOEXEC | O_NONBLOCK) != 0) {
    error = std::string("cannot create a pipe: ") + std::strerror(errno);
    ::close(fd);
    return false;
  }
  listen_fd_ = fd;
  pending_.reserve(static_cast<std::size_t>(config_.max_pending));
  relays_.reserve(static_cast<std::size_t>(config_.max_connections));
  running_ = true;
  thread_ = std::thread([this] { loop(); });
  return true;
}

void HttpGate::stop() {
  if (!running_.exchange(false)) return;
  const char byte = 1;
  const ssize_t ignored = ::write(wake_[1], &byte, 1);
  static_cast<void>(ignored);
  if (thread_.joinable()) thread_.join();
  for (std::size_t i = pending_.size(); i-- > 0;) closePending(i);
  for (std::size_t i = relays_.size(); i-- > 0;) closeRelay(i);
  ::close(listen_fd_);
  ::close(wake_[0]);
  ::close(wake_[1]);
  listen_fd_ = wake_[0] = wake_[1] = -1;
}

HttpGateStats HttpGate::stats() const {
  HttpGateStats s;
  s.accepted = accepted_.load();
  s.relayed = relayed_total_.load();
  s.timed_out = timed_out_.load();
  s.evicted = evicted_.load();
  s.refused = refused_.load();
  s.too_large = too_large_.load();
  s.length_required = length_required_.load();
  return s;
}

void HttpGate::closePending(std::size_t index) {
  ::close(pending_[index].fd);
  pending_.erase(pending_.begin() + static_cast<std::ptrdiff_t>(index));
  pending_count_ = static_cast<int>(pending_.size());
}

void HttpGate::closeRelay(std::size_t index) {
  ::close(relays_[index].client);
  ::close(relays_[index].upstream);
  relays_.erase(relays_.begin() + static_cast<std::ptrdiff_t>(index));
  relay_count_ = static_cast<int>(relays_.size());
}

void HttpGate::acceptAll(std::int64_t now_ms) {
  for (;;) {
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) return;  // EAGAIN: none left; anything else: try again at the next poll
    ++accepted_;
    if (static_cast<int>(pending_.size()) >= config_.max_pending) {
      // Full of half-open connections: the oldest has had the longest to send its head.
      ++evicted_;
      closePending(0);
    }
    Pending p;
    p.fd = fd;
    p.accepted_ms = now_ms;
    pending_.push_back(std::move(p));
    pending_count_ = static_cast<int>(pending_.size());
  }
}

void HttpGate::readHead(std::size_t index, std::int64_t now_ms) {
  Pending& p = pending_[index];
  char chunk[4096];
  for (;;) {
    const ssize_t n = ::recv(p.fd, chunk, sizeof chunk, 0);
    if (n > 0) {
      p.head.append(chunk, static_cast<std::size_t>(n));
      if (headComplete(p.head)) break;
      if (p.head.size() > config_.max_head_bytes) {
        ++too_large_;
        reply(p.fd, "431 Request Header Fields Too Large", "request head too large\n");
        closePending(index);
        return;
      }
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return;  // wait for more
    if (n < 0 && errno == EINTR) continue;
    closePending(index);  // closed or reset before the head was complete
    return;
  }
  // The head is complete: relay it (and whatever followed it) to the server.
  if (bodyLengthMissing(p.head)) {
    ++length_required_;
    reply(p.fd, "411 Length Required",
          "a POST needs a Content-Length header (Content-Length: 0 without a body)\n");
    closePending(index);
    return;
  }
  if (static_cast<int>(relays_.size()) >= config_.max_connections) {
    ++refused_;
    reply(p.fd, "503 Service Unavailable", "too many connections\n");
    closePending(index);
    return;
  }
  const int upstream = connectLoopback(upstream_port_);
  if (upstream < 0) {
    reply(p.fd, "503 Service Unavailable", "server not reachable\n");
    closePending(index);
    return;
  }
  Relay r;
  r.client = p.fd;
  r.upstream = upstream;
  r.up.buf.resize(std::max(kRelayBufferBytes, p.head.size()));
  std::memcpy(r.up.buf.data(), p.head.data(), p.head.size());
  r.up.end = p.head.size();
  r.down.buf.resize(kRelayBufferBytes);
  r.last_progress_ms = now_ms;
  p.fd = -1;  // now the relay's
  pending_.erase(pending_.begin() + static_cast<std::ptrdiff_t>(index));
  pending_count_ = static_cast<int>(pending_.size());
  relays_.push_back(std::move(r));
  relay_count_ = static_cast<int>(relays_.size());
  ++relayed_total_;
}

// Moves bytes from `from` into d and from d to `to`. False when the relay is finished
// (both directions closed) or broken.
bool HttpGate::pump(Relay& r, int from, int to, Direction& d, std::int64_t now_ms) {
  for (;;) {
    bool progress = false;
    if (!d.eof && d.end < d.buf.size()) {
      const ssize_t n = ::recv(from, d.buf.data() + d.end, d.buf.size() - d.end, 0);
      if (n > 0) {
        d.end += static_cast<std::size_t>(n);
        progress = true;
      } else if (n == 0) {
        d.eof = true;
      } else if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
        return false;
      }
    }
    if (d.begin < d.end) {
      const ssize_t n = ::send(to, d.buf.data() + d.begin, d.end - d.begin, MSG_NOSIGNAL);
      if (n > 0) {
        d.begin += static_cast<std::size_t>(n);
        if (d.begin == d.end) d.begin = d.end = 0;
        progress = true;
      } else if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
        return false;
      }
    }
    if (progress) r.last_progress_ms = now_ms;
    if (!progress) break;
  }
  return true;
}

void HttpGate::loop() {
  std::vector<pollfd> fds;
  fds.reserve(static_cast<std::size_t>(2 + config_.max_pending + 2 * config_.max_connections));
  while (running_.load()) {
    fds.clear();
    fds.push_back({wake_[0], POLLIN, 0});
    fds.push_back({listen_fd_, POLLIN, 0});
    for (const Pending& p : pending_) fds.push_back({p.fd, POLLIN, 0});
    for (const Relay& r : relays_) {
      const short client_events =
          static_cast<short>((!r.up.eof && r.up.end < r.up.buf.size() ? POLLIN : 0) |
                             (r.down.begin < r.down.end ? POLLOUT : 0));
      const short upstream_events =
          static_cast<short>((!r.down.eof && r.down.end < r.down.buf.size() ? POLLIN : 0) |
                             (r.up.begin < r.up.end ? POLLOUT : 0));
      fds.push_back({r.client, client_events, 0});
      fds.push_back({r.upstream, upstream_events, 0});
    }
    const int ready = ::poll(fds.data(), fds.size(), kPollMs);
    if (ready < 0 && errno != EINTR) break;
    if (!running_.load()) break;
    const std::int64_t now = nowMs();

    // Relays first (their poll entries follow the pending ones), back to front so that
    // closing one leaves the indices of those not yet visited alone.
    const std::size_t relay_base = 2 + pending_.size();
    for (std::size_t i = relays_.size(); i-- > 0;) {
      Relay& r = relays_[i];
      const short ce = fds[relay_base + 2 * i].revents;
      const short ue = fds[relay_base + 2 * i + 1].revents;
      bool alive = true;
      if (ce != 0 || ue != 0) {
        alive =
            pump(r, r.client, r.upstream, r.up, now) && pump(r, r.upstream, r.client, r.down, now);
      }
      // A client's half-close (shutdown(SHUT_WR) after its request) is not passed on:
      // the request is delimited by its head and Content-Length, and httplib drops the
      // reply to a peer it sees closing (found by tests/fuzz/fuzz_http.cpp). The relay
      // ends when the server closes after its reply.
      // The reply is complete and delivered: the server closed and nothing is left.
      const bool done = r.down.eof && r.down.begin == r.down.end;
      const bool stuck = (r.down.begin < r.down.end || r.up.begin < r.up.end) &&
                         now - r.last_progress_ms > config_.idle_timeout_ms;
      if (!alive || done || stuck || ((ce | ue) & (POLLERR | POLLNVAL)) != 0) closeRelay(i);
    }
    for (std::size_t i = pending_.size(); i-- > 0;)
      if ((fds[2 + i].revents & (POLLIN | POLLHUP | POLLERR)) != 0) readHead(i, now);
    // The deadline is for the whole head, however it trickles in.
    for (std::size_t i = pending_.size(); i-- > 0;) {
      if (now - pending_[i].accepted_ms > config_.header_timeout_ms) {
        ++timed_out_;
        reply(pending_[i].fd, "408 Request Timeout", "request head not complete in time\n");
        closePending(i);
      }
    }
    if ((fds[1].revents & POLLIN) != 0) acceptAll(now);
  }
}

}  // namespace tagtruth::firmware
