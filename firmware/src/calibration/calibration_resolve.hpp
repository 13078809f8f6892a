// Where R_IC (camera -> inertial) and the camera intrinsics come from, decided once at
// start-up by every command.
//
// R_IC (resolveCalibration):
// 1. [calibration] R_inertial_camera in the config file (an explicit override, for
//    replaying recordings);
// 2. the simulator's own camera placement (source = "sim", unless [calibration] names a
//    store explicitly);
// 3. the newest valid record in the flash-style store ([calibration] store);
// 4. no calibration: with --camera-frame or camera_frame = true the loop runs in the
//    camera frame (R_IC = I, attitude of B relative to C, the tower-limit check off);
//    otherwise start-up is refused with a message saying how to calibrate.
//
// The intrinsics (chooseIntrinsics), first that exists:
// 1. a file named on the command line (`calibrate --intrinsics FILE`);
// 2. [camera] fx, fy, cx and cy, all four given (with the rest of [camera] applied to the
//    simulator preset or to the library defaults);
// 3. the simulator's own camera (source = "sim": the preset with [camera] values applied);
// 4. the calibration store's record (`calib import-intrinsics`, `calibrate`);
// 5. the library defaults with whatever [camera] gives: poses will be off.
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
// not asked for. simulator_R_IC: the simulator's camera placement when source = "sim"
// (simulatorCameraPlacement(), app/system.hpp), else nullopt.
[[nodiscard]] bool resolveCalibration(const Config& config,
                                      const std::optional<core::Mat3>& simulator_R_IC,
                                      bool camera_frame_requested, ResolvedCalibration& out,
                                      std::string& error);

// The candidates a command has for the intrinsics; unset ones do not exist.
struct IntrinsicsCandidates {
  std::optional<core::CameraIntrinsics> file;       // named on the command line
  std::optional<core::CameraIntrinsics> simulator;  // simulatorIntrinsics() (source = "sim")
  std::optional<core::CameraIntrinsics> stored;     // the calibration store's record
};

enum class IntrinsicsSource { kFile, kConfig, kSimulator, kStore, kDefaults };

struct ChosenIntrinsics {
  core::CameraIntrinsics K;
  IntrinsicsSource source = IntrinsicsSource::kDefaults;
};

// The order above, in one place.
[[nodiscard]] ChosenIntrinsics chooseIntrinsics(const Config& config,
                                                const IntrinsicsCandidates& candidates);

}  // namespace tagtruth::firmware
