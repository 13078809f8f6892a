#include "calibration/calibration_resolve.hpp"

#include "calibration/calibration_store_access.hpp"

namespace tagtruth::firmware {

bool resolveCalibration(const Config& config, const std::optional<core::Mat3>& simulator_R_IC,
                        bool camera_frame_requested, ResolvedCalibration& out, std::string& error) {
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
  if (simulator_R_IC && !store_named) {
    out.calibrated = true;
    out.R_IC = *simulator_R_IC;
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

ChosenIntrinsics chooseIntrinsics(const Config& config, const IntrinsicsCandidates& candidates) {
  if (candidates.file) return {*candidates.file, IntrinsicsSource::kFile};
  const CameraConfig& c = config.camera;
  const core::CameraIntrinsics configured =
      candidates.simulator ? *candidates.simulator : configuredIntrinsics(config);
  if (c.fx && c.fy && c.cx && c.cy) return {configured, IntrinsicsSource::kConfig};
  if (candidates.simulator) return {*candidates.simulator, IntrinsicsSource::kSimulator};
  if (candidates.stored) return {*candidates.stored, IntrinsicsSource::kStore};
  return {configured, IntrinsicsSource::kDefaults};
}

}  // namespace tagtruth::firmware
