// FrameTap: how the loop hands frames to the live view without ever waiting.
//
// The loop calls offer() for every processed frame. offer() copies the frame (pixels,
// sample, detections, pose) only when the consumer wants one — at most once per
// configured interval, or at once after requestFrame() (a photo) — into the back slot of
// a triple buffer (three slots allocated at construction) and publishes it with one
// atomic exchange. No lock, no allocation, no waiting: a slow consumer only means a
// newer frame replaces an unread one (counted as overwritten).
//
// It also keeps the counters the read-outs need, measured where the loop is: frames
// offered (the loop's frame rate), sequence gaps (drops), outliers, capture-to-offer
// latency.
#pragma once

#include <atomic>
#include <cstdint>
#include <vector>

#include "recording/overlay.hpp"
#include "tagtruth/core/estimation/attitude_sample.hpp"
#include "tagtruth/core/vision/tag_detection.hpp"
#include "tagtruth/hal/camera.hpp"

namespace tagtruth::firmware {

// The detector's state for the read-outs (tracking/tag_tracker.hpp): fixed size, copied
// with the frame.
struct DetectorStatus {
  const char* tracking = "";  // trackingStateName(): "tracked", "searching", "lost"
  int tags_tracked = 0;       // tags found where the filter predicted them
  bool full_search = false;   // a full-frame search ran for this frame
  double decimate = 0.0;      // the full-frame search's decimation
  bool tags_too_small = false;
  char tag_size[512] = "";  // describeTagSize(): decimation choice and any warning
};

struct TapFrame {
  std::vector<std::uint8_t> pixels;  // packed, width x height
  int width = 0;
  int height = 0;
  bool has_pixels = false;
  std::int64_t capture_time_ns = 0;
  std::int64_t offer_time_ns = 0;  // CLOCK_MONOTONIC when offered
  std::uint64_t sequence = 0;
  core::AttitudeSample sample;
  core::DetectionSet detections;
  OverlayPose pose;
  DetectorStatus detector;
};

struct TapCounters {
  std::uint64_t offered = 0;         // every offer() call
  std::uint64_t copied = 0;          // frames published to the consumer
  std::uint64_t overwritten = 0;     // published but replaced before the consumer took them
  std::uint64_t gaps = 0;            // frames missing in the sequence numbers (camera drops)
  std::uint64_t outliers = 0;        // samples flagged kFlagOutlierRejected
  std::int64_t last_latency_ns = 0;  // capture to offer, of the last offered frame
};

class FrameTap {
 public:
  // Frames larger than max_width x max_height are published without pixels.
  FrameTap(int max_width, int max_height);

  // ---- loop thread ----
  void offer(const hal::Frame& frame, const core::AttitudeSample& sample,
             const core::DetectionSet& detections, const OverlayPose* pose = nullptr,
             const DetectorStatus* detector = nullptr);

  // ---- any thread ----
  // Minimum time between copies (0: every frame).
  void setInterval(std::int64_t interval_ns) {
    interval_ns_.store(interval_ns, std::memory_order_relaxed);
  }
  // Copy pixels at all (false: only sample and detections, for the read-outs).
  void setWantPixels(bool want) { want_pixels_.store(want, std::memory_order_relaxed); }
  // The next offer copies regardless of the interval (a photo was asked for).
  void requestFrame() { requested_.store(true, std::memory_order_release); }
  [[nodiscard]] TapCounters counters() const;

  // ---- the one consumer thread ----
  // The newest published frame not yet taken, or nullptr. Valid until the next call.
  [[nodiscard]] const TapFrame* takeLatest();

 private:
  static constexpr std::uint32_t kFresh = 4;  // "middle slot holds an unread frame" bit

  const int max_width_, max_height_;
  TapFrame slots_[3];
  std::uint32_t back_ = 0;                // producer's slot
  std::atomic<std::uint32_t> middle_{1};  // slot index | kFresh
  std::uint32_t front_ = 2;               // consumer's slot

  std::atomic<std::int64_t> interval_ns_{100'000'000};
  std::atomic<bool> want_pixels_{true};
  std::atomic<bool> requested_{false};
  std::int64_t last_copy_ns_ = INT64_MIN / 2;  // producer only; the first offer copies
  bool have_sequence_ = false;
  std::uint64_t last_sequence_ = 0;

  std::atomic<std::uint64_t> offered_{0}, copied_{0}, overwritten_{0}, gaps_{0}, outliers_{0};
  std::atomic<std::int64_t> latency_ns_{0};
};

}  // namespace tagtruth::firmware
