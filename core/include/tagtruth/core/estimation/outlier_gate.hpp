// Outlier check of the attitude measurement. Two innovation tests:
// - kChiSquare (the default): the normalised innovation squared NIS = r^T S^-1 r of the
//   whole residual with its full covariance S = H P- H^T + R, rejected above the chi-square
//   quantile of the configured probability (3 dof; 0.999 rejects 1 in 1000 good frames of a
//   consistent filter). DESIGN.md "Gate on the whole innovation".
// - kPaper: the paper's Algorithm 1 ("Outliers Determination using Kalman Residual
//   Check"), per axis |r_i| > k sqrt(S_ii), with S of the predicted state (the paper
//   prints P+ of the previous step, a slip: the spread of the residual y - h(x-) is S).
//   With k = 2 a consistent filter rejects about 13 % of good frames.
#pragma once

#include <cstdint>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

enum class OutlierReason : std::uint8_t {
  kNone,        // accepted
  kInnovation,  // some |residual_i| > k sqrt(S_ii)
  kTowerLimit,  // |roll| or |pitch| >= the tower's limit
  kYawRange,    // yaw outside (-pi, pi]
  kNotFinite,   // NaN or infinite angle
};

[[nodiscard]] const char* outlierReasonName(OutlierReason reason);

enum class GateKind : std::uint8_t { kChiSquare, kPaper };

// The chi-square distribution with dof degrees of freedom: its CDF (the regularised lower
// incomplete gamma function P(dof/2, x/2)) and its quantile (the x with cdf = probability,
// probability in (0, 1)). For start-up and tests; not for the per-frame path.
[[nodiscard]] double chiSquareCdf(double x, int dof);
[[nodiscard]] double chiSquareQuantile(double probability, int dof);

struct OutlierGateConfig {
  GateKind kind = GateKind::kChiSquare;
  double nis_threshold = 16.266;           // kChiSquare: chiSquareQuantile(0.999, 3)
  double gate_sigma = 2.0;                 // kPaper: k, the paper's "2 Kerr"
  double tower_limit_rad = deg2rad(15.0);  // the air-bearing tower's roll/pitch limit
};

// The checks that need no filter state (they also screen the initialising measurements):
// finiteness, the tower limit on roll and pitch (|angle| >= limit rejects, as printed), and
// the yaw range. Measured yaw comes from euler321FromRotation and lies in (-pi, pi]; the
// printed test |yaw| >= 180 deg would reject the legal value +180 deg, so a yaw is
// rejected only when |yaw| > pi, i.e. when an upstream stage handed over an unwrapped or
// corrupt value.
[[nodiscard]] OutlierReason checkMeasurementRange(const Euler321& y,
                                                  const OutlierGateConfig& config);

// The full check: checkMeasurementRange, then the innovation test of config.kind with the
// given NIS (r^T S^-1 r, computed by the caller who inverts S anyway).
[[nodiscard]] OutlierReason checkMeasurement(const Euler321& y, const Vec3& residual,
                                             const Mat3& innovation_covariance, double nis,
                                             const OutlierGateConfig& config);
// As above, computing the NIS itself.
[[nodiscard]] OutlierReason checkMeasurement(const Euler321& y, const Vec3& residual,
                                             const Mat3& innovation_covariance,
                                             const OutlierGateConfig& config);
// r^T S^-1 r for a 3x3 S; infinity when S is not positive definite.
[[nodiscard]] double normalisedInnovationSquared(const Vec3& residual, const Mat3& S);

}  // namespace tagtruth::core
