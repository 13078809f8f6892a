#include "calibration/calibration_resolve.hpp"

#include "calibration/calibration_store_access.hpp"
#include "tagtruth/platform/sim/scenario.hpp"

namespace tagtruth::firmware {

bool resolveCalibration(const Config& config, bool camera_frame_requested, ResolvedCalibration& out,
                        std::string& error) {
  out = ResolvedCalibration{};
  const std::string file =
      config.path.empty() ? std::string("built-in configuration") : config.path;
  if (config.calibration.R_inertial_camera) {
    out.calibrated = true;
    out.R_IC = *config.calibration.R_inertial_camera;
    out.origin = "R_inertial_camera from " + file;
    out.source = ResolvedCalibration::Source::kConfig;
    return true;
  }
  const bool store_named = config.calibration.line != 0;
  if (config.camera.kind == SourceKind::kSim && !store_named) {
    out.calibrated = true;
    out.R_IC = simScenario(config).R_IC;
    out.origin = "the simulator's own camera placement";
    out.source = ResolvedCalibration::Source::kSimulator;
    return true;
  }
  std::string message;
  if (std::optional<StoredCalibration> stored =
          loadStoredCalibration(config.calibration.store, message)) {
    out.calibrated = true;
    out.R_IC = stored->R_IC;
    if (stored->has_intrinsics) out.stored_intrinsics = stored->intrinsics;
    out.origin = "store " + config.calibration.store + ": " + message;
    out.source = ResolvedCalibration::Source::kStore;
    out.stored = stored;
    return true;
  }
  if (camera_frame_requested || config.calibration.camera_frame) {
    out.calibrated = false;
    out.origin = "none (" + message + "): attitude of the testbed in the camera frame";
    return true;
  }
  error = "no calibration: " + message +
          ". Calibrate with `tagtruth calibrate`, give [calibration] R_inertial_camera, or "
          "run in the camera frame with --camera-frame (or camera_frame = true)";
  return false;
}

}  // namespace tagtruth::firmware
