// In-memory links and a hand-driven clock, for testing what owns links without sockets
// or ttys (OutputSet: tests/unit/test_output_set_fakes.cpp).
//
// Each fake records what was sent, can be made to fail with any hal::LinkError kind the
// way the platform's links report it (the Status and errno of platform/linux/udp_link.cpp
// and serial_port.cpp), and can be handed data "from the other end", which wakes
// waitReadable() at once. They are thread-safe: an owner's second thread (the TIMESYNC
// responder) may use them while the test drives them.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "outputs/output_links.hpp"
#include "tagtruth/hal/clock.hpp"
#include "tagtruth/hal/datagram_link.hpp"
#include "tagtruth/hal/serial_link.hpp"

namespace tagtruth::testing {

using Bytes = std::vector<std::uint8_t>;

// What the platform's links return, and the errno they keep, for each kind of failure.
[[nodiscard]] hal::Status statusFor(hal::LinkError kind);
[[nodiscard]] int errnoFor(hal::LinkError kind);

// A hal::Clock that moves only when the test says so. The wall clock runs a fixed
// offset ahead of the monotonic one.
class FakeClock final : public hal::Clock {
 public:
  static constexpr std::int64_t kWallOffsetNs = 1'765'000'000'000'000'000;
  explicit FakeClock(std::int64_t start_ns = 1'000'000'000) : mono_(start_ns) {}
  [[nodiscard]] std::int64_t monotonicNs() const override { return mono_.load(); }
  [[nodiscard]] std::int64_t wallNs() const override { return mono_.load() + kWallOffsetNs; }
  void advance(std::int64_t ns) { mono_ += ns; }

 private:
  std::atomic<std::int64_t> mono_;
};

class FakeDatagramLink final : public hal::DatagramLink {
 public:
  // Faults, each until set back to LinkError::kNone.
  void failSends(hal::LinkError kind);    // every send() fails so
  void failReopens(hal::LinkError kind);  // every reopen() fails so and leaves the link closed
  // The next receive() reports this error (an ICMP error read before the next send).
  void failNextReceive(hal::LinkError kind);
  // A datagram from the destination: waitReadable() wakes, receive() takes it.
  void inject(Bytes datagram);

  [[nodiscard]] std::vector<Bytes> sent() const;  // the datagrams accepted, in order
  [[nodiscard]] std::size_t sentCount() const;
  [[nodiscard]] int sendCalls() const;    // accepted or failed
  [[nodiscard]] int reopenCalls() const;  // succeeded or failed
  [[nodiscard]] bool receiveErrorPending() const;
  // Waits until `count` datagrams were accepted in all; false on timeout.
  [[nodiscard]] bool waitForSent(std::size_t count, std::chrono::milliseconds timeout) const;

  [[nodiscard]] hal::Status send(std::span<const std::uint8_t> datagram) override;
  [[nodiscard]] hal::Status reopen() override;
  [[nodiscard]] hal::Status receive(std::span<std::uint8_t> buffer, std::size_t& received) override;
  [[nodiscard]] hal::Status waitReadable(int timeout_ms) override;
  [[nodiscard]] bool isOpen() const override;
  [[nodiscard]] hal::LinkError lastError() const override;
  [[nodiscard]] int lastErrno() const override;

 private:
  hal::Status failLocked(hal::LinkError kind);

  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  bool open_ = false;
  hal::LinkError send_fault_ = hal::LinkError::kNone;
  hal::LinkError reopen_fault_ = hal::LinkError::kNone;
  hal::LinkError receive_fault_ = hal::LinkError::kNone;
  hal::LinkError last_error_ = hal::LinkError::kNone;
  std::vector<Bytes> sent_;
  std::deque<Bytes> inbox_;
  int send_calls_ = 0;
  int reopen_calls_ = 0;
};

class FakeSerialLink final : public hal::SerialLink {
 public:
  void failWrites(hal::LinkError kind);   // every write() fails so (kWouldBlock: "full")
  void failReopens(hal::LinkError kind);  // every reopen() fails so and leaves it closed
  void failNextRead(hal::LinkError kind);
  // Bytes from the device: waitReadable() wakes, read() takes them.
  void inject(const Bytes& bytes);

  [[nodiscard]] std::vector<Bytes> writes() const;  // each accepted write(), in order
  [[nodiscard]] Bytes stream() const;               // all accepted bytes, as the wire saw them
  [[nodiscard]] int writeCalls() const;
  [[nodiscard]] int reopenCalls() const;
  [[nodiscard]] int flushCalls() const;
  [[nodiscard]] bool waitForWrites(std::size_t count, std::chrono::milliseconds timeout) const;

  [[nodiscard]] hal::Status write(std::span<const std::uint8_t> frame) override;
  [[nodiscard]] hal::Status flush() override;
  [[nodiscard]] hal::Status reopen() override;
  [[nodiscard]] hal::Status read(std::span<std::uint8_t> buffer, std::size_t& received) override;
  [[nodiscard]] hal::Status waitReadable(int timeout_ms) override;
  [[nodiscard]] bool isOpen() const override;
  [[nodiscard]] std::size_t pendingBytes() const override { return 0; }
  [[nodiscard]] hal::LinkError lastError() const override;
  [[nodiscard]] int lastErrno() const override;

 private:
  hal::Status failLocked(hal::LinkError kind);

  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  bool open_ = false;
  hal::LinkError write_fault_ = hal::LinkError::kNone;
  hal::LinkError reopen_fault_ = hal::LinkError::kNone;
  hal::LinkError read_fault_ = hal::LinkError::kNone;
  hal::LinkError last_error_ = hal::LinkError::kNone;
  std::vector<Bytes> writes_;
  std::deque<std::uint8_t> input_;
  int write_calls_ = 0;
  int reopen_calls_ = 0;
  int flush_calls_ = 0;
};

// The OutputLinks of the tests: hands out fakes and remembers what it was asked for.
// The fakes are owned by whoever took them (the OutputSet); the references this returns
// stay valid while that owner keeps them.
class FakeLinks final : public firmware::OutputLinks {
 public:
  struct UdpRequest {
    std::string destination;
    int default_port = 0;
  };

  // The link the next createUdp() / createSerial() hands out, to set up faults before
  // OutputSet::open() first opens it. Without one, a fresh fake.
  FakeDatagramLink& nextUdp();
  FakeSerialLink& nextSerial();
  // The i-th link handed out.
  [[nodiscard]] FakeDatagramLink& udp(std::size_t i) const { return *udp_.at(i); }
  [[nodiscard]] FakeSerialLink& serial(std::size_t i) const { return *serial_.at(i); }

  std::string reject_with;  // non-empty: create*() fail with this message
  bool multicast = false;   // what createUdp() says of the destination
  std::vector<UdpRequest> udp_requests;
  std::vector<std::size_t> serial_capacities;

  [[nodiscard]] firmware::UdpOutputLink createUdp(const firmware::OutputConfig& config,
                                                  std::string_view destination, int default_port,
                                                  std::string& error) override;
  [[nodiscard]] std::unique_ptr<hal::SerialLink> createSerial(const firmware::OutputConfig& config,
                                                              std::size_t tx_capacity,
                                                              std::string& error) override;

 private:
  std::unique_ptr<FakeDatagramLink> next_udp_;
  std::unique_ptr<FakeSerialLink> next_serial_;
  std::vector<FakeDatagramLink*> udp_;
  std::vector<FakeSerialLink*> serial_;
};

}  // namespace tagtruth::testing
