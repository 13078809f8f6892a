#include "tagtruth/core/vision/corner_modes.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

namespace tagtruth::core {

namespace {

// A class needs this many degrees of freedom pooled before its own variance is used.
constexpr double kMinClassDof = 0.5;
// A solved variance is held at least at this fraction of the white figure.
constexpr double kMinRelativeVariance = 0.01;

}  // namespace

void CornerModePool::update(const CornerModeFit& fit) {
  if (!fit.valid || !fit.coupling.allFinite()) return;
  for (double q : fit.rss_px2)
    if (!std::isfinite(q)) return;
  for (int m = 0; m < kCornerModes; ++m)
    rss_(m) = forgetting_ * rss_(m) + std::max(0.0, fit.rss_px2[static_cast<std::size_t>(m)]);
  coupling_ = forgetting_ * coupling_ + fit.coupling;
  solve();
}

void CornerModePool::solve() {
  const double dof = coupling_.sum();
  white_ = dof > 0.0 ? rss_.sum() / dof : 0.0;
  variance_.setConstant(white_);
  if (!(white_ > 0.0)) return;
  // The residuals are read with the common shift merged into the tags' own shift, and the
  // two share its variance (the residuals can hardly tell them apart; independent tags
  // give them one variance): three classes, E[S q] = (S A S^T) v. Each is solved when it
  // has enough residual; the others stay at the white figure, moved to the right-hand side.
  Eigen::Matrix<double, 3, kCornerModes> S = Eigen::Matrix<double, 3, kCornerModes>::Zero();
  S(0, kModeCommonShift) = S(0, kModeTagShift) = 1.0;
  S(1, kModeGrowth) = 1.0;
  S(2, kModeRest) = 1.0;
  const std::array<int, 3> classes = {kModeTagShift, kModeGrowth, kModeRest};
  const Eigen::Matrix3d A = S * coupling_ * S.transpose();
  Eigen::Vector3d fixed = Eigen::Vector3d::Constant(white_);  // 0 where solved
  std::array<int, 3> index{};
  int k = 0;
  for (int i = 0; i < 3; ++i) {
    if (A.row(i).sum() < kMinClassDof) continue;
    index[static_cast<std::size_t>(k++)] = i;
    fixed(i) = 0.0;
  }
  if (k == 0) return;
  const Eigen::Vector3d rhs = S * rss_ - A * fixed;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 3, 3> A_solved(k, k);
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 3, 1> b(k);
  for (int i = 0; i < k; ++i) {
    b(i) = rhs(index[static_cast<std::size_t>(i)]);
    for (int j = 0; j < k; ++j)
      A_solved(i, j) = A(index[static_cast<std::size_t>(i)], index[static_cast<std::size_t>(j)]);
  }
  const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 3, 1> v = A_solved.partialPivLu().solve(b);
  if (!v.allFinite()) return;
  for (int i = 0; i < k; ++i)
    variance_(classes[static_cast<std::size_t>(index[static_cast<std::size_t>(i)])]) =
        std::max(v(i), kMinRelativeVariance * white_);
  variance_(kModeCommonShift) = variance_(kModeTagShift);
}

void CornerModePool::reset() {
  rss_.setZero();
  coupling_.setZero();
  variance_.setZero();
  white_ = 0.0;
}

double CornerModePool::whiteVariance() const {
  return white_;
}

double CornerModePool::variance(int mode) const {
  return variance_(mode);
}

bool CornerModePool::rotationCovariance(const CornerModeFit& fit, Mat3& cov) const {
  if (!fit.valid || !(white_ > 0.0)) return false;
  Mat3 sum = Mat3::Zero();
  for (int m = 0; m < kCornerModes; ++m)
    sum.noalias() += variance_(m) * fit.rotation_cov_per_px2[static_cast<std::size_t>(m)];
  if (!sum.allFinite()) return false;
  cov = 0.5 * (sum + sum.transpose());
  return true;
}

}  // namespace tagtruth::core
