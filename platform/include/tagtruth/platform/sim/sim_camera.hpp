// The simulated camera: a hal::Camera that renders the testbed of a TestbedScenario as the
// camera would see it and knows the ground truth (ArduPilot's SITL idea: the whole
// firmware runs on the host against a simulated platform).
//
// Frames come from a fixed pool allocated at construction; acquire() renders the next
// frame into a free buffer and lends it, release() takes it back. Nothing allocates per
// frame. Time: frame `sequence` is exposed around t = sequence / fps (the middle of the
// exposure). capture_time_ns is that simulated time when !realtime, and the monotonic
// clock's time of the frame's slot when realtime.
#pragma once

#include <array>
#include <cstdint>
#include <mutex>
#include <vector>

#include "tagtruth/core/vision/tag_layout.hpp"
#include "tagtruth/hal/camera.hpp"
#include "tagtruth/platform/sim/motion_profile.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/tag_renderer.hpp"

namespace tagtruth::platform::sim {

struct SimCameraOptions {
  // Pace frames at fps on the monotonic clock. A frame exists at each slot
  // start + sequence / fps; acquire() lends the newest frame whose slot has come, so when
  // the consumer falls behind the skipped sequence numbers are the drops.
  bool realtime = false;
  std::uint64_t max_frames = 0;  // 0 = unlimited; else kEndOfStream from sequence max_frames on
  int pool_size = 3;             // frame buffers lent at once
};

class SimCamera final : public hal::Camera {
 public:
  SimCamera(const TestbedScenario& scenario, const SimCameraOptions& options);
  ~SimCamera() override;
  SimCamera(const SimCamera&) = delete;
  SimCamera& operator=(const SimCamera&) = delete;

  [[nodiscard]] hal::Status start() override;
  void stop() override;
  // kOk with a lent frame; kEndOfStream after max_frames; kWouldBlock (and lastError())
  // when all pool_size buffers are lent; kTimeout (realtime) when no slot came in time;
  // kInvalidArgument when not started.
  [[nodiscard]] hal::Status acquire(hal::Frame& frame, int timeout_ms) override;
  void release(const hal::Frame& frame) override;
  [[nodiscard]] hal::CameraStats stats() const override;
  [[nodiscard]] const char* lastError() const override;

  // Ground truth of the testbed (the motion profile), also while the plate is shown.
  [[nodiscard]] Truth truthAt(double t_s) const;
  [[nodiscard]] Truth truthForSequence(std::uint64_t seq) const;
  [[nodiscard]] double timeOfSequence(std::uint64_t seq) const;

  // Calibration mode: instead of the testbed, show the plate seated in tower slot k
  // (R_IP = calibrationPlateAttitude(k), static). The plate's tags are drawn with their
  // ring of white only, as printed on the plate.
  void showCalibrationPlate(int slot, const core::TagLayout& plate);
  void showTestbed();

  [[nodiscard]] const TestbedScenario& scenario() const { return scenario_; }

  // Renders frame `seq` of the current mode into caller memory (width x height, stride),
  // outside the pool: for benchmarks, tests and writing recordings.
  void renderFrame(std::uint64_t seq, std::uint8_t* pixels, int stride);

 private:
  void renderLocked(std::uint64_t seq, std::uint8_t* pixels, int stride);
  void setError(const char* fmt, ...);
  [[nodiscard]] static std::int64_t monotonicNs();

  TestbedScenario scenario_;
  SimCameraOptions options_;
  TagRenderer renderer_;
  apriltag_family* family_ = nullptr;

  std::array<TagBitmap, core::kMaxTags> testbed_bitmaps_{};
  std::array<TagBitmap, core::kMaxTags> plate_bitmaps_{};
  core::TagLayout plate_;
  int plate_slot_ = -1;  // -1 = showing the testbed

  std::vector<std::uint8_t> pool_;
  std::vector<std::uint8_t> lent_;
  int frame_bytes_ = 0;

  mutable std::mutex mutex_;
  bool started_ = false;
  std::uint64_t next_sequence_ = 0;
  std::int64_t start_ns_ = 0;
  hal::CameraStats stats_;
  std::array<char, 192> last_error_{};
};

}  // namespace tagtruth::platform::sim
