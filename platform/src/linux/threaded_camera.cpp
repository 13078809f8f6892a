#include "tagtruth/platform/linux/threaded_camera.hpp"

#include <poll.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <utility>

#include "tagtruth/posix/monotonic_ns.hpp"

namespace tagtruth::platform {

ThreadedCamera::ThreadedCamera(std::unique_ptr<hal::Camera> inner, ThreadedCameraOptions options)
    : inner_(std::move(inner)), options_(std::move(options)) {
  frames_event_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  returns_event_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
}

ThreadedCamera::~ThreadedCamera() {
  stop();
  if (frames_event_ >= 0) ::close(frames_event_);
  if (returns_event_ >= 0) ::close(returns_event_);
}

void ThreadedCamera::signal(int fd) {
  const std::uint64_t one = 1;
  // Non-blocking: when the counter is already non-zero the waiter wakes anyway.
  [[maybe_unused]] const ssize_t n = ::write(fd, &one, sizeof(one));
}

void ThreadedCamera::wait(int fd, int timeout_ms) {
  pollfd p{fd, POLLIN, 0};
  if (::poll(&p, 1, timeout_ms) > 0) {
    std::uint64_t v = 0;
    [[maybe_unused]] const ssize_t n = ::read(fd, &v, sizeof(v));
  }
}

hal::Status ThreadedCamera::start() {
  if (started_) return hal::Status::kOk;
  if (frames_event_ < 0 || returns_event_ < 0) {
    std::snprintf(error_.data(), error_.size(), "threaded camera: eventfd failed");
    return hal::Status::kIoError;
  }
  const hal::Status s = inner_->start();
  if (s != hal::Status::kOk) {
    std::snprintf(error_.data(), error_.size(), "%s", inner_->lastError());
    return s;
  }
  has_pending_ = false;
  delivered_ = 0;
  thread_ready_.store(false);
  running_.store(true);
  thread_ = std::thread([this] { captureLoop(); });
  while (!thread_ready_.load(std::memory_order_acquire)) std::this_thread::yield();
  started_ = true;
  if (options_.on_capture_thread_report && !thread_report_.empty())
    options_.on_capture_thread_report(thread_report_);
  return hal::Status::kOk;
}

void ThreadedCamera::stop() {
  if (!started_) return;
  running_.store(false);
  signal(returns_event_);
  if (thread_.joinable()) thread_.join();
  // Single-threaded again: everything in flight goes back to the inner camera.
  drainReturns();
  Item it;
  while (frames_.pop(it))
    if (it.status == hal::Status::kOk) inner_->release(it.frame);
  has_pending_ = false;
  inner_->stop();
  started_ = false;
}

std::string ThreadedCamera::captureThreadReport() const {
  return thread_report_;
}

void ThreadedCamera::drainReturns() {
  hal::Frame f;
  while (returns_.pop(f)) inner_->release(f);
}

void ThreadedCamera::captureLoop() {
  const RealtimeOptions& rt = options_.capture_thread;
  if (rt.fifo_priority != 0 || rt.cpu >= 0 || rt.lock_memory) {
    std::string report;
    (void)applyRealtime(rt, report);
    thread_report_ = "capture thread: " + report;
  }
  thread_ready_.store(true, std::memory_order_release);

  bool ended = false;
  // A status waiting for room in the queue. Frames may be dropped when the queue is full
  // (the newest wins anyway), statuses never: a lost kDeviceLost or kEndOfStream would
  // leave the loop waiting for frames that do not come. Nothing is taken from the inner
  // camera while one waits, so the order stays as the inner camera gave it.
  Item status_item;
  bool status_waiting = false;
  while (running_.load(std::memory_order_relaxed)) {
    drainReturns();
    if (status_waiting) {
      if (!frames_.push(status_item)) {
        wait(returns_event_, options_.inner_timeout_ms);  // acquire() signals when it pops one
        continue;
      }
      status_waiting = false;
      signal(frames_event_);
      const hal::Status s = status_item.status;
      if (s == hal::Status::kEndOfStream) ended = true;
      // Statuses that come back at once (bad state) must not spin the thread.
      if (s == hal::Status::kIoError || s == hal::Status::kInvalidArgument ||
          s == hal::Status::kNotSupported) {
        wait(returns_event_, options_.inner_timeout_ms);
        continue;
      }
    }
    if (ended) {
      wait(returns_event_, options_.inner_timeout_ms);
      continue;
    }
    Item it;
    const hal::Status s = inner_->acquire(it.frame, options_.inner_timeout_ms);
    const hal::CameraStats st = inner_->stats();
    inner_dropped_.store(st.dropped, std::memory_order_relaxed);
    inner_errors_.store(st.errors, std::memory_order_relaxed);
    switch (s) {
      case hal::Status::kOk:
        if (!frames_.push(it)) {
          // The queue is full (of statuses, or the inner camera lends more frames than
          // it holds): this frame is dropped.
          inner_->release(it.frame);
          overflow_drops_.fetch_add(1, std::memory_order_relaxed);
        } else {
          signal(frames_event_);
        }
        break;
      case hal::Status::kTimeout:
        break;
      case hal::Status::kWouldBlock:
        // Every buffer is out: wait for the processing thread to give one back.
        wait(returns_event_, options_.inner_timeout_ms);
        break;
      default:
        status_item.status = s;
        status_item.frame = hal::Frame{};
        std::snprintf(status_item.error.data(), status_item.error.size(), "%s",
                      inner_->lastError());
        status_waiting = true;  // pushed at the top of the loop
        break;
    }
  }
}

hal::Status ThreadedCamera::acquire(hal::Frame& frame, int timeout_ms) {
  if (!started_) {
    std::snprintf(error_.data(), error_.size(), "threaded camera: acquire() before start()");
    return hal::Status::kInvalidArgument;
  }
  const std::int64_t deadline =
      posix::monotonicNs() + static_cast<std::int64_t>(timeout_ms < 0 ? 0 : timeout_ms) * 1000000LL;
  for (;;) {
    if (has_pending_) {
      has_pending_ = false;
      std::memcpy(error_.data(), pending_.error.data(), error_.size());
      return pending_.status;
    }
    bool have_frame = false;
    Item latest;
    Item it;
    while (frames_.pop(it)) {
      if (it.status != hal::Status::kOk) {
        signal(returns_event_);  // room for a status the capture thread may hold back
        if (!have_frame) {
          std::memcpy(error_.data(), it.error.data(), error_.size());
          return it.status;
        }
        pending_ = it;  // after the frame we return now
        has_pending_ = true;
        break;
      }
      if (have_frame) {
        // Newest wins: the older frame goes back unprocessed.
        release(latest.frame);
        newest_wins_drops_.fetch_add(1, std::memory_order_relaxed);
      }
      latest = it;
      have_frame = true;
    }
    if (have_frame) {
      frame = latest.frame;
      ++delivered_;
      return hal::Status::kOk;
    }
    const std::int64_t left_ns = deadline - posix::monotonicNs();
    if (left_ns <= 0) {
      std::snprintf(error_.data(), error_.size(), "no frame within %d ms", timeout_ms);
      return hal::Status::kTimeout;
    }
    wait(frames_event_, static_cast<int>((left_ns + 999999) / 1000000));
  }
}

void ThreadedCamera::release(const hal::Frame& frame) {
  if (!started_) {
    inner_->release(frame);
    return;
  }
  // The return queue holds more than can be in flight; spin only if that was violated.
  while (!returns_.push(frame)) std::this_thread::yield();
  signal(returns_event_);
}

hal::CameraStats ThreadedCamera::stats() const {
  hal::CameraStats s;
  s.delivered = delivered_;
  s.dropped = inner_dropped_.load(std::memory_order_relaxed) +
              newest_wins_drops_.load(std::memory_order_relaxed) +
              overflow_drops_.load(std::memory_order_relaxed);
  s.errors = inner_errors_.load(std::memory_order_relaxed);
  return s;
}

const char* ThreadedCamera::lastError() const {
  return error_.data();
}

}  // namespace tagtruth::platform
