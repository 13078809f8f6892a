#include "tagtruth/platform/sim/sim_camera.hpp"

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <thread>

namespace tagtruth::platform::sim {
namespace {

constexpr int kMaxPoolSize = 64;

std::uint64_t noiseSeed(std::uint32_t seed, std::uint64_t sequence, int mode) {
  return (static_cast<std::uint64_t>(seed) << 40) ^ (sequence * 0x2545f4914f6cdd1dULL) ^
         (static_cast<std::uint64_t>(mode + 1) << 32);
}

}  // namespace

SimCamera::SimCamera(const TestbedScenario& scenario, const SimCameraOptions& options)
    : scenario_(scenario), options_(options), renderer_(scenario.intrinsics, scenario.imaging) {
  if (!(scenario_.fps > 0.0)) scenario_.fps = 30.0;
  options_.pool_size = std::clamp(options_.pool_size, 1, kMaxPoolSize);
  scenario_.imaging.blur_subsamples =
      std::clamp(scenario_.imaging.blur_subsamples, 1, kMaxBlurSubsamples);
  family_ = tag36h11_create();
  for (std::size_t i = 0; i < scenario_.layout.size(); ++i) {
    if (!makeTagBitmap(*family_, scenario_.layout[i].id, testbed_bitmaps_[i]))
      setError("tag id %d is not in tag36h11: not drawn", scenario_.layout[i].id);
  }
  frame_bytes_ = renderer_.width() * renderer_.height();
  pool_.assign(static_cast<std::size_t>(frame_bytes_) * options_.pool_size, 0);
  lent_.assign(static_cast<std::size_t>(options_.pool_size), 0);
}

SimCamera::~SimCamera() {
  if (family_ != nullptr) tag36h11_destroy(family_);
}

std::int64_t SimCamera::monotonicNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

void SimCamera::setError(const char* fmt, ...) {
  va_list args;
  va_start(args, fmt);
  std::vsnprintf(last_error_.data(), last_error_.size(), fmt, args);
  va_end(args);
}

hal::Status SimCamera::start() {
  std::lock_guard<std::mutex> lock(mutex_);
  started_ = true;
  next_sequence_ = 0;
  start_ns_ = monotonicNs();
  return hal::Status::kOk;
}

void SimCamera::stop() {
  std::lock_guard<std::mutex> lock(mutex_);
  started_ = false;
}

double SimCamera::timeOfSequence(std::uint64_t seq) const {
  return static_cast<double>(seq) / scenario_.fps;
}

Truth SimCamera::truthAt(double t_s) const {
  return scenario_.motion.at(t_s);
}

Truth SimCamera::truthForSequence(std::uint64_t seq) const {
  return scenario_.motion.at(timeOfSequence(seq));
}

hal::Status SimCamera::acquire(hal::Frame& frame, int timeout_ms) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (!started_) {
    setError("simulated camera: acquire() before start()");
    return hal::Status::kInvalidArgument;
  }
  std::uint64_t seq = next_sequence_;
  if (options_.max_frames != 0 && seq >= options_.max_frames) return hal::Status::kEndOfStream;
  int slot = -1;
  for (int i = 0; i < options_.pool_size; ++i) {
    if (lent_[static_cast<std::size_t>(i)] == 0) {
      slot = i;
      break;
    }
  }
  if (slot < 0) {
    setError("simulated camera: all %d frame buffers are lent out; release one first",
             options_.pool_size);
    return hal::Status::kWouldBlock;
  }
  const double period_ns = 1e9 / scenario_.fps;
  std::int64_t capture_ns = std::llround(static_cast<double>(seq) * period_ns);
  if (options_.realtime) {
    // The newest slot that has come wins; earlier undelivered slots are the drops.
    const std::int64_t now = monotonicNs();
    const double elapsed = static_cast<double>(now - start_ns_);
    const auto due = static_cast<std::uint64_t>(std::max(0.0, std::floor(elapsed / period_ns)));
    if (due >= seq) {
      seq = due;
    } else {
      const std::int64_t slot_ns = start_ns_ + std::llround(static_cast<double>(seq) * period_ns);
      if (slot_ns - now > static_cast<std::int64_t>(timeout_ms) * 1000000) {
        lock.unlock();
        std::this_thread::sleep_for(std::chrono::milliseconds(std::max(0, timeout_ms)));
        return hal::Status::kTimeout;
      }
      lock.unlock();
      std::this_thread::sleep_until(
          std::chrono::steady_clock::time_point(std::chrono::nanoseconds(slot_ns)));
      lock.lock();
      if (!started_) return hal::Status::kInvalidArgument;
    }
    if (options_.max_frames != 0 && seq >= options_.max_frames) {
      stats_.dropped += options_.max_frames - next_sequence_;
      next_sequence_ = options_.max_frames;
      return hal::Status::kEndOfStream;
    }
    stats_.dropped += seq - next_sequence_;
    capture_ns = start_ns_ + std::llround(static_cast<double>(seq) * period_ns);
  }
  next_sequence_ = seq + 1;
  std::uint8_t* pixels = pool_.data() + static_cast<std::size_t>(slot) * frame_bytes_;
  renderLocked(seq, pixels, renderer_.width());
  lent_[static_cast<std::size_t>(slot)] = 1;
  ++stats_.delivered;
  frame = hal::Frame{};
  frame.pixels = pixels;
  frame.width = renderer_.width();
  frame.height = renderer_.height();
  frame.stride = renderer_.width();
  frame.format = hal::PixelFormat::kGrey8;
  frame.capture_time_ns = capture_ns;
  frame.sequence = seq;
  frame.buffer_index = slot;
  return hal::Status::kOk;
}

void SimCamera::release(const hal::Frame& frame) {
  std::lock_guard<std::mutex> lock(mutex_);
  const int i = frame.buffer_index;
  if (i < 0 || i >= options_.pool_size || lent_[static_cast<std::size_t>(i)] == 0 ||
      frame.pixels != pool_.data() + static_cast<std::size_t>(i) * frame_bytes_) {
    setError("simulated camera: release() of a frame that is not lent (buffer %d)", i);
    ++stats_.errors;
    return;
  }
  lent_[static_cast<std::size_t>(i)] = 0;
}

hal::CameraStats SimCamera::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

const char* SimCamera::lastError() const {
  return last_error_.data();
}

void SimCamera::showCalibrationPlate(int slot, const core::TagLayout& plate) {
  std::lock_guard<std::mutex> lock(mutex_);
  plate_ = plate;
  plate_slot_ = ((slot % kCalibrationSlots) + kCalibrationSlots) % kCalibrationSlots;
  for (std::size_t i = 0; i < plate_.size(); ++i) {
    if (!makeTagBitmap(*family_, plate_[i].id, plate_bitmaps_[i]))
      setError("plate tag id %d is not in tag36h11: not drawn", plate_[i].id);
  }
}

void SimCamera::showTestbed() {
  std::lock_guard<std::mutex> lock(mutex_);
  plate_slot_ = -1;
}

void SimCamera::renderFrame(std::uint64_t seq, std::uint8_t* pixels, int stride) {
  std::lock_guard<std::mutex> lock(mutex_);
  renderLocked(seq, pixels, stride);
}

void SimCamera::renderLocked(std::uint64_t seq, std::uint8_t* pixels, int stride) {
  const ImagingConfig& im = scenario_.imaging;
  const double t = timeOfSequence(seq);
  const double gain =
      im.lighting_period_s > 0.0
          ? 1.0 + im.lighting_amplitude * std::sin(2.0 * core::kPi * t / im.lighting_period_s)
          : 1.0;
  RenderPoses poses;
  if (plate_slot_ >= 0) {
    // The plate sits still in its slot: one pose; the plate's tags are printed 50 mm apart,
    // so they get their own one-cell white ring and no wider margin.
    poses.count = 1;
    poses.R_IX[0] = calibrationPlateAttitude(plate_slot_);
    renderer_.render(scenario_.R_IC, scenario_.p_I_camera, plate_, plate_bitmaps_.data(), poses,
                     1.0, gain, noiseSeed(im.seed, seq, plate_slot_), pixels, stride);
    return;
  }
  // Sub-exposure poses centred on t (the middle of the exposure).
  const int n = im.exposure_s > 0.0 ? im.blur_subsamples : 1;
  poses.count = n;
  poses.rolling = im.readout_s > 0.0;
  for (int k = 0; k < n; ++k) {
    const double tk = t + im.exposure_s * ((k + 0.5) / n - 0.5);
    poses.R_IX[static_cast<std::size_t>(k)] =
        core::rotationFromEuler321(scenario_.motion.at(tk).attitude);
    if (!poses.rolling) continue;
    // Rolling shutter: knot j sits at row j h / (knots - 1), exposed
    // readout_s (row / h - 0.5) after the frame's time.
    for (int j = 0; j < kRollingKnots; ++j) {
      const double row_fraction = static_cast<double>(j) / (kRollingKnots - 1);
      poses.R_IX_rows[static_cast<std::size_t>(k)][static_cast<std::size_t>(j)] =
          core::rotationFromEuler321(
              scenario_.motion.at(tk + im.readout_s * (row_fraction - 0.5)).attitude);
    }
  }
  renderer_.render(scenario_.R_IC, scenario_.p_I_camera, scenario_.layout, testbed_bitmaps_.data(),
                   poses, im.quiet_zone_cells, gain, noiseSeed(im.seed, seq, -1), pixels, stride);
}

}  // namespace tagtruth::platform::sim
