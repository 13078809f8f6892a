#include "liveview/frame_tap.hpp"

#include <cstring>

#include "tagtruth/posix/monotonic_ns.hpp"

namespace tagtruth::firmware {

using posix::monotonicNs;

FrameTap::FrameTap(int max_width, int max_height) : max_width_(max_width), max_height_(max_height) {
  for (TapFrame& s : slots_) s.pixels.resize(static_cast<std::size_t>(max_width) * max_height);
}

void FrameTap::offer(const hal::Frame& frame, const core::AttitudeSample& sample,
                     const core::DetectionSet& detections, const OverlayPose* pose,
                     const DetectorStatus* detector) {
  const std::int64_t now = monotonicNs();
  offered_.fetch_add(1, std::memory_order_relaxed);
  if (have_sequence_ && frame.sequence > last_sequence_ + 1)
    gaps_.fetch_add(frame.sequence - last_sequence_ - 1, std::memory_order_relaxed);
  have_sequence_ = true;
  last_sequence_ = frame.sequence;
  if ((sample.flags & core::kFlagOutlierRejected) != 0)
    outliers_.fetch_add(1, std::memory_order_relaxed);
  latency_ns_.store(now - frame.capture_time_ns, std::memory_order_relaxed);

  const bool requested = requested_.load(std::memory_order_acquire);
  if (!requested && now - last_copy_ns_ < interval_ns_.load(std::memory_order_relaxed)) return;
  if (requested) requested_.store(false, std::memory_order_relaxed);
  last_copy_ns_ = now;

  TapFrame& slot = slots_[back_];
  slot.width = frame.width;
  slot.height = frame.height;
  slot.has_pixels = (requested || want_pixels_.load(std::memory_order_relaxed)) &&
                    frame.pixels != nullptr && frame.width <= max_width_ &&
                    frame.height <= max_height_ && frame.width > 0 && frame.height > 0;
  if (slot.has_pixels) {
    if (frame.stride == frame.width) {
      std::memcpy(slot.pixels.data(), frame.pixels,
                  static_cast<std::size_t>(frame.width) * frame.height);
    } else {
      for (int y = 0; y < frame.height; ++y)
        std::memcpy(slot.pixels.data() + static_cast<long>(y) * frame.width,
                    frame.pixels + static_cast<long>(y) * frame.stride,
                    static_cast<std::size_t>(frame.width));
    }
  }
  slot.capture_time_ns = frame.capture_time_ns;
  slot.offer_time_ns = now;
  slot.sequence = frame.sequence;
  slot.sample = sample;
  slot.detections.count = detections.count;
  for (std::size_t i = 0; i < detections.count; ++i) slot.detections.items[i] = detections.items[i];
  slot.pose = pose != nullptr ? *pose : OverlayPose{};
  slot.detector = detector != nullptr ? *detector : DetectorStatus{};

  const std::uint32_t previous = middle_.exchange(back_ | kFresh, std::memory_order_acq_rel);
  back_ = previous & 3u;
  if ((previous & kFresh) != 0) overwritten_.fetch_add(1, std::memory_order_relaxed);
  copied_.fetch_add(1, std::memory_order_relaxed);
}

const TapFrame* FrameTap::takeLatest() {
  if ((middle_.load(std::memory_order_acquire) & kFresh) == 0) return nullptr;
  const std::uint32_t previous = middle_.exchange(front_, std::memory_order_acq_rel);
  front_ = previous & 3u;
  return &slots_[front_];
}

TapCounters FrameTap::counters() const {
  TapCounters c;
  c.offered = offered_.load(std::memory_order_relaxed);
  c.copied = copied_.load(std::memory_order_relaxed);
  c.overwritten = overwritten_.load(std::memory_order_relaxed);
  c.gaps = gaps_.load(std::memory_order_relaxed);
  c.outliers = outliers_.load(std::memory_order_relaxed);
  c.last_latency_ns = latency_ns_.load(std::memory_order_relaxed);
  return c;
}

}  // namespace tagtruth::firmware
