#include "tagtruth/core/estimation/carried_error.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace tagtruth::core {

CarriedErrorEstimator::CarriedErrorEstimator(CarriedErrorConfig config) : config_(config) {
  reset();
}

void CarriedErrorEstimator::reset() {
  nis_sum_ = 3.0 * config_.prior_count;
  count_ = config_.prior_count;
  fraction_ = 0.0;
}

void CarriedErrorEstimator::addInnovation(double nis) {
  if (!std::isfinite(nis) || nis < 0.0) return;
  nis_sum_ = config_.forgetting * nis_sum_ + nis;
  count_ = config_.forgetting * count_ + 1.0;
  fraction_ = std::clamp(1.0 - nis_sum_ / (3.0 * count_), 0.0, config_.max_fraction);
}

Mat3 carriedCovariance(double fraction, const Mat3& R, const Mat3& P) {
  if (!(fraction > 0.0)) return Mat3::Zero();
  const Mat3 D = fraction * (R - P);
  const Eigen::SelfAdjointEigenSolver<Mat3> es(0.5 * (D + D.transpose()));
  if (es.info() != Eigen::Success) return Mat3::Zero();
  const Mat3 out = es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).asDiagonal() *
                   es.eigenvectors().transpose();
  return out.allFinite() ? out : Mat3::Zero();
}

}  // namespace tagtruth::core
