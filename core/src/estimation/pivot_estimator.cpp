#include "tagtruth/core/estimation/pivot_estimator.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace tagtruth::core {

namespace {

using Mat36 = Eigen::Matrix<double, 3, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

// A weak prior on x (sigma 100 m) so a direction the attitudes seen so far do not fix
// (along a lone rotation axis) gives a large but finite covariance, not a failed solve.
constexpr double kWeakInformation = 1e-4;
constexpr int kPasses = 3;
constexpr int kBlockFrames = 32;  // samples: about a second at 30 fps until the first halving
// The a-posteriori variance factor may narrow the sigma down to this (a tenth).
constexpr double kMinVarianceFactor = 0.01;

// A frame's residual r = t_CB - t_CP + R_CB p_B has covariance S = A cov A^T, where
// A = [-R_CB [p_B]x, I] is its derivative by the pose's rotation and translation; S is
// factored into ldlt. false when S is not positive definite (the frame is left out).
bool factorResidualCovariance(const Mat3& R_CB, const PoseCovariance& cov, const Vec3& p_B,
                              Eigen::LDLT<Mat3>& ldlt) {
  Mat36 A;
  A.leftCols<3>().noalias() = -R_CB * skew(p_B);
  A.rightCols<3>() = Mat3::Identity();
  const Mat3 S = A * cov * A.transpose();
  ldlt.compute(S);
  return ldlt.info() == Eigen::Success && ldlt.isPositive();
}

}  // namespace

const char* pivotStateName(PivotState state) {
  switch (state) {
    case PivotState::kLearning:
      return "learning";
    case PivotState::kLocked:
      return "locked";
    case PivotState::kMoved:
      return "moved";
  }
  return "?";
}

PivotEstimator::PivotEstimator(const PivotEstimatorConfig& config) : config_(config) {
  config_.capacity = std::max(config_.capacity, 8);
  config_.min_frames = std::clamp(config_.min_frames, 3, config_.capacity);
  config_.refit_every = std::max(config_.refit_every, 1);
  config_.moved_frames = std::max(config_.moved_frames, 1);
  config_.drift_fits = std::clamp(config_.drift_fits, 0, kMaxDriftFits);
  samples_.resize(static_cast<std::size_t>(config_.capacity));
  inlier_.resize(static_cast<std::size_t>(config_.capacity), 1);
  reset();
}

void PivotEstimator::reset() {
  state_ = PivotState::kLearning;
  fitted_ = false;
  known_ = false;
  count_ = 0;
  stride_ = 1;
  skipped_ = 0;
  since_fit_ = 0;
  disagreements_ = 0;
  frames_in_fit_ = 0;
  fits_ = 0;
  chi2_per_dof_ = 0.0;
  inflation_ = 1.0;
  residual_sigma_m_ = 0.0;
  drift_count_ = 0;
  drift_next_ = 0;
  prior_ = PivotPrior{};
  prior_.corner_sigma_px = config_.corner_sigma_px;
  prior_.gate_nis = config_.gate_nis;
  prior_.tight_ratio = config_.tight_ratio;
}

void PivotEstimator::setKnown(const Vec3& p_B, const Vec3& p_C, const PoseCovariance& cov) {
  reset();
  prior_.p_B = p_B;
  prior_.p_C = p_C;
  prior_.cov = cov;
  fitted_ = true;
  known_ = true;
  state_ = PivotState::kLocked;
}

Vec3 PivotEstimator::sigmaBody() const {
  return prior_.cov.diagonal().head<3>().cwiseMax(0.0).cwiseSqrt();
}

Vec3 PivotEstimator::sigmaCamera() const {
  return prior_.cov.diagonal().tail<3>().cwiseMax(0.0).cwiseSqrt();
}

PivotEvent PivotEstimator::addFrame(const BodyPoseResult& pose) {
  if (!pose.ok) return PivotEvent::kNone;
  PivotEvent event = PivotEvent::kNone;
  if (state_ == PivotState::kLocked && pose.pivot_checked) {
    if (pose.pivot_consistent) {
      disagreements_ = 0;
    } else if (++disagreements_ >= config_.moved_frames) {
      // Poses in a row the pivot does not explain: either it moved, or a learnt pivot was
      // wrong for attitudes it had not seen yet (its covariance is a linearisation about
      // the attitudes seen). Refitted with these frames, one pivot explaining the old
      // frames and this one means it did not move; a given pivot is not refitted.
      if (!known_) {
        learn(pose);
        if (refitExplains(pose)) {
          disagreements_ = 0;
          ++refits_on_disagreement_;
          return PivotEvent::kNone;
        }
      }
      // The camera or the testbed moved: what was learnt no longer holds.
      const std::uint64_t moves = moves_ + 1;
      reset();
      moves_ = moves;
      state_ = PivotState::kMoved;
      return PivotEvent::kMoved;
    }
    if (known_) return PivotEvent::kNone;  // held as given
    // A learnt pivot learns from a disagreeing pose too, so that a refit can tell a pivot
    // that moved from one that was wrong (refitExplains); after a move they are forgotten.
  }
  learn(pose);
  if (count_ >= config_.min_frames && ++since_fit_ >= config_.refit_every) {
    since_fit_ = 0;
    // The first fit has no earlier one it could have drifted from: a young fit whose
    // frames err alike (the same view) looks as tight as its scatter, so it is not locked
    // before lock_after_fits fits have shown how far it moves.
    if (fit() && state_ != PivotState::kLocked && fits_ >= config_.lock_after_fits &&
        residual_sigma_m_ <= config_.lock_sigma_m) {
      state_ = PivotState::kLocked;
      disagreements_ = 0;
      event = PivotEvent::kLocked;
    }
  }
  return event;
}

bool PivotEstimator::makeSample(const BodyPoseResult& pose, Sample& s) const {
  // A lone tag's pose is often ambiguous; the prediction picked one, and a wrong pick
  // leaves the fit as an outlier.
  if (!pose.has_pose_cov || pose.tags_used < config_.min_tags || pose.corners_used < 4)
    return false;
  // Corner noise: the floor, or the image-only fit's residual per degree of freedom.
  const double n = pose.corners_used;
  double sigma_px = config_.corner_sigma_px;
  if (pose.pivot_used || pose.pivot_checked) {
    sigma_px = std::max(sigma_px, pose.corner_sigma_px);
  } else if (n >= 8) {
    sigma_px = std::max(sigma_px, pose.reprojection_rms_px * std::sqrt(n / (2.0 * n - 6.0)));
  }
  s.R_CB = pose.R_CB_image;
  s.t_CB = pose.t_CB_image;
  s.cov = (sigma_px * sigma_px) * pose.pose_cov_per_px2;
  return s.cov.allFinite() && s.R_CB.allFinite() && s.t_CB.allFinite();
}

bool PivotEstimator::refitExplains(const BodyPoseResult& pose) {
  // pose was just learnt: the fit includes it (when the stride kept it) and the frames
  // before it that disagreed.
  Sample s;
  if (!makeSample(pose, s) || !fit()) return false;
  since_fit_ = 0;
  double nis = 0.0;
  return pivotNis(prior_, s.R_CB, s.t_CB, s.cov, nis) && nis <= prior_.gate_nis;
}

void PivotEstimator::learn(const BodyPoseResult& pose) {
  Sample s;
  if (!makeSample(pose, s)) return;
  latest_R_CB_ = s.R_CB;
  if (++skipped_ < stride_) return;
  skipped_ = 0;
  samples_[static_cast<std::size_t>(count_)] = s;
  inlier_[static_cast<std::size_t>(count_)] = 1;
  if (++count_ < config_.capacity) return;
  // Full: keep every second frame (the newest among them) and from now on every
  // stride-th, so the samples span the whole time since learning began.
  for (int k = 0; 2 * k + 1 < count_; ++k)
    samples_[static_cast<std::size_t>(k)] = samples_[static_cast<std::size_t>(2 * k + 1)];
  count_ /= 2;
  stride_ *= 2;
}

bool PivotEstimator::fit() {
  Vec3 p_B = fitted_ ? prior_.p_B : Vec3::Zero();
  PoseCovariance N;
  Vec6 b;
  Vec6 x = Vec6::Zero();
  double chi2 = 0.0;
  int used = 0;
  for (int k = 0; k < count_; ++k) inlier_[static_cast<std::size_t>(k)] = 1;
  for (int pass = 0; pass < kPasses; ++pass) {
    N = kWeakInformation * PoseCovariance::Identity();
    b.setZero();
    used = 0;
    for (int k = 0; k < count_; ++k) {
      if (inlier_[static_cast<std::size_t>(k)] == 0) continue;
      const Sample& s = samples_[static_cast<std::size_t>(k)];
      // Residual covariance of frame k at the current p_B; its equations J x = -t.
      Eigen::LDLT<Mat3> ldlt;
      if (!factorResidualCovariance(s.R_CB, s.cov, p_B, ldlt)) continue;
      const Mat3 W = ldlt.solve(Mat3::Identity());
      Mat36 J;
      J.leftCols<3>() = s.R_CB;
      J.rightCols<3>() = -Mat3::Identity();
      N.noalias() += J.transpose() * W * J;
      b.noalias() -= J.transpose() * (W * s.t_CB);
      ++used;
    }
    if (used < 3) return false;
    const Eigen::LDLT<PoseCovariance> solver(N);
    if (solver.info() != Eigen::Success || !solver.isPositive()) return false;
    x = solver.solve(b);
    if (!x.allFinite()) return false;
    p_B = x.head<3>();
    // Frames the fit does not explain (a wrong pose that got through) leave the next pass.
    chi2 = 0.0;
    int inliers = 0;
    for (int k = 0; k < count_; ++k) {
      const Sample& s = samples_[static_cast<std::size_t>(k)];
      Eigen::LDLT<Mat3> ldlt;
      if (!factorResidualCovariance(s.R_CB, s.cov, p_B, ldlt)) continue;
      Vec3 r = s.t_CB - x.tail<3>();
      r.noalias() += s.R_CB * p_B;
      const double nis = r.dot(ldlt.solve(r));
      const bool in = nis <= config_.outlier_nis;
      if (pass + 1 < kPasses) inlier_[static_cast<std::size_t>(k)] = in ? 1 : 0;
      if (in) {
        chi2 += nis;
        ++inliers;
      }
    }
    used = inliers;
  }
  if (used < 3) return false;
  const Eigen::LDLT<PoseCovariance> solver(N);
  PoseCovariance cov = solver.solve(PoseCovariance::Identity());
  const int dof = 3 * used - 6;
  chi2_per_dof_ = dof > 0 ? chi2 / dof : 0.0;
  // Consecutive frames see nearly the same view, so their errors (blur, a corner's bias
  // at that attitude) are alike and carry less information than independent ones. The
  // batch-means estimate of that (blocks of kBlockFrames consecutive samples): the squared
  // block sums of the normalised residuals over their plain sum of squares, 1 for
  // independent errors, up to kBlockFrames for errors that persist across a block.
  double block_sq = 0.0, total_sq = 0.0;
  Vec3 block_sum = Vec3::Zero();
  int in_block = 0;
  for (int k = 0; k < count_; ++k) {
    if (inlier_[static_cast<std::size_t>(k)] == 0) continue;
    const Sample& s = samples_[static_cast<std::size_t>(k)];
    Mat36 A;
    A.leftCols<3>().noalias() = -s.R_CB * skew(Vec3(x.head<3>()));
    A.rightCols<3>() = Mat3::Identity();
    const Mat3 S = A * s.cov * A.transpose();
    Vec3 r = s.t_CB - x.tail<3>();
    r.noalias() += s.R_CB * x.head<3>();
    const Vec3 z = r.cwiseQuotient(S.diagonal().cwiseMax(1e-18).cwiseSqrt());
    if (!z.allFinite()) continue;
    total_sq += z.squaredNorm();
    block_sum += z;
    if (++in_block == kBlockFrames) {
      block_sq += block_sum.squaredNorm();
      block_sum.setZero();
      in_block = 0;
    }
  }
  block_sq += block_sum.squaredNorm();
  inflation_ = total_sq > 0.0 ? std::clamp(block_sq / total_sq, 1.0, double(kBlockFrames)) : 1.0;
  // The per-frame covariances know only the corner noise at its assumed figure (the
  // floor, or one frame's residual): the fit's scatter scales them to what is seen, the
  // a-posteriori variance factor of least squares (its dof are hundreds of frames). A
  // larger scatter (layout, intrinsics), or errors shared by consecutive frames, widen the
  // sigma; corners better than the floor narrow it. The pivot's sigma is carried into the
  // attitude sigma every output reports (AttitudeSample::systematic_covariance), so a
  // floor kept on it would overstate that too.
  cov *= std::max(kMinVarianceFactor, chi2_per_dof_ * inflation_);
  // Successive fits of a fixed pivot over growing data differ by about what their
  // covariances lose between them (x_j - x has covariance P_j - P for nested least
  // squares). When they wander by more (errors alike over more than a block: the same
  // view, the same blur, corner biases that depend on the attitude), that excess scatter
  // of the last drift_fits fits about this one is how far this one may still be off, and
  // is added to its covariance; once the estimate settles it goes to zero.
  if (config_.drift_fits > 0) {
    const PoseCovariance own = cov;
    if (drift_count_ > 0) {
      PoseCovariance excess = PoseCovariance::Zero();
      for (int k = 0; k < drift_count_; ++k) {
        const Vec6 d = drift_x_[static_cast<std::size_t>(k)] - x;
        excess.noalias() += d * d.transpose() - (drift_cov_[static_cast<std::size_t>(k)] - own);
      }
      const Eigen::SelfAdjointEigenSolver<PoseCovariance> eig(excess / drift_count_);
      const Vec6 lambda = eig.eigenvalues().cwiseMax(0.0);
      cov.noalias() += eig.eigenvectors() * lambda.asDiagonal() * eig.eigenvectors().transpose();
    }
    drift_x_[static_cast<std::size_t>(drift_next_)] = x;
    drift_cov_[static_cast<std::size_t>(drift_next_)] = own;
    drift_next_ = (drift_next_ + 1) % config_.drift_fits;
    drift_count_ = std::min(drift_count_ + 1, config_.drift_fits);
  }
  if (!cov.allFinite()) return false;
  prior_.p_B = x.head<3>();
  prior_.p_C = x.tail<3>();
  prior_.cov = 0.5 * (cov + cov.transpose());
  fitted_ = true;
  ++fits_;
  frames_in_fit_ = used;
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(pivotResidualCovariance(prior_, latest_R_CB_),
                                                Eigen::EigenvaluesOnly);
  residual_sigma_m_ = std::sqrt(std::max(0.0, eig.eigenvalues().maxCoeff()));
  return true;
}

}  // namespace tagtruth::core
