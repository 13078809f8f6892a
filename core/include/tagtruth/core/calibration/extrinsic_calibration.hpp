// Extrinsic calibration of the camera against the facility's inertial frame (paper
// Sec. IV): the calibration plate sits in the tower's slots at known attitudes R_IP_i
// (slot k: yaw 60k deg), the camera measures the plate's pose R_CP_i at each placement,
// and since R_IP_i = R_IC * R_CP_i for every placement, R_IC is the rotation that best
// maps the measured poses onto the known ones:
//
//   R_IC = argmin_R  sum_i w_i ||R * R_CP_i - R_IP_i||_F^2
//        = argmax_R  tr(R^T M),   M = sum_i w_i R_IP_i R_CP_i^T
//
// Wahba's problem in its orthogonal Procrustes form (Markley 1988; Umeyama 1991), solved by
// the SVD M = U S V^T, R_IC = U diag(1, 1, det(U V^T)) V^T.
//
// Why six slots rather than one placement: a plate whose tags are tilted by a small
// rotation exp(v) from the nominal P gives, at slot k, an error Rz_k exp(-v) Rz_k^T. Averaged
// over yaws evenly spread round the circle the tilt components of v cancel and only the
// yaw component stays; the per-placement residuals then show the tilt (|v_xy|) and a
// placement seated badly stands out.
//
// No heap: inputs and outputs are fixed-capacity arrays.
#pragma once

#include <array>
#include <cstddef>
#include <span>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

inline constexpr std::size_t kMaxCalibrationPlacements = 16;

// Chordal L2 mean of rotations (Hartley et al. 2013, "Rotation averaging"): the rotation
// nearest (Frobenius) to the arithmetic mean of the matrices, by SVD projection. Used to
// average the plate pose over the frames of one placement.
struct RotationMean {
  Mat3 mean = Mat3::Identity();
  double rms_spread_rad = 0.0;  // RMS angle of the inputs from the mean ("how steady")
  double max_spread_rad = 0.0;
};
// false when rotations is empty.
[[nodiscard]] bool averageRotations(std::span<const Mat3> rotations, RotationMean& out);

// The Procrustes / Wahba solution for R such that R * B_i ~ A_i, weights w_i (all 1 when
// weights is empty). false when there are no inputs or M is degenerate (rank < 2).
[[nodiscard]] bool solveWahba(std::span<const Mat3> A, std::span<const Mat3> B,
                              std::span<const double> weights, Mat3& R);

struct PlacementObservation {
  Mat3 R_IP = Mat3::Identity();  // known plate attitude in I (from the entered angles)
  Mat3 R_CP = Mat3::Identity();  // measured plate pose in C (averaged over frames)
  double weight = 1.0;
};

struct ExtrinsicCalibrationOptions {
  std::size_t min_placements = 3;
  // A placement is named as disagreeing when its leave-one-out residual exceeds
  // max_residual_deg, or exceeds median_factor x the median leave-one-out residual while
  // being above residual_floor_deg (so that tiny residuals of a good calibration are not
  // flagged just for being three times another tiny residual).
  double max_residual_deg = 1.0;
  double median_factor = 3.0;
  double residual_floor_deg = 0.25;
};

// Placements are checked by leave-one-out rounds: the placement with the largest
// leave-one-out residual is named as disagreeing when it passes the thresholds, set
// aside, and the round repeats on the rest (while at least three remain). R_IC is then
// solved over the placements that agree.
struct PlacementResult {
  double residual_deg = 0.0;      // angle between R_IC * R_CP_i and R_IP_i
  double loo_residual_deg = 0.0;  // the same with R_IC solved without placement i
  bool disagrees = false;
};

enum class CalibrationSolveStatus {
  kOk,            // R_IC estimated, no placement disagrees
  kDisagreement,  // R_IC estimated, but some placements disagree (see results)
  kTooFewPlacements,
  kDegenerate,  // SVD degenerate (non-finite input)
};

[[nodiscard]] const char* calibrationSolveStatusName(CalibrationSolveStatus s);

struct ExtrinsicCalibrationResult {
  Mat3 R_IC = Mat3::Identity();
  std::array<PlacementResult, kMaxCalibrationPlacements> placements{};
  std::size_t count = 0;
  double rms_deg = 0.0;  // RMS residual of the placements that agree
  std::size_t disagreeing = 0;
};

[[nodiscard]] CalibrationSolveStatus solveExtrinsicCalibration(
    std::span<const PlacementObservation> observations, const ExtrinsicCalibrationOptions& options,
    ExtrinsicCalibrationResult& result);

// R_IP of a plate placement from entered 3-2-1 angles in degrees (paper: slot k at
// yaw 60k deg, pitch and roll 0).
[[nodiscard]] Mat3 plateAttitudeFromDegrees(double roll_deg, double pitch_deg, double yaw_deg);

}  // namespace tagtruth::core
