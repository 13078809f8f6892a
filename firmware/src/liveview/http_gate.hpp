// The live page's front door: owns the public listening socket, lets a connection through
// to the HTTP server only once its whole request head has arrived, and bounds what anyone
// on the network can hold open.
//
// cpp-httplib (Debian's 0.11) serves each connection on a pool thread that reads the head
// with a per-recv timeout, so a client sending one header line a second holds a thread for
// as long as it likes; a score of such clients (slow loris) leave none for /status.json,
// and stopping the server waits for them. The gate keeps every connection still sending
// its head in one poll() loop of its own, costing no server thread:
//   - a deadline for the whole head (header_timeout_ms from accept): late ones are closed;
//   - at most max_pending such half-open connections: the oldest is dropped for a new one;
//   - at most max_connections relayed at once: more get 503 and are closed;
//   - a head larger than max_head_bytes gets 431;
//   - a POST without Content-Length (or Transfer-Encoding) gets 411 at once.
// A complete head is relayed, with everything after it, to the HTTP server on a loopback
// port, and the reply back, through bounded buffers (a client that stops reading is
// dropped after idle_timeout_ms without progress). stop() closes every connection and
// returns within one poll period.
//
// One request per connection (the server is run without keep-alive), so each request
// passes the gate. The server sees 127.0.0.1 as the peer.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string>
#include <thread>
#include <vector>

namespace tagtruth::firmware {

struct HttpGateConfig {
  int header_timeout_ms = 3000;
  int max_pending = 64;
  int max_connections = 20;
  std::size_t max_head_bytes = 8192;
  int idle_timeout_ms = 2000;  // a relayed connection with data to deliver and no progress
};

struct HttpGateStats {
  std::uint64_t accepted = 0;
  std::uint64_t relayed = 0;
  std::uint64_t timed_out = 0;        // head not complete within header_timeout_ms
  std::uint64_t evicted = 0;          // dropped for a newer half-open connection
  std::uint64_t refused = 0;          // 503: max_connections relayed already
  std::uint64_t too_large = 0;        // 431
  std::uint64_t length_required = 0;  // 411: a POST without Content-Length
};

class HttpGate {
 public:
  HttpGate() = default;
  ~HttpGate();
  HttpGate(const HttpGate&) = delete;
  HttpGate& operator=(const HttpGate&) = delete;

  // Listens on bind_address:port (0: an ephemeral port, see port()) and relays to
  // 127.0.0.1:upstream_port. False with a message when the address cannot be bound.
  [[nodiscard]] bool start(const std::string& bind_address, int port, int upstream_port,
                           const HttpGateConfig& config, std::string& error);
  void stop();
  [[nodiscard]] int port() const { return port_; }
  // Connections still sending their head / relayed, now.
  [[nodiscard]] int pending() const { return pending_count_.load(); }
  [[nodiscard]] int relayed() const { return relay_count_.load(); }
  [[nodiscard]] HttpGateStats stats() const;

 private:
  struct Pending {
    int fd = -1;
    std::int64_t accepted_ms = 0;
    std::string head;
  };
  struct Direction {
    std::vector<char> buf;
    std::size_t begin = 0, end = 0;
    bool eof = false;  // the source end closed: shut the destination's write side when drained
  };
  struct Relay {
    int client = -1, upstream = -1;
    Direction up, down;  // client -> server, server -> client
    std::int64_t last_progress_ms = 0;
  };

  void loop();
  void acceptAll(std::int64_t now_ms);
  void readHead(std::size_t index, std::int64_t now_ms);
  bool pump(Relay& r, int from, int to, Direction& d, std::int64_t now_ms);
  void closePending(std::size_t index);
  void closeRelay(std::size_t index);

  HttpGateConfig config_;
  int listen_fd_ = -1;
  int wake_[2] = {-1, -1};
  int port_ = -1;
  int upstream_port_ = -1;
  std::vector<Pending> pending_;
  std::vector<Relay> relays_;
  std::atomic<int> pending_count_{0}, relay_count_{0};
  std::atomic<std::uint64_t> accepted_{0}, relayed_total_{0}, timed_out_{0}, evicted_{0},
      refused_{0}, too_large_{0}, length_required_{0};
  std::atomic<bool> running_{false};
  std::thread thread_;
};

}  // namespace tagtruth::firmware
