#include "fake_links.hpp"

#include <algorithm>
#include <cerrno>

namespace tagtruth::testing {

hal::Status statusFor(hal::LinkError kind) {
  switch (kind) {
    case hal::LinkError::kNone:
      return hal::Status::kOk;
    case hal::LinkError::kWouldBlock:
      return hal::Status::kWouldBlock;
    case hal::LinkError::kDeviceGone:
      return hal::Status::kDeviceLost;
    default:
      return hal::Status::kIoError;
  }
}

int errnoFor(hal::LinkError kind) {
  switch (kind) {
    case hal::LinkError::kNone:
      return 0;
    case hal::LinkError::kRefused:
      return ECONNREFUSED;
    case hal::LinkError::kUnreachable:
      return ENETUNREACH;
    case hal::LinkError::kWouldBlock:
      return EAGAIN;
    case hal::LinkError::kDeviceGone:
      return ENODEV;
    case hal::LinkError::kIo:
      return EIO;
    case hal::LinkError::kOther:
      return EPROTO;
    case hal::LinkError::kUnresolved:
      return 0;  // a resolver's error, not an errno
  }
  return 0;
}

// ---- FakeDatagramLink

void FakeDatagramLink::failSends(hal::LinkError kind) {
  const std::lock_guard<std::mutex> lock(mutex_);
  send_fault_ = kind;
}

void FakeDatagramLink::failReopens(hal::LinkError kind) {
  const std::lock_guard<std::mutex> lock(mutex_);
  reopen_fault_ = kind;
}

void FakeDatagramLink::failNextReceive(hal::LinkError kind) {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    receive_fault_ = kind;
  }
  changed_.notify_all();
}

void FakeDatagramLink::inject(Bytes datagram) {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    inbox_.push_back(std::move(datagram));
  }
  changed_.notify_all();
}

std::vector<Bytes> FakeDatagramLink::sent() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return sent_;
}

std::size_t FakeDatagramLink::sentCount() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return sent_.size();
}

int FakeDatagramLink::sendCalls() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return send_calls_;
}

int FakeDatagramLink::reopenCalls() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return reopen_calls_;
}

bool FakeDatagramLink::receiveErrorPending() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return receive_fault_ != hal::LinkError::kNone;
}

bool FakeDatagramLink::waitForSent(std::size_t count, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  return changed_.wait_for(lock, timeout, [&] { return sent_.size() >= count; });
}

hal::Status FakeDatagramLink::failLocked(hal::LinkError kind) {
  last_error_ = kind;
  return statusFor(kind);
}

hal::Status FakeDatagramLink::send(std::span<const std::uint8_t> datagram) {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    ++send_calls_;
    if (!open_) return failLocked(hal::LinkError::kDeviceGone);  // as UdpLink: EBADF
    if (send_fault_ != hal::LinkError::kNone) return failLocked(send_fault_);
    sent_.emplace_back(datagram.begin(), datagram.end());
  }
  changed_.notify_all();
  return hal::Status::kOk;
}

hal::Status FakeDatagramLink::reopen() {
  hal::Status st = hal::Status::kOk;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    ++reopen_calls_;
    open_ = reopen_fault_ == hal::LinkError::kNone;
    if (!open_) st = failLocked(reopen_fault_);
  }
  changed_.notify_all();
  return st;
}

hal::Status FakeDatagramLink::receive(std::span<std::uint8_t> buffer, std::size_t& received) {
  const std::lock_guard<std::mutex> lock(mutex_);
  received = 0;
  if (!open_) return hal::Status::kWouldBlock;  // as UdpLink on a closed socket
  if (receive_fault_ != hal::LinkError::kNone) {
    const hal::LinkError kind = receive_fault_;
    receive_fault_ = hal::LinkError::kNone;
    return failLocked(kind);
  }
  if (inbox_.empty()) return hal::Status::kWouldBlock;
  const Bytes& d = inbox_.front();
  received = d.size() < buffer.size() ? d.size() : buffer.size();  // cut, as recv()
  std::copy_n(d.begin(), received, buffer.begin());
  inbox_.pop_front();
  return hal::Status::kOk;
}

hal::Status FakeDatagramLink::waitReadable(int timeout_ms) {
  std::unique_lock<std::mutex> lock(mutex_);
  const bool ready = changed_.wait_for(lock, std::chrono::milliseconds(timeout_ms), [&] {
    return open_ && (!inbox_.empty() || receive_fault_ != hal::LinkError::kNone);
  });
  return ready ? hal::Status::kOk : hal::Status::kTimeout;
}

bool FakeDatagramLink::isOpen() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return open_;
}

hal::LinkError FakeDatagramLink::lastError() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_error_;
}

int FakeDatagramLink::lastErrno() const {
  return errnoFor(lastError());
}

// ---- FakeSerialLink

void FakeSerialLink::failWrites(hal::LinkError kind) {
  const std::lock_guard<std::mutex> lock(mutex_);
  write_fault_ = kind;
}

void FakeSerialLink::failReopens(hal::LinkError kind) {
  const std::lock_guard<std::mutex> lock(mutex_);
  reopen_fault_ = kind;
}

void FakeSerialLink::failNextRead(hal::LinkError kind) {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    read_fault_ = kind;
  }
  changed_.notify_all();
}

void FakeSerialLink::inject(const Bytes& bytes) {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    input_.insert(input_.end(), bytes.begin(), bytes.end());
  }
  changed_.notify_all();
}

std::vector<Bytes> FakeSerialLink::writes() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return writes_;
}

Bytes FakeSerialLink::stream() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  Bytes out;
  for (const Bytes& w : writes_) out.insert(out.end(), w.begin(), w.end());
  return out;
}

int FakeSerialLink::writeCalls() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return write_calls_;
}

int FakeSerialLink::reopenCalls() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return reopen_calls_;
}

int FakeSerialLink::flushCalls() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return flush_calls_;
}

bool FakeSerialLink::waitForWrites(std::size_t count, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  return changed_.wait_for(lock, timeout, [&] { return writes_.size() >= count; });
}

hal::Status FakeSerialLink::failLocked(hal::LinkError kind) {
  last_error_ = kind;
  return statusFor(kind);
}

hal::Status FakeSerialLink::write(std::span<const std::uint8_t> frame) {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    ++write_calls_;
    if (!open_) return failLocked(hal::LinkError::kDeviceGone);  // as SerialPort: EBADF
    if (write_fault_ != hal::LinkError::kNone) return failLocked(write_fault_);
    writes_.emplace_back(frame.begin(), frame.end());
  }
  changed_.notify_all();
  return hal::Status::kOk;
}

hal::Status FakeSerialLink::flush() {
  const std::lock_guard<std::mutex> lock(mutex_);
  ++flush_calls_;
  return open_ ? hal::Status::kOk : failLocked(hal::LinkError::kDeviceGone);
}

hal::Status FakeSerialLink::reopen() {
  hal::Status st = hal::Status::kOk;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    ++reopen_calls_;
    open_ = reopen_fault_ == hal::LinkError::kNone;
    if (!open_) st = failLocked(reopen_fault_);
  }
  changed_.notify_all();
  return st;
}

hal::Status FakeSerialLink::read(std::span<std::uint8_t> buffer, std::size_t& received) {
  const std::lock_guard<std::mutex> lock(mutex_);
  received = 0;
  if (!open_) return failLocked(hal::LinkError::kDeviceGone);
  if (read_fault_ != hal::LinkError::kNone) {
    const hal::LinkError kind = read_fault_;
    read_fault_ = hal::LinkError::kNone;
    return failLocked(kind);
  }
  while (received < buffer.size() && !input_.empty()) {
    buffer[received++] = input_.front();
    input_.pop_front();
  }
  return received > 0 ? hal::Status::kOk : hal::Status::kWouldBlock;
}

hal::Status FakeSerialLink::waitReadable(int timeout_ms) {
  std::unique_lock<std::mutex> lock(mutex_);
  const bool ready = changed_.wait_for(lock, std::chrono::milliseconds(timeout_ms), [&] {
    return open_ && (!input_.empty() || read_fault_ != hal::LinkError::kNone);
  });
  return ready ? hal::Status::kOk : hal::Status::kTimeout;
}

bool FakeSerialLink::isOpen() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return open_;
}

hal::LinkError FakeSerialLink::lastError() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_error_;
}

int FakeSerialLink::lastErrno() const {
  return errnoFor(lastError());
}

// ---- FakeLinks

FakeDatagramLink& FakeLinks::nextUdp() {
  if (!next_udp_) next_udp_ = std::make_unique<FakeDatagramLink>();
  return *next_udp_;
}

FakeSerialLink& FakeLinks::nextSerial() {
  if (!next_serial_) next_serial_ = std::make_unique<FakeSerialLink>();
  return *next_serial_;
}

firmware::UdpOutputLink FakeLinks::createUdp(const firmware::OutputConfig& config,
                                             std::string_view destination, int default_port,
                                             std::string& error) {
  (void)config;
  udp_requests.push_back({std::string(destination), default_port});
  firmware::UdpOutputLink out;
  if (!reject_with.empty()) {
    error = reject_with;
    return out;
  }
  (void)nextUdp();
  udp_.push_back(next_udp_.get());
  out.link = std::move(next_udp_);
  out.address = std::string(destination);
  out.multicast = multicast;
  return out;
}

std::unique_ptr<hal::SerialLink> FakeLinks::createSerial(const firmware::OutputConfig& config,
                                                         std::size_t tx_capacity,
                                                         std::string& error) {
  (void)config;
  serial_capacities.push_back(tx_capacity);
  if (!reject_with.empty()) {
    error = reject_with;
    return nullptr;
  }
  (void)nextSerial();
  serial_.push_back(next_serial_.get());
  return std::move(next_serial_);
}

}  // namespace tagtruth::testing
