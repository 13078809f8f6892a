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
  // The residuals are read with the common shift merged into the tags' own shift (the
  // residuals can hardly tell them apart; independent tags give them one variance):
  // three classes, each solved when it has enough residual, the others held at the
  // white figure on the right-hand side.
  constexpr int kSolved = 3;
  const std::array<int, kSolved> classes = {kModeTagShift, kModeGrowth, kModeRest};
  Eigen::Matrix3d merged;
  Eigen::Vector3d energy;
  for (int i = 0; i < kSolved; ++i) {
    const int m = classes[static_cast<std::size_t>(i)];
    energy(i) = rss_(m) + (m == kModeTagShift ? rss_(kModeCommonShift) : 0.0);
    for (int j = 0; j < kSolved; ++j) {
      const int c = classes[static_cast<std::size_t>(j)];
      double a = coupling_(m, c);
      if (c == kModeTagShift) a += coupling_(m, kModeCommonShift);
      if (m == kModeTagShift) {
        a += coupling_(kModeCommonShift, c);
        if (c == kModeTagShift) a += coupling_(kModeCommonShift, kModeCommonShift);
      }
      merged(i, j) = a;
    }
  }
  std::array<int, kSolved> index{};
  int k = 0;
  for (int i = 0; i < kSolved; ++i)
    if (merged.row(i).sum() >= kMinClassDof) index[static_cast<std::size_t>(k++)] = i;
  if (k == 0) return;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kSolved, kSolved> A(k, k);
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kSolved, 1> b(k);
  for (int i = 0; i < k; ++i) {
    const int row = index[static_cast<std::size_t>(i)];
    b(i) = energy(row) - merged.row(row).sum() * white_;
    for (int j = 0; j < k; ++j) {
      const int col = index[static_cast<std::size_t>(j)];
      A(i, j) = merged(row, col);
      b(i) += merged(row, col) * white_;
    }
  }
  const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kSolved, 1> v = A.partialPivLu().solve(b);
  if (!v.allFinite()) return;
  for (int i = 0; i < k; ++i)
    variance_(classes[static_cast<std::size_t>(index[static_cast<std::size_t>(i)])]) =
        std::max(v(i), kMinRelativeVariance * white_);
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

double CornerModePool::dof(int mode) const {
  return coupling_.row(mode).sum();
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
