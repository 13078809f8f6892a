// The composition root: the one place in firmware/ that knows the platform's classes
// (DESIGN.md, layers). From the parsed configuration it builds every platform object:
// the camera (simulator, V4L2, libcamera or replay, on its own capture thread where
// [camera] threaded says so), the clock, the calibration store's flash, the real-time
// scheduling, and the platform services a command needs (listing the cameras, decoding
// a still image). The rest of the program gets HAL interfaces
// (hal/include/tagtruth/hal/*.hpp) and plain values from here.
//
// Sources: app/system.cpp (the loop's parts, the clock, real time, services),
// app/system_camera.cpp (the camera), app/system_config.cpp (what the configuration
// means on this platform: simulator presets, formats, addresses), app/system_flash.cpp
// (the calibration store's flash), app/system_devices.hpp (camera listing, for tests).
// Nothing else in firmware/ includes a tagtruth/platform header.
#pragma once

#include <cstdint>
#include <cstdio>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"
#include "tagtruth/hal/camera.hpp"
#include "tagtruth/hal/clock.hpp"

namespace tagtruth::platform::sim {
struct TestbedScenario;
class SimCamera;
}  // namespace tagtruth::platform::sim

namespace tagtruth::firmware {

// --- What the configuration means on this platform ---------------------------------

// The simulated testbed the config describes: the preset, with every explicit [camera]
// value and the [[tags]] layout (when given) applied. Only for SourceKind::kSim.
[[nodiscard]] platform::sim::TestbedScenario simScenario(const Config& config);

// The intrinsics of the configured camera: the sim preset's (source = "sim") or the
// library defaults, overridden by explicit [camera] values. Which intrinsics a command
// uses (this, an imported file or the calibration store) is chooseIntrinsics()'s
// business (calibration/calibration_resolve.hpp).
[[nodiscard]] core::CameraIntrinsics cameraIntrinsics(const Config& config);
// [camera] fps, else the sim preset's (source = "sim"), else 30.
[[nodiscard]] double cameraFps(const Config& config);
// The tag layout the pipeline uses: [[tags]], else the sim preset's own.
[[nodiscard]] core::TagLayout tagLayout(const Config& config);
// What chooseIntrinsics() and resolveCalibration() take from the simulator: its camera
// and its camera placement R_IC when source = "sim", nothing otherwise.
[[nodiscard]] std::optional<core::CameraIntrinsics> simulatorIntrinsics(const Config& config);
[[nodiscard]] std::optional<core::Mat3> simulatorCameraPlacement(const Config& config);

// --- The camera ----------------------------------------------------------------------

struct CameraFactoryOptions {
  bool realtime = true;          // sim: pace frames on the monotonic clock
  std::uint64_t max_frames = 0;  // sim: end of stream after this many (0 = unlimited)
  std::string replay_directory;  // non-empty: replay this folder whatever the source says
};

// The simulator's calibration slots: placement k of the plate is yawed 60 k degrees.
inline constexpr int kSimCalibrationSlots = 6;

struct CameraHandle {
  std::unique_ptr<hal::Camera> camera;
  // Set when the camera is the simulator (empty otherwise): seats the configured
  // calibration plate ([[calibration.plate]]) in slot 0..kSimCalibrationSlots-1 in place
  // of the testbed, for the frames that follow. This is what `tagtruth calibrate` calls
  // once the plate "has been put" in a placement. Call it only while the camera is not
  // on a capture thread (makeCamera never threads with options.realtime false).
  std::function<void(int slot)> seat_calibration_plate;
  std::string description;  // for the start-up banner
};

// nullptr camera with a one-line message on failure (missing folder, bad pixel format,
// a source this build lacks). `run` threads capture when [camera] threaded says so
// (default: V4L2 only); replay and options.realtime false never do (deterministic).
[[nodiscard]] CameraHandle makeCamera(const Config& config, const CameraFactoryOptions& options,
                                      std::string& error);

// --- The loop's parts (`run`, `replay`) -------------------------------------------

struct RunSetup {
  bool realtime = true;
  std::uint64_t max_frames = 0;
  std::string replay_directory;  // replay: this folder, whatever [camera] source says
  bool camera_frame = false;     // --camera-frame
  std::string csv_path;
};

// Fills the parts from a configuration: the camera (makeCamera), the intrinsics
// (chooseIntrinsics: [camera] values, the simulator's, the store's record, the defaults),
// the layout, R_IC (resolveCalibration). banner receives a few lines saying what was
// chosen.
[[nodiscard]] bool makePipelineParts(const Config& config, const RunSetup& setup,
                                     PipelineParts& parts, std::string& banner, std::string& error);

// --- Platform services ------------------------------------------------------------

// [realtime] fifo_priority, lock_memory, cpu for the calling thread (the loop's; the
// capture thread inherits it and then applies capture_priority / capture_cpu itself).
// Says on `out` what applied; failures are reported, never fatal. Nothing asked: silent.
void applyLoopRealtime(const RealtimeConfig& realtime, std::FILE* out);

// A PGM, PNG or JPEG still image as 8-bit grey (the replay camera's decoder); images
// over max_pixels are refused by their header. false with a one-line message.
[[nodiscard]] bool decodeGreyImage(const std::string& path, std::vector<std::uint8_t>& pixels,
                                   int& width, int& height, std::string& error,
                                   std::int64_t max_pixels);

// The /dev/video* devices of this machine.
[[nodiscard]] std::vector<std::string> videoDevices();
// `tagtruth cameras`: each V4L2 device with its formats, sizes, rates and controls, and
// (libcamera true, when built with it) libcamera's cameras. Returns the exit code.
int listCameras(const std::vector<std::string>& paths, bool libcamera, std::FILE* out);

// --- What a running command holds -------------------------------------------------

// The platform objects of one command run, built from its configuration and owned here.
class System {
 public:
  explicit System(const Config& config);
  ~System();
  System(const System&) = delete;
  System& operator=(const System&) = delete;

  [[nodiscard]] const Config& config() const { return config_; }
  // The system clock (CLOCK_MONOTONIC, CLOCK_REALTIME).
  [[nodiscard]] hal::Clock& clock() { return *clock_; }
  // makePipelineParts for this configuration.
  [[nodiscard]] bool pipelineParts(const RunSetup& setup, PipelineParts& parts, std::string& banner,
                                   std::string& error) const {
    return makePipelineParts(config_, setup, parts, banner, error);
  }
  // applyLoopRealtime for this configuration's [realtime].
  void applyLoopRealtime(std::FILE* out) const;

 private:
  const Config& config_;
  std::unique_ptr<hal::Clock> clock_;
};

}  // namespace tagtruth::firmware
