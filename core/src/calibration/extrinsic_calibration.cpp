#include "tagtruth/core/calibration/extrinsic_calibration.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

namespace tagtruth::core {

namespace {

// R nearest to M in the Frobenius sense with det(R) = +1 (Umeyama 1991, eq. 39-40).
bool projectToRotation(const Mat3& M, Mat3& R) {
  if (!M.allFinite()) return false;
  const Eigen::JacobiSVD<Mat3> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Vec3 s = svd.singularValues();
  // Rank < 2 leaves a rotation about an axis undetermined.
  if (!(s(0) > 0.0) || s(1) <= 1e-12 * s(0)) return false;
  Mat3 D = Mat3::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  R.noalias() = svd.matrixU() * D * svd.matrixV().transpose();
  return true;
}

double medianOf(std::array<double, kMaxCalibrationPlacements> v, std::size_t n) {
  std::sort(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(n));
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

bool averageRotations(std::span<const Mat3> rotations, RotationMean& out) {
  if (rotations.empty()) return false;
  Mat3 sum = Mat3::Zero();
  for (const Mat3& R : rotations) sum += R;
  if (!projectToRotation(sum, out.mean)) return false;
  double sq = 0.0;
  out.max_spread_rad = 0.0;
  for (const Mat3& R : rotations) {
    const double a = rotationAngleBetween(out.mean, R);
    sq += a * a;
    out.max_spread_rad = std::max(out.max_spread_rad, a);
  }
  out.rms_spread_rad = std::sqrt(sq / static_cast<double>(rotations.size()));
  return true;
}

bool solveWahba(std::span<const Mat3> A, std::span<const Mat3> B, std::span<const double> weights,
                Mat3& R) {
  if (A.empty() || A.size() != B.size() || (!weights.empty() && weights.size() != A.size()))
    return false;
  Mat3 M = Mat3::Zero();
  for (std::size_t i = 0; i < A.size(); ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    M.noalias() += w * A[i] * B[i].transpose();
  }
  return projectToRotation(M, R);
}

const char* calibrationSolveStatusName(CalibrationSolveStatus s) {
  switch (s) {
    case CalibrationSolveStatus::kOk:
      return "ok";
    case CalibrationSolveStatus::kDisagreement:
      return "some placements disagree";
    case CalibrationSolveStatus::kTooFewPlacements:
      return "too few placements";
    case CalibrationSolveStatus::kDegenerate:
      return "degenerate input (non-finite pose?)";
  }
  return "unknown";
}

namespace {

// Solves over the placements with active[i] set.
bool solveSubset(const std::array<Mat3, kMaxCalibrationPlacements>& A,
                 const std::array<Mat3, kMaxCalibrationPlacements>& B,
                 const std::array<double, kMaxCalibrationPlacements>& w,
                 const std::array<bool, kMaxCalibrationPlacements>& active, std::size_t n,
                 std::size_t skip, Mat3& R) {
  std::array<Mat3, kMaxCalibrationPlacements> a;
  std::array<Mat3, kMaxCalibrationPlacements> b;
  std::array<double, kMaxCalibrationPlacements> ww{};
  std::size_t m = 0;
  for (std::size_t j = 0; j < n; ++j) {
    if (!active[j] || j == skip) continue;
    a[m] = A[j];
    b[m] = B[j];
    ww[m] = w[j];
    ++m;
  }
  return solveWahba(std::span<const Mat3>(a.data(), m), std::span<const Mat3>(b.data(), m),
                    std::span<const double>(ww.data(), m), R);
}

double residualDeg(const Mat3& R_IC, const Mat3& R_IP, const Mat3& R_CP) {
  Mat3 predicted;
  predicted.noalias() = R_IC * R_CP;
  return rad2deg(rotationAngleBetween(predicted, R_IP));
}

}  // namespace

CalibrationSolveStatus solveExtrinsicCalibration(std::span<const PlacementObservation> obs,
                                                 const ExtrinsicCalibrationOptions& options,
                                                 ExtrinsicCalibrationResult& result) {
  result = ExtrinsicCalibrationResult{};
  const std::size_t n = obs.size();
  if (n < std::max<std::size_t>(options.min_placements, 1) || n > kMaxCalibrationPlacements)
    return CalibrationSolveStatus::kTooFewPlacements;

  std::array<Mat3, kMaxCalibrationPlacements> A;
  std::array<Mat3, kMaxCalibrationPlacements> B;
  std::array<double, kMaxCalibrationPlacements> w{};
  std::array<bool, kMaxCalibrationPlacements> active{};
  for (std::size_t i = 0; i < n; ++i) {
    A[i] = obs[i].R_IP;
    B[i] = obs[i].R_CP;
    w[i] = obs[i].weight;
    active[i] = true;
  }
  constexpr std::size_t kNone = kMaxCalibrationPlacements;
  Mat3 R_all;
  if (!solveSubset(A, B, w, active, n, kNone, R_all)) return CalibrationSolveStatus::kDegenerate;

  // Leave-one-out, one placement at a time: a bad placement pulls the joint fit towards
  // itself and hides part of its own residual; solved without it, its residual shows in
  // full. Removing only the worst per round keeps one bad placement from inflating the
  // leave-one-out residuals of the good ones and getting them named too.
  std::size_t remaining = n;
  std::array<double, kMaxCalibrationPlacements> loo{};
  while (true) {
    std::array<double, kMaxCalibrationPlacements> active_loo{};
    std::size_t m = 0;
    std::size_t worst = kNone;
    for (std::size_t i = 0; i < n; ++i) {
      if (!active[i]) continue;
      Mat3 R_loo;
      if (remaining >= 2) {
        if (!solveSubset(A, B, w, active, n, i, R_loo)) return CalibrationSolveStatus::kDegenerate;
      } else {
        R_loo = R_all;
      }
      loo[i] = residualDeg(R_loo, A[i], B[i]);
      active_loo[m++] = loo[i];
      if (worst == kNone || loo[i] > loo[worst]) worst = i;
    }
    if (remaining < 3) break;  // with two left there is no telling which one is off
    const double median = medianOf(active_loo, m);
    const bool too_big = loo[worst] > options.max_residual_deg;
    const bool unlike_rest =
        loo[worst] > options.median_factor * median && loo[worst] > options.residual_floor_deg;
    if (!too_big && !unlike_rest) break;
    active[worst] = false;
    result.placements[worst].disagrees = true;
    ++result.disagreeing;
    --remaining;
  }

  // R_IC from the placements that agree; every placement's residual against it.
  if (!solveSubset(A, B, w, active, n, kNone, result.R_IC))
    return CalibrationSolveStatus::kDegenerate;
  result.count = n;
  double sq = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    PlacementResult& p = result.placements[i];
    p.residual_deg = residualDeg(result.R_IC, A[i], B[i]);
    p.loo_residual_deg = active[i] ? loo[i] : p.residual_deg;  // removed: fit is without it
    if (active[i]) sq += p.residual_deg * p.residual_deg;
  }
  result.rms_deg = std::sqrt(sq / static_cast<double>(remaining));
  return result.disagreeing == 0 ? CalibrationSolveStatus::kOk
                                 : CalibrationSolveStatus::kDisagreement;
}

Mat3 plateAttitudeFromDegrees(double roll_deg, double pitch_deg, double yaw_deg) {
  return rotationFromEuler321({deg2rad(roll_deg), deg2rad(pitch_deg), deg2rad(yaw_deg)});
}

}  // namespace tagtruth::core
