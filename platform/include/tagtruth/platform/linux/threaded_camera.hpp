// Runs any hal::Camera on its own capture thread and hands its frames to the processing
// thread through fixed-capacity lock-free SPSC queues (core::SpscQueue). Itself a
// hal::Camera, so the loop does not know whether capture is threaded.
//
// The threaded camera owns its inner camera. The inner camera is touched only by the capture thread
// (start() and stop() excepted, which run before the thread starts and after it ends), so cameras
// that are not thread-safe (SimCamera, ReplayCamera, V4l2Camera) can be wrapped. Released frames go
// back through a second queue; the capture thread returns them to the inner camera.
//
// When the processing thread falls behind, the newest frame wins: acquire() takes the
// latest queued frame and releases the older ones (counted in stats().dropped and in
// newestWinsDrops()). Statuses other than kOk and kTimeout from the inner camera
// (kDeviceLost, kSkipped, kEndOfStream, ...) are passed on in order, with lastError(),
// and are never dropped: when the queue is full the capture thread holds the status
// (and takes nothing more from the inner camera) until there is room. Frames arriving
// at a full queue are dropped (counted in stats().dropped).
//
// Waiting uses eventfds (poll with a timeout); nothing on the frame path allocates.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "tagtruth/core/realtime/spsc_queue.hpp"
#include "tagtruth/hal/camera.hpp"
#include "tagtruth/platform/linux/realtime.hpp"

namespace tagtruth::platform {

struct ThreadedCameraOptions {
  int inner_timeout_ms = 100;      // the capture thread's acquire() timeout
  RealtimeOptions capture_thread;  // priority / affinity for the capture thread
  // Called by start() with captureThreadReport() when capture_thread asked for something.
  std::function<void(const std::string& report)> on_capture_thread_report;
};

class ThreadedCamera final : public hal::Camera {
 public:
  static constexpr std::size_t kQueueCapacity = 8;  // >= the inner camera's buffer count

  explicit ThreadedCamera(std::unique_ptr<hal::Camera> inner, ThreadedCameraOptions options = {});
  ~ThreadedCamera() override;
  ThreadedCamera(const ThreadedCamera&) = delete;
  ThreadedCamera& operator=(const ThreadedCamera&) = delete;

  // Starts the inner camera on the calling thread (its errors come back here), then the
  // capture thread.
  [[nodiscard]] hal::Status start() override;
  // Stops the thread, gives every queued frame back, stops the inner camera. Frames the
  // caller still holds must be released first.
  void stop() override;
  [[nodiscard]] hal::Status acquire(hal::Frame& frame, int timeout_ms) override;
  void release(const hal::Frame& frame) override;
  [[nodiscard]] hal::CameraStats stats() const override;
  [[nodiscard]] const char* lastError() const override;

  // The wrapped camera. Touch it only while capture is stopped.
  [[nodiscard]] hal::Camera& inner() { return *inner_; }

  [[nodiscard]] std::uint64_t newestWinsDrops() const {
    return newest_wins_drops_.load(std::memory_order_relaxed);
  }
  // What applying options.capture_thread on the capture thread said (empty if nothing
  // was asked); valid after start().
  [[nodiscard]] std::string captureThreadReport() const;

 private:
  struct Item {
    hal::Status status = hal::Status::kOk;
    hal::Frame frame{};
    std::array<char, 160> error{};  // the inner camera's lastError() for non-kOk items
  };

  void captureLoop();
  void drainReturns();
  void wait(int fd, int timeout_ms);
  static void signal(int fd);

  std::unique_ptr<hal::Camera> inner_;
  ThreadedCameraOptions options_;
  core::SpscQueue<Item, kQueueCapacity> frames_;             // capture -> processing
  core::SpscQueue<hal::Frame, 2 * kQueueCapacity> returns_;  // processing -> capture
  int frames_event_ = -1;   // eventfd: a frame or status was queued
  int returns_event_ = -1;  // eventfd: a frame was released, or stop
  std::thread thread_;
  std::atomic<bool> running_{false};
  bool started_ = false;
  bool has_pending_ = false;  // a status that arrived behind the frame just returned
  Item pending_{};

  std::uint64_t delivered_ = 0;  // processing thread only
  std::atomic<std::uint64_t> newest_wins_drops_{0};
  std::atomic<std::uint64_t> overflow_drops_{0};
  std::atomic<std::uint64_t> inner_dropped_{0};
  std::atomic<std::uint64_t> inner_errors_{0};

  std::array<char, 160> error_{};  // processing thread: the last status item's text
  std::atomic<bool> thread_ready_{false};
  std::string thread_report_;  // written by the capture thread before thread_ready_
};

}  // namespace tagtruth::platform
