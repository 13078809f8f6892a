// The extrinsic calibration procedure of the paper (Sec. IV), without the command line:
// the plate is seated in the tower's slots one placement after the other; at each the
// camera's frames give the plate's pose R_CP (joint pose over the plate's tags,
// core::BodyPoseSolver with the plate as the body), averaged over the placement's frames
// (chordal mean); core::solveExtrinsicCalibration then gives R_IC with per-placement
// residuals and names placements that disagree; the result becomes a calibration record
// for the flash-style store (calibration_store_access.hpp).
//
// The steps are separate so that `tagtruth calibrate` can put its prompts between them
// (checkStoreWritable before the first placement, PlateCapturer per placement,
// solvePlacements, buildCalibrationRecord); runCalibration is the whole procedure without
// prompts. None of it sees a platform type: frames come through hal::Camera, and whatever
// seats the plate (the simulator, or a person) is a PlacementDriver.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "detection/detector.hpp"
#include "tagtruth/core/calibration/extrinsic_calibration.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/storage/calibration_record.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"
#include "tagtruth/hal/camera.hpp"
#include "tagtruth/hal/clock.hpp"

namespace tagtruth::firmware {

// The tower's slots (paper Sec. IV): slot k holds the plate at yaw 60k deg.
inline constexpr int kTowerSlots = 6;
inline constexpr double kTowerSlotYawDeg = 60.0;
// A placement needs the plate's pose in at least this share of its frames.
inline constexpr double kMinPoseFraction = 0.5;

// The plate's attitude at one placement, 3-2-1 Euler angles in degrees.
struct PlacementSpec {
  double roll_deg = 0.0, pitch_deg = 0.0, yaw_deg = 0.0;
};

// The paper's six placements: yaw 0, 60, ..., 300 deg, level.
[[nodiscard]] std::vector<PlacementSpec> towerPlacements();
// The tower slot nearest to a placement's yaw (what a simulator seats the plate in).
[[nodiscard]] int towerSlotOf(const PlacementSpec& p);

// "The plate is now in placement i": called before the frames of placement i are taken,
// with the placement's nominal attitude. The simulator seats its plate there; for a person
// at the tower the prompt comes first and this does nothing.
using PlacementDriver = std::function<void(std::size_t placement, const PlacementSpec& nominal)>;

// What the frames of one placement gave.
struct PlateCapture {
  bool ok = false;
  core::Mat3 R_CP = core::Mat3::Identity();  // chordal mean of the frame poses
  int frames = 0;                            // frames looked at
  int posed = 0;                             // frames with a plate pose
  double mean_tags = 0.0;                    // plate tags seen per frame (mean)
  double spread_deg = 0.0;                   // RMS angle of the frame poses from their mean
  double max_spread_deg = 0.0;
  double reprojection_px = 0.0;  // mean RMS reprojection error of the frame poses
  std::string problem;           // why not ok
};

// After each frame of a placement (for live feedback while the user holds still).
struct CaptureProgress {
  int frame = 0;            // frames looked at so far
  int frames = 0;           // frames asked for
  int plate_tags_seen = 0;  // in this frame
  std::size_t plate_tags = 0;
  std::size_t posed = 0;    // frames with a pose so far
  double spread_deg = 0.0;  // RMS spread of those poses
};

// How to take one placement's frames from a camera.
struct CaptureRequest {
  int frames = 30;           // frames to look at
  int settle = 0;            // frames dropped first (a live camera after the plate moved)
  bool stop_at_end = false;  // end of stream ends the placement (replay subfolders)
};

// Measures the plate's pose over the frames of one placement.
class PlateCapturer {
 public:
  using Progress = std::function<void(const CaptureProgress&)>;

  // plate, K and detector are borrowed for the capturer's lifetime.
  PlateCapturer(const core::TagLayout& plate, const core::CameraIntrinsics& K,
                TagDetector& detector);

  // Called after every frame when set.
  void setProgress(Progress progress) { progress_ = std::move(progress); }

  [[nodiscard]] PlateCapture capture(hal::Camera& camera, const CaptureRequest& request);

 private:
  const core::TagLayout& plate_;
  core::CameraIntrinsics K_;
  TagDetector& detector_;
  Progress progress_;
  core::BodyPoseSolver solver_;
  core::DetectionSet dets_;
};

// The extrinsic solve over the placements that gave a pose (specs[i] is the attitude
// claimed for captures[i]).
struct PlacementSolve {
  core::CalibrationSolveStatus status = core::CalibrationSolveStatus::kTooFewPlacements;
  core::ExtrinsicCalibrationResult result;
  std::vector<std::size_t> used;         // placement index of each result row
  std::vector<std::size_t> missing;      // placements that gave no pose
  std::vector<std::size_t> disagreeing;  // placement indices named as disagreeing
};
[[nodiscard]] PlacementSolve solvePlacements(const std::vector<PlacementSpec>& specs,
                                             const std::vector<PlateCapture>& captures,
                                             const core::ExtrinsicCalibrationOptions& options);

// Where the calibration came from, for the record.
struct RecordProvenance {
  std::string camera;             // camera identity (source string, "sim (preset ...)", ...)
  std::string intrinsics_source;  // where K came from
  std::string tool_version;
  std::int64_t time_unix_s = 0;
};
// The record of a solve: R_IC, K, the residuals and attitude of each placement used.
[[nodiscard]] core::CalibrationRecord buildCalibrationRecord(
    const std::vector<PlacementSpec>& specs, const std::vector<PlateCapture>& captures,
    const PlacementSolve& solve, const core::CameraIntrinsics& K,
    const RecordProvenance& provenance);

// Six placements are minutes of work: a store that cannot be written is found before the
// first. An image file must be writable, or its folder when it is not there yet (an MTD
// partition, "mtd:...", is checked when it is opened for writing). false with `error`
// ("cannot write the calibration store PATH: reason").
[[nodiscard]] bool checkStoreWritable(const std::string& store, std::string& error);

// The whole procedure without prompts: the steps above in the order `calibrate --yes`
// takes them on one camera (the command calls the steps itself, to prompt between them).
struct CalibrationRequest {
  std::vector<PlacementSpec> placements;
  CaptureRequest capture;
  core::ExtrinsicCalibrationOptions solve;
  std::string store;            // calibration store path; empty: do not write
  RecordProvenance provenance;  // time_unix_s is taken from the clock
};

enum class CalibrationOutcome {
  kSaved,             // solved, every placement agrees, written to the store
  kSolved,            // the same, with request.store empty (nothing written)
  kStoreNotWritable,  // found before any placement
  kTooFewPlacements,  // fewer placements asked for than the solve needs
  kPlacementFailed,   // some placement gave no plate pose (see captures[i].problem)
  kTooFewPoses,       // fewer placements with a pose than the solve needs
  kDegenerate,        // the solve's SVD was degenerate
  kDisagreement,      // some placements disagree (solve.disagreeing)
  kStoreWriteFailed,
};
[[nodiscard]] const char* calibrationOutcomeName(CalibrationOutcome o);

struct CalibrationRun {
  CalibrationOutcome outcome = CalibrationOutcome::kTooFewPlacements;
  std::string message;  // what went wrong, or where the record was saved
  std::vector<PlateCapture> captures;
  PlacementSolve solve;
  core::CalibrationRecord record;  // valid for kSaved and kSolved
};

[[nodiscard]] CalibrationRun runCalibration(const CalibrationRequest& request,
                                            const core::TagLayout& plate,
                                            const core::CameraIntrinsics& K, TagDetector& detector,
                                            hal::Camera& camera, const PlacementDriver& driver,
                                            const hal::Clock& clock);

}  // namespace tagtruth::firmware
