// The air bearing's pivot as a prior on the body's translation (DESIGN.md "Use what the
// facility fixes").
//
// The testbed turns about a point fixed both in B (p_B) and in the camera frame (p_C):
// R_CB p_B + t_CB = p_C. Once both are known (core/pivot_estimator.hpp), a frame's pose
// has three unknowns instead of six: t_CB = p_C - R_CB p_B. The joint fit then minimises
//   sum_i rho(|px_i(R, t) - observed_i|^2) + sigma_px^2 r^T C_r^-1 r,
//   r = R p_B + t - p_C,  C_r = [R, -I] cov([p_B; p_C]) [R, -I]^T,
// the pixels weighed against the prior at the corner noise sigma_px (so the sum, divided
// by sigma_px^2, is a chi-square). When the prior is much tighter than what the image
// says about the translation in every direction, the translation is not fitted at all:
// rotation only, t = p_C - R p_B (the Jacobian of a point P is then -J_proj R [P - p_B]x).
//
// Before the prior is used, the image-only pose is tested against it (pivotNis): a moved
// camera or a bumped testbed gives poses whose translation the pivot no longer explains,
// and such a frame keeps its image-only pose (PivotEstimator counts them).
#pragma once

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

namespace tagtruth::core {

struct PivotPrior {
  Vec3 p_B = Vec3::Zero();                      // the pivot in B, metres
  Vec3 p_C = Vec3::Zero();                      // the pivot in C, metres
  PoseCovariance cov = PoseCovariance::Zero();  // of [p_B; p_C], m^2
  // Corner noise, px per coordinate, that the pixels are weighed at against the prior
  // (the fit's own residual per degree of freedom is used when larger and there are
  // enough corners to tell).
  double corner_sigma_px = 0.3;
  // The image-only pose agrees with the pivot when its NIS (3 dof) is at most this:
  // chi-square 3 dof, 0.9999.
  double gate_nis = 21.11;
  // Rotation only when the prior's sigma is below this fraction of the image's own
  // translation sigma in every direction.
  double tight_ratio = 0.1;
};

// A pivot covariance read from a file (the configuration's covariance_m2, a calibration
// export): it must be symmetric to 1e-6 of its largest diagonal entry and, symmetrised,
// positive definite. kOk fills symmetric with (in + in^T) / 2.
enum class PivotCovarianceCheck { kOk, kNotSymmetric, kNotPositiveDefinite };
[[nodiscard]] PivotCovarianceCheck checkPivotCovariance(const PoseCovariance& in,
                                                        PoseCovariance& symmetric);

// r = R_CB p_B + t_CB - p_C (metres): zero for a pose that turns about the pivot.
[[nodiscard]] Vec3 pivotResidual(const PivotPrior& prior, const Mat3& R_CB, const Vec3& t_CB);
// C_r, r's covariance from the pivot's own uncertainty, at the attitude R_CB.
[[nodiscard]] Mat3 pivotResidualCovariance(const PivotPrior& prior, const Mat3& R_CB);

// The image-only pose (R_CB, t_CB) with its covariance pose_cov (of [w; dt], rad^2 and m^2,
// w in B as refinePose's increment) against the pivot: nis = r^T S^-1 r with
// S = A pose_cov A^T + C_r, A = [-R [p_B]x, I] = dr/d[w; dt]. False when S is singular.
[[nodiscard]] bool pivotNis(const PivotPrior& prior, const Mat3& R_CB, const Vec3& t_CB,
                            const PoseCovariance& pose_cov, double& nis);

// True when the prior pins the translation far better than the image does (pose_cov as
// above): then the fit is rotation-only.
[[nodiscard]] bool pivotPriorIsTight(const PivotPrior& prior, const Mat3& R_CB,
                                     const PoseCovariance& pose_cov);

// Levenberg-Marquardt of the pose over n point/pixel pairs with the pivot prior (above),
// Huber loss huber_px on the pixels (<= 0: least squares), starting from (R_CB, t_CB).
// rotation_only: t_CB = p_C - R_CB p_B throughout. Returns the linear solves taken, or -1
// when a point is behind the camera at the start. No heap.
[[nodiscard]] int refinePoseWithPivot(const CameraIntrinsics& K, const Vec3* points_B,
                                      const Vec2* observed_px, int n, double huber_px,
                                      int max_iterations, const PivotPrior& prior, double sigma_px,
                                      bool rotation_only, Mat3& R_CB, Vec3& t_CB,
                                      const double* weights = nullptr);

// The attitude covariance of that fit, in two parts. cov: per 1 px^2 of corner noise (as
// poseRotationCovariance), the part the pixels' noise causes. systematic (if given, rad^2):
// the part the pivot's own error causes. That error is the same in every frame while the
// pivot holds, so it is a bias over time that a filter cannot average away, not noise:
// it is kept out of the filter's R and added to the σ it reports. Rotation only: the
// image-only covariance with t tied to the pivot, and the turn a pivot error forces on the
// fit. With the prior as information (sigma_px weighing the pixels against it): sigma^2
// H^-1 split into its pixel and prior terms. fit_map (if given): the map X from the
// corners' J^T e to the fit's pose error [w; dt] (T H^-1 T^T rotation only, H^-1 with the
// prior), so that cov is the rotation block of X (J^T J) X (corner_modes.hpp). False when
// singular.
[[nodiscard]] bool pivotRotationCovariance(
    const CameraIntrinsics& K, const Vec3* points_B, int n, const Mat3& R_CB, const Vec3& t_CB,
    const PivotPrior& prior, double sigma_px, bool rotation_only, Mat3& cov,
    Mat3* systematic = nullptr, const double* weights = nullptr, PoseCovariance* fit_map = nullptr);

}  // namespace tagtruth::core
