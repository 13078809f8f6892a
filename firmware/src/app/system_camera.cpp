// The composition root's camera part (app/system.hpp).
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <utility>

#include "app/system.hpp"
#include "app/system_devices.hpp"
#include "tagtruth/platform/linux/threaded_camera.hpp"
#include "tagtruth/platform/linux/v4l2_camera.hpp"
#include "tagtruth/platform/replay/replay_camera.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"
#ifdef TAGTRUTH_HAVE_LIBCAMERA
#include "tagtruth/platform/libcamera/libcamera_camera.hpp"
#endif

namespace tagtruth::firmware {

static_assert(kSimCalibrationSlots == platform::sim::kCalibrationSlots);

namespace {

// `run` threads capture when [camera] threaded says so (default: V4L2 only); `replay`
// and `calibrate` (not real time) never do, so they stay deterministic.
void maybeThread(const Config& config, const CameraFactoryOptions& options, CameraHandle& h) {
  const bool want = config.camera.threaded.value_or(config.camera.kind == SourceKind::kV4l2);
  if (!want || !options.realtime || !options.replay_directory.empty() || !h.camera) return;
  platform::ThreadedCameraOptions o;
  o.capture_thread = toRealtimeOptions(config.realtime.capture);
  o.on_capture_thread_report = [](const std::string& report) {
    std::printf("%s\n", report.c_str());
  };
  h.camera = std::make_unique<platform::ThreadedCamera>(std::move(h.camera), std::move(o));
  h.description += ", capture on its own thread";
}

}  // namespace

CameraHandle makeCamera(const Config& config, const CameraFactoryOptions& options,
                        std::string& error) {
  CameraHandle h;
  const core::CameraIntrinsics K = cameraIntrinsics(config);
  const bool replay =
      !options.replay_directory.empty() || config.camera.kind == SourceKind::kReplay;
  if (replay) {
    platform::ReplayCameraOptions o;
    o.directory =
        options.replay_directory.empty() ? config.camera.location : options.replay_directory;
    o.fps = cameraFps(config);
    o.max_pixels = config.camera.max_pixels;
    // The intrinsics belong to one image size: frames of another size are skipped.
    if (config.camera.width || config.camera.height || config.camera.kind == SourceKind::kSim) {
      o.width = K.width;
      o.height = K.height;
    }
    std::unique_ptr<platform::ReplayCamera> cam = platform::ReplayCamera::open(o, error);
    if (!cam) return h;
    h.description =
        "replay of " + o.directory + " (" + std::to_string(cam->itemCount()) + " files, " +
        std::to_string(cam->width()) + "x" + std::to_string(cam->height()) +
        (cam->hasTimestamps() ? ", timestamps.csv)"
                              : ", no timestamps.csv: " + std::to_string(o.fps) + " fps)");
    h.camera = std::move(cam);
    return h;
  }
  switch (config.camera.kind) {
    case SourceKind::kSim: {
      platform::sim::SimCameraOptions o;
      o.realtime = options.realtime;
      o.max_frames = options.max_frames;
      const platform::sim::TestbedScenario s = simScenario(config);
      auto cam = std::make_unique<platform::sim::SimCamera>(s, o);
      h.seat_calibration_plate = [sim = cam.get(), plate = config.calibration.plate](int slot) {
        sim->showCalibrationPlate(slot, plate);
      };
      char text[160];
      std::snprintf(text, sizeof(text), "simulated testbed (preset \"%s\", %dx%d, %.4g fps%s)",
                    config.camera.preset.c_str(), s.intrinsics.width, s.intrinsics.height, s.fps,
                    options.realtime ? ", real time" : ", as fast as possible");
      h.description = text;
      h.camera = std::move(cam);
      maybeThread(config, options, h);
      return h;
    }
    case SourceKind::kV4l2: {
      platform::V4l2CameraOptions o;
      o.device = config.camera.location;
      o.width = K.width;
      o.height = K.height;
      o.fps = cameraFps(config);
      if (!platform::parseV4l2PixelFormat(config.camera.pixel_format, o.format)) {
        error = "[camera] pixel_format \"" + config.camera.pixel_format + "\" is not known";
        return h;
      }
      o.focus_absolute = config.camera.focus_absolute.value_or(-1);
      o.exposure_100us = config.camera.exposure_100us.value_or(-1);
      o.readout_s = config.camera.readout_s;
      o.gain = config.camera.gain.value_or(-1);
      h.camera = std::make_unique<platform::V4l2Camera>(platform::systemV4l2Io(), o);
      h.description = "V4L2 camera " + o.device + " (" + std::to_string(o.width) + "x" +
                      std::to_string(o.height) + ", format " + config.camera.pixel_format + ")";
      maybeThread(config, options, h);
      return h;
    }
    case SourceKind::kLibcamera: {
#ifdef TAGTRUTH_HAVE_LIBCAMERA
      // libcamera runs its own threads; the camera hands frames over through its queue.
      platform::LibcameraCameraOptions o;
      o.index = static_cast<int>(std::strtol(config.camera.location.c_str(), nullptr, 10));
      o.width = K.width;
      o.height = K.height;
      o.fps = cameraFps(config);
      o.readout_s = config.camera.readout_s;
      h.camera = std::make_unique<platform::LibcameraCamera>(o);
      h.description = "libcamera camera " + config.camera.location + " (" +
                      std::to_string(o.width) + "x" + std::to_string(o.height) + ")";
      return h;
#else
      error = "[camera] source \"" + config.camera.source +
              "\": libcamera capture is not in this build (built without libcamera-dev)";
      return h;
#endif
    }
    case SourceKind::kReplay:
      break;  // handled above
  }
  error = "unknown camera source";
  return h;
}

}  // namespace tagtruth::firmware
