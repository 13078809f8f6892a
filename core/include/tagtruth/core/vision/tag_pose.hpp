// Pose of one square tag in the camera frame, with both solutions of the planar ambiguity.
//
// A square seen by a pinhole camera has, in general, two poses that explain its four
// corners almost equally well (the tag normal reflected about the line of sight). Which
// one is true cannot be told from one tag at a near-frontal view; BodyPoseSolver decides
// with the other tags and the filter's prediction. Here both are computed with IPPE
// (Collins & Bartoli 2014, "Infinitesimal Plane-Based Pose Estimation", IJCV 109) and each
// is refined by Gauss-Newton on the reprojection error in distorted pixel space.
//
// Frames (DESIGN.md): C is OpenCV's camera frame (x right, y down, z forward); T is the
// tag frame (centre origin, x right and y up as printed, z out of the printed face).
// Corner i of TagDetection::corners_px is the image of tagCornerInTag(i, s):
// (-s/2,-s/2,0), (+s/2,-s/2,0), (+s/2,+s/2,0), (-s/2,+s/2,0) — AprilTag's order, which
// runs counter-clockwise in the image when the printed face looks at the camera.
#pragma once

#include <Eigen/Core>
#include <array>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

using Mat23 = Eigen::Matrix<double, 2, 3>;
using Mat26 = Eigen::Matrix<double, 2, 6>;

// Corner i (0..3, AprilTag order) of a tag of edge size_m, in T.
[[nodiscard]] Vec3 tagCornerInTag(int i, double size_m);

// Projects p_C to a distorted pixel (OpenCV convention) and returns d(pixel)/d(p_C), the
// pinhole and [k1 k2 p1 p2 k3] distortion chained analytically. Returns false (outputs
// untouched) for points at or behind the camera plane.
[[nodiscard]] bool projectPointWithJacobian(const CameraIntrinsics& K, const Vec3& p_C, Vec2& px,
                                            Mat23& d_px_d_pC);

// Pixel of point p_X under the pose (R_CX, t_CX), and its Jacobian for the increment
// refinePose takes (R_CX exp([w]x), t_CX + dt): [d px/dw, d px/dt] = [-J_proj R [p]x, J_proj].
// False for a point at or behind the camera plane.
[[nodiscard]] bool posePointJacobian(const CameraIntrinsics& K, const Mat3& R_CX, const Vec3& t_CX,
                                     const Vec3& p_X, Vec2& px, Mat26& J);

struct TagPoseCandidate {
  Mat3 R_CT = Mat3::Identity();
  Vec3 t_CT = Vec3::Zero();          // tag centre in C, metres
  double reprojection_rms_px = 0.0;  // sqrt(mean over the 4 corners of |residual|^2)
};

struct TagPoseCandidates {
  std::array<TagPoseCandidate, 2> candidates{};  // best (lowest RMS) first
  int count = 0;
};

// Robust reprojection cost of the pose (R_CX, t_CX) over n points given in frame X:
// sum over points of rho(|projected - observed|), rho(r) = r^2 for r <= huber_px and
// 2 huber_px r - huber_px^2 beyond (Huber, scaled so an inlier costs its squared error).
// huber_px <= 0 gives plain least squares. +infinity when a point is at or behind the
// camera plane. weights (may be null: all 1): each point's rho multiplied by its weight,
// the inverse of its noise variance relative to a reference (CornerNoiseModel).
[[nodiscard]] double reprojectionCost(const CameraIntrinsics& K, const Vec3* points_X,
                                      const Vec2* observed_px, int n, double huber_px,
                                      const Mat3& R_CX, const Vec3& t_CX,
                                      const double* weights = nullptr);

// Levenberg-Marquardt on SO(3) x R^3 for the pose of frame X in C from n point/pixel
// pairs, minimising reprojectionCost (Huber by iteratively reweighted least squares).
// Increment: R_CX <- R_CX * exp([dtheta]x), t_CX <- t_CX + dt, 6x6 normal equations
// with the analytic Jacobian of projectPointWithJacobian. Updates R_CX and t_CX in place
// (only with steps that lower the cost) and returns the number of linear solves taken,
// or -1 when the starting pose puts a point behind the camera. No heap.
struct PoseRefineOptions {
  int max_iterations = 10;
  double huber_px = 0.0;            // <= 0: plain least squares
  const double* weights = nullptr;  // per point, as reprojectionCost's; null: all 1
};
[[nodiscard]] int refinePose(const CameraIntrinsics& K, const Vec3* points_X,
                             const Vec2* observed_px, int n, const PoseRefineOptions& options,
                             Mat3& R_CX, Vec3& t_CX);

// How well n point/pixel pairs fix the attitude of the pose (R_CX, t_CX): the marginal
// covariance of the rotation increment w (R_CX exp([w]x), so w is in X) of the least-squares
// fit, for independent pixel noise of 1 px per coordinate: the top-left 3x3 block of
// (J^T J)^-1, J the 2n x 6 Jacobian refinePose uses. Scale it by sigma_px^2. A lone tag
// seen face-on gives a large block (its tilt is barely seen); many spread tags a small one.
// False (cov untouched) with fewer than 3 points, a point at or behind the camera plane,
// or a singular J^T J. No heap. weights (may be null): the weighted fit's (J^T W J)^-1,
// per 1 px^2 of the reference noise the weights are relative to.
[[nodiscard]] bool poseRotationCovariance(const CameraIntrinsics& K, const Vec3* points_X, int n,
                                          const Mat3& R_CX, const Vec3& t_CX, Mat3& cov,
                                          const double* weights = nullptr);

// The whole 6x6 covariance of that fit, per 1 px^2 of corner noise: (J^T J)^-1 for the
// increment [w; dt] (R_CX exp([w]x), t_CX + dt). Same conditions as above.
using PoseCovariance = Eigen::Matrix<double, 6, 6>;
[[nodiscard]] bool poseCovariance(const CameraIntrinsics& K, const Vec3* points_X, int n,
                                  const Mat3& R_CX, const Vec3& t_CX, PoseCovariance& cov,
                                  const double* weights = nullptr);

// The pixels' information J^T J of that fit (what poseCovariance inverts), for the same
// increment. False when a point is at or behind the camera.
[[nodiscard]] bool poseInformation(const CameraIntrinsics& K, const Vec3* points_X, int n,
                                   const Mat3& R_CX, const Vec3& t_CX, PoseCovariance& H,
                                   const double* weights = nullptr);

// Both IPPE poses of one tag, sorted best first. Each is refined by refinePose, except
// that when both refinements fall into the same minimum (near-frontal views, where the
// mirrored pose is no local minimum) the one that moved further is reported as IPPE gave
// it, so the alternative stays visible with its reprojection error. corners_px are in OpenCV pixel
// convention (distorted, as detected). Returns false (count = 0) for degenerate input:
// non-finite corners, a non-positive size, or corners that no pose in front of the camera
// explains (e.g. collinear, or mirrored). Candidates behind the camera or showing the
// tag's back are dropped, so count may be 1.
// No heap.
[[nodiscard]] bool solveTagPose(const CameraIntrinsics& K, const std::array<Vec2, 4>& corners_px,
                                double tag_size_m, TagPoseCandidates& out);

}  // namespace tagtruth::core
