// Where R_IC (camera -> inertial) comes from, decided once at start-up:
// 1. [calibration] R_inertial_camera in the config file (an explicit override, for
//    replaying recordings);
// 2. the simulator's own camera placement (source = "sim", unless [calibration] names a
//    store explicitly);
// 3. the newest valid record in the flash-style store ([calibration] store);
// 4. no calibration: with --camera-frame or camera_frame = true the loop runs in the
//    camera frame (R_IC = I, attitude of B relative to C, the tower-limit check off);
//    otherwise start-up is refused with a message saying how to calibrate.
#pragma once

#include <optional>
#include <string>

#include "calibration/calibration_store_access.hpp"
#include "config/config.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::firmware {

struct ResolvedCalibration {
  bool calibrated = false;  // R_IC known: attitudes are in I
  core::Mat3 R_IC = core::Mat3::Identity();
  std::string origin;                                       // one line for the start-up banner
  std::optional<core::CameraIntrinsics> stored_intrinsics;  // from the store's record
  // Which of the sources above (for the run metadata), and the store's record when used.
  enum class Source { kConfig, kSimulator, kStore, kNone };
  Source source = Source::kNone;
  std::optional<StoredCalibration> stored;
};

// False with a one-line message when there is no calibration and the camera frame was
// not asked for.
[[nodiscard]] bool resolveCalibration(const Config& config, bool camera_frame_requested,
                                      ResolvedCalibration& out, std::string& error);

}  // namespace tagtruth::firmware
