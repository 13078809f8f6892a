// The configuration file (DESIGN.md "Interfaces users see"; README.md).
//
// One TOML file, parsed with toml++. Sections [camera], [detector], [[tags]], [filter],
// [[outputs]], [calibration] (with [[calibration.plate]]). Every unknown key and every
// bad value is an error naming the file, the line, the section and the key, e.g.
//   config.toml:12: [detector] decimate: expected a number >= 1, got "two"
// Commands exit with code 2 on such an error (kExitBadConfig).
//
// Units in the file are the user's: degrees, metres, seconds. Config holds them
// converted to the library's (radians).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "detection/detector.hpp"
#include "liveview/live_view_config.hpp"
#include "outputs/output_config.hpp"
#include "tagtruth/core/estimation/attitude_ekf.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

namespace tagtruth::firmware {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitBadConfig = 2;  // bad usage, bad configuration

// [camera] max_pixels unless given (the image decoder's own default; the composition
// root checks that they agree).
inline constexpr std::int64_t kDefaultMaxImagePixels = 40'000'000;

enum class SourceKind { kSim, kReplay, kV4l2, kLibcamera };

struct CameraConfig {
  SourceKind kind = SourceKind::kSim;
  std::string source = "sim";      // as written
  std::string location;            // replay: folder; v4l2: device path; libcamera: index
  std::string preset = "default";  // sim only: "default" | "hard" | "fast"
  // Explicit values; unset ones come from the sim preset, or (other sources) from
  // core::CameraIntrinsics' defaults and 30 fps.
  std::optional<int> width, height;
  // Images (replay, detect) over this many pixels are refused by their header, before
  // any buffer is sized from it.
  std::int64_t max_pixels = kDefaultMaxImagePixels;
  std::optional<double> fps, fx, fy, cx, cy;
  std::optional<std::array<double, 5>> distortion;
  // V4L2 only: pixel format ("auto", "GREY", "YUYV", "MJPG") and the controls a truth
  // system fixes (unset: the device's setting is left alone; autofocus is always off).
  std::string pixel_format = "auto";
  std::optional<int> focus_absolute, exposure_100us, gain;
  // Capture on its own thread (ThreadedCamera). Unset: on for v4l2 (libcamera always has
  // its own), off for sim and replay. `tagtruth replay` never threads (deterministic).
  std::optional<bool> threaded;
  // Time (DESIGN.md "Time is part of the measurement"): a known constant added to every
  // frame's time (true time = stamp + time_offset_s), and the rolling shutter's readout
  // (first to last row; 0: global shutter): row y is exposed readout_s (y/h - 0.5) after
  // the frame's time, and the loop corrects each corner for it (core/rolling_shutter.hpp).
  // With source = "sim" the simulator renders that rolling shutter.
  double time_offset_s = 0.0;
  double readout_s = 0.0;
  int line = 0;  // of the [camera] table (0: not in the file)
};

// [pivot]: the air bearing's centre of rotation as a prior on the body's translation
// (core/pivot_estimator.hpp, core/pivot_prior.hpp). Learnt from the first seconds of
// motion unless body_m and camera_m give it, or the calibration store keeps one
// (use_store, calibration/stored_pivot.hpp).
struct PivotConfig {
  bool enabled = true;
  // With the calibration from the store: hold the pivot the store keeps from the first
  // frame, and keep there the one a run learns.
  bool use_store = true;
  double lock_sigma_m = 0.002;
  int moved_frames = 5;
  std::optional<core::Vec3> body_m, camera_m;  // a known pivot: p_B and p_C, metres
  double sigma_m = 0.0005;                     // its 1-sigma per coordinate
  // covariance_m2: the whole covariance of [p_B; p_C] (m^2), e.g. of a pivot learnt by an
  // earlier run (its metadata's pivot.covariance_m2) or pass; zero: sigma_m per coordinate.
  core::PoseCovariance covariance = core::PoseCovariance::Zero();
  // refine (with body_m, camera_m): learn the pivot from the poses beside the given one and
  // use this run's own fit once it is tighter (PipelineParts::learn_beside_given_pivot), as
  // the calibration store's pivot is; false: held as given for the whole run.
  bool refine = false;
  int line = 0;
};

// Scheduling of one thread; the composition root applies it (platform/linux/realtime.hpp).
struct ThreadRealtimeConfig {
  int fifo_priority = 0;     // 1..99: SCHED_FIFO; 0: leave it
  bool lock_memory = false;  // mlockall and prefault the stack
  int cpu = -1;              // pin the thread to this CPU; -1: leave it
};

// [realtime]: scheduling for `tagtruth run`. Every failure is reported and never fatal.
struct RealtimeConfig {
  ThreadRealtimeConfig loop;     // fifo_priority, lock_memory, cpu: the loop thread
  ThreadRealtimeConfig capture;  // capture_priority, capture_cpu: the capture thread
  int line = 0;
};

// How the loop sets each frame's measurement noise R ([filter] measurement_noise,
// corner_sigma_px; README.md "The attitude filter"). "pose_fit" (default): the joint pose
// fit's full 3x3 attitude covariance (its geometry: how many tags, how big, how tilted,
// BodyPoseResult::rotation_cov_per_px2) carried to the Euler angles, times the corner noise
// variance. The corner noise is estimated from the fits' own residuals, pooled over recent
// frames with their degrees of freedom (2 per corner, less the 6 pose parameters), unless
// corner_sigma_px fixes it. No floor is added: layout and calibration errors are biases,
// reported in the error budget, not white noise. "fixed": meas_sigma alone (eq. 13).
struct MeasurementNoiseConfig {
  bool from_pose_fit = true;
  double corner_sigma_px = 0.0;  // 1-sigma per corner coordinate, pixels; 0: estimated
  // corner_noise = "uniform" (default): one figure for every corner of a frame;
  // "per_tag": each tag's corners weighed by the noise learnt for its class of image
  // (core::CornerNoiseModel: how oblique, how large). Only with the noise estimated. Not
  // the default: it is better on the default and fast presets and the independent fast
  // scene, and worse in the hard preset's worst frames (docs/filter.md).
  bool per_tag = false;
  // corner_modes (default on, with corner_noise = "uniform" and the noise estimated): a
  // variance per kind of corner error from the residuals (each tag's shift, its growth,
  // the rest; the frame's common shift, which the residuals hardly see, at the pooled
  // figure), core/vision/corner_modes.hpp; off: one variance for every coordinate.
  bool corner_modes = true;
  // edge_bias (per_tag only; off by default): learn how far every tag's edges appear moved
  // outward (blur, threshold) from frames of two or more tags, and correct the corners by
  // it. It helps the hard preset's pivot and hurts the independent small-tags scene
  // (docs/filter.md "Corner noise per tag").
  bool edge_bias = false;
  // carried_error (default on, with the noise from the pose fit): the sigma every output
  // reports includes the part of the measurement error that carries over from frame to
  // frame, which the filter cannot average away; its fraction is learnt from the filter's
  // NIS (core::CarriedErrorEstimator). The estimate itself is unchanged.
  bool carried_error = true;
};

struct CalibrationConfig {
  std::string store = "tagtruth-calibration.img";  // the flash-style calibration store
  std::optional<core::Mat3> R_inertial_camera;     // explicit R_IC: overrides the store
  bool camera_frame = false;  // no calibration: run in the camera frame, explicitly
  core::TagLayout plate;      // [[calibration.plate]], default core::defaultCalibrationPlate()
  bool plate_given = false;
  int line = 0;
};

struct Config {
  std::string path;  // the file it came from; empty: built-in defaults (no file)
  CameraConfig camera;
  DetectorConfig detector;
  bool detector_given = false;  // a [detector] section was present
  core::TagLayout tags;         // [[tags]]; empty: the sim's own layout (source = "sim")
  bool tags_given = false;
  core::EkfConfig filter;
  MeasurementNoiseConfig measurement_noise;  // [filter] measurement_noise, corner_sigma_px
  int lag_frames = 0;  // [filter] lag_frames: fixed-lag smoothed columns in the live CSV
  std::vector<OutputConfig> outputs;
  CalibrationConfig calibration;
  RealtimeConfig realtime;
  LiveViewConfig liveview;  // [liveview]: the web page `tagtruth run` serves
  // What a raw recording carries as config.toml: the parsed file written back out by the
  // TOML library (so every spelling of a key is the same key), without [liveview] token.
  // Secrets never leave the box; comments and layout are not kept.
  std::string recording_toml;
  PivotConfig pivot;  // [pivot]
};

// The built-in configuration: the default simulated testbed.
[[nodiscard]] Config defaultConfig();

// Parses the TOML text (path is used in messages only). Returns false with a one-line
// message naming file, line, section and key.
[[nodiscard]] bool parseConfig(const std::string& text, const std::string& path, Config& out,
                               std::string& error);
// Reads and parses a file.
[[nodiscard]] bool loadConfig(const std::string& path, Config& out, std::string& error);

// Config::recording_toml with the pivot a run started with written into [pivot] (body_m,
// camera_m, covariance_m2, refine = true, use_store = false), so that a replay of its
// recording starts from the same pivot as the run did (calibration/stored_pivot.hpp).
[[nodiscard]] std::string recordingTomlWithPivot(const std::string& recording_toml,
                                                 const core::Vec3& p_B, const core::Vec3& p_C,
                                                 const core::PoseCovariance& cov);

// run/replay need a tag layout: [[tags]], or source = "sim" (its own). False with a
// message otherwise. (detect does not: it reports whatever tags it sees.)
[[nodiscard]] bool checkTagLayout(const Config& config, std::string& error);

// The library's default intrinsics (core::CameraIntrinsics, principal point at the
// image centre) overridden by the explicit [camera] values. For source = "sim" the
// simulator preset takes the place of the defaults: see cameraIntrinsics() in
// app/system.hpp, which knows the presets.
[[nodiscard]] core::CameraIntrinsics configuredIntrinsics(const Config& config);
// True when fx, fy, cx and cy all come from the file (or from the sim preset).
[[nodiscard]] bool intrinsicsKnown(const Config& config);

}  // namespace tagtruth::firmware
