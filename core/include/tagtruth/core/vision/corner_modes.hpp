// The corner noise by mode: what the fit's residual says of each kind of corner error, and
// the attitude covariance that follows from it.
//
// A white-noise R takes every corner coordinate as independent with one variance. The
// corners AprilTag gives are not: bench_corner_errors measures, against the simulator's
// truth, that a tag's error is mostly in its size (41-51 % of the variance on the default
// and fast presets, 13 % for white noise) and hardly in its position (5-6 %, 25 % for
// white noise). The rotation comes mostly from where the tags are, hardly from how large
// they look, so a white R overstates the attitude's error (each frame's rotation NEES
// 1.7-2.0 against 3).
//
// So each tag's 8 corner coordinates are split into an orthonormal basis of modes, and
// each mode class has its own variance:
//   - the common shift: every tag of the frame moved alike (2 modes per frame);
//   - each tag's own shift, less the common one (2 per tag, less 2);
//   - each tag's growth about its centre, every edge out alike (1 per tag, orthogonal to
//     its shift; tagGrowMode);
//   - the rest (5 per tag: shape, perspective).
// Per class m, M_m = sum over its unit modes u of J^T u u^T J (J the fit's Jacobian of the
// corners by the pose), so the sum of the M_m is J^T J. A fit whose pose error is X J^T e
// (X: the fit's map, (J^T J)^-1 for the plain fit) has the covariance X (sum v_m M_m) X
// for class variances v_m; with one variance for all, X (J^T J) X, the white-noise figure.
// The residual's energy along class m has expectation sum over m' of A_mm' v_m', with
// A_mm' = [m = m'] (N_m - 2 tr(X M_m)) + tr(X M_m X M_m'): N_m unit modes, less what the
// pose absorbs of them, plus what it spreads into them from the others (a large growth
// error moves the pose, and the tags' shift residuals with it). Pooled over frames with
// forgetting, the energies and A give each v_m from the residuals alone.
//
// The common shift is the one the residuals hardly see: the pose absorbs it (as
// translation, or as rotation when the pivot holds the translation). It is read with the
// tags' own shift and given its variance: each tag's corners err independently of the
// others', and the frame's common shift is their mean. What every tag shares beyond that
// (blur, rolling shutter, an intrinsics error) carries from frame to frame, and is in the
// reported sigma as the error carried over (carried_error.hpp), not in R as white noise.
// With the white figure there instead, the R of a rotation-only fit, which turns the
// common shift into attitude, came out 1.5 times too large (bench_filter_mc, replay's
// second pass, default preset: raw NEES 1.99).
// Fixed-size; no heap.
#pragma once

#include <Eigen/Core>
#include <array>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

enum CornerMode : int {
  kModeCommonShift = 0,
  kModeTagShift = 1,
  kModeGrowth = 2,
  kModeRest = 3,
};
inline constexpr int kCornerModes = 4;

// One fit's residual and attitude covariance by mode class (BodyPoseResult::modes).
struct CornerModeFit {
  bool valid = false;
  std::array<double, kCornerModes> rss_px2{};  // the residual's energy along the class
  // E[rss_px2] = coupling * the classes' variances; its row sums are each class's degrees
  // of freedom (they add up to the residual's: 2n less the fit's parameters).
  Eigen::Matrix4d coupling = Eigen::Matrix4d::Zero();
  // The attitude error w's covariance (rad^2, w in B as rotation_cov_per_px2) per 1 px^2
  // of the class's variance; their sum is BodyPoseResult::rotation_cov_per_px2.
  std::array<Mat3, kCornerModes> rotation_cov_per_px2{};
};

// Each class's variance, pooled over recent frames with forgetting.
class CornerModePool {
 public:
  explicit CornerModePool(double forgetting = 0.97) : forgetting_(forgetting) {}
  void update(const CornerModeFit& fit);
  void reset();
  // The pooled variance of every class together, px^2 per coordinate (0 before any
  // residual): the white-noise figure.
  [[nodiscard]] double whiteVariance() const;
  // Class m's variance, px^2, solved from the pools (the common shift read as one with
  // the tags' own shift, and given its variance); a class's without enough residual yet
  // is the white figure; a solved one is at least a hundredth of it.
  [[nodiscard]] double variance(int mode) const;
  // sum v_m rotation_cov_per_px2[m] (rad^2); false before any residual.
  [[nodiscard]] bool rotationCovariance(const CornerModeFit& fit, Mat3& cov) const;

 private:
  void solve();
  double forgetting_;
  Eigen::Vector4d rss_ = Eigen::Vector4d::Zero();
  Eigen::Matrix4d coupling_ = Eigen::Matrix4d::Zero();
  Eigen::Vector4d variance_ = Eigen::Vector4d::Zero();
  double white_ = 0.0;
};

}  // namespace tagtruth::core
