// Learns the air bearing's pivot from the joint poses of the first seconds of motion, and
// watches it afterwards (DESIGN.md "Use what the facility fixes").
//
// The testbed turns about a point fixed in B (p_B) and in C (p_C): every frame k gives
//   R_CB,k p_B - p_C = -t_CB,k,
// three linear equations in the six unknowns x = [p_B; p_C]. Over frames of different
// attitudes they fix x (a single rotation axis leaves x free along that axis; the
// estimate's covariance then says so and the prior stays loose for tilts not yet seen).
// Each frame's equations are weighed by the inverse covariance of its residual,
// A_k Sigma_k A_k^T with A_k = [-R_k [p_B]x, I] and Sigma_k the image-only pose's
// covariance (BodyPoseResult::pose_cov_per_px2 times the corner noise squared); the
// weights depend on p_B, so the fit is iterated (three passes), leaving out frames whose
// residual NIS exceeds outlier_nis. Its covariance is the inverse normal matrix, scaled up
// by the fit's chi-square per degree of freedom times a batch-means factor (how much the
// residuals of consecutive samples are alike, blocks of 32), when that exceeds 1
// (the per-frame covariances know neither the layout's or the intrinsics' errors nor that
// consecutive frames' errors are alike).
//
// States: kLearning (no prior yet) -> kLocked once the pivot's residual sigma at the
// latest attitude is at most lock_sigma_m, from the lock_after_fits-th fit on (the first
// has no drift to show); while locked, frames that agree with it keep
// refining it. kMoved: moved_frames poses in a row disagreed with the pivot (their NIS,
// from BodyPoseSolver, above PivotPrior::gate_nis) -- a moved camera or a bumped testbed.
// The prior is dropped and the pivot learnt again from the frames after the move; the
// state stays kMoved until it locks again, so the flag stays visible.
//
// The samples kept span the whole time since learning began: when capacity are held, every
// second one is dropped and from then on only every second frame learnt from is kept (then
// every fourth, ...). The pivot does not move, so an early frame is as good as a new one,
// and a window of the newest frames alone lets the estimate wander with the attitudes in
// it (bench_filter_mc, hard preset: p_B off by 1 to 4 mm as the window slides, which the
// replay's second pass, run_smoother.hpp, would then hold for the whole run).
// Fixed storage: capacity frames, allocated at construction; addFrame() allocates nothing.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "tagtruth/core/estimation/pivot_prior.hpp"
#include "tagtruth/core/vision/body_pose.hpp"

namespace tagtruth::core {

struct PivotEstimatorConfig {
  int capacity = 256;            // samples kept for the fit (spread over the whole run)
  int min_frames = 45;           // frames before the first fit (1.5 s at 30 fps)
  int refit_every = 15;          // frames between fits
  double lock_sigma_m = 0.002;   // lock when the pivot residual's sigma is at most this
  int min_tags = 1;              // frames from fewer tags are not learnt from
  double outlier_nis = 16.27;    // chi-square 3 dof, 0.999: a frame left out of the fit
  int moved_frames = 5;          // poses in a row that disagree: the pivot moved
  double corner_sigma_px = 0.3;  // corner noise floor (the fit's residual when larger)
  double gate_nis = 21.11;       // PivotPrior::gate_nis of the prior handed out
  double tight_ratio = 0.1;      // PivotPrior::tight_ratio
  int drift_fits = 12;           // the last fits whose excess scatter widens the newest (0: off)
  int lock_after_fits = 2;       // fits before a lock: the first has no drift to show yet
};

enum class PivotState : std::uint8_t { kLearning = 0, kLocked = 1, kMoved = 2 };
[[nodiscard]] const char* pivotStateName(PivotState state);

enum class PivotEvent : std::uint8_t { kNone, kLocked, kMoved };

class PivotEstimator {
 public:
  explicit PivotEstimator(const PivotEstimatorConfig& config = {});

  // One frame's pose (ok or not). Learns from the image-only pose when it may, counts
  // disagreements while locked. Returns what changed.
  PivotEvent addFrame(const BodyPoseResult& pose);

  // The prior for the next frame's pose solve; null unless locked.
  [[nodiscard]] const PivotPrior* prior() const {
    return state_ == PivotState::kLocked ? &prior_ : nullptr;
  }
  [[nodiscard]] PivotState state() const { return state_; }
  // The last fit (valid once fitted() is true, also after a move until the next fit).
  [[nodiscard]] bool fitted() const { return fitted_; }
  [[nodiscard]] const Vec3& pivotInBody() const { return prior_.p_B; }
  [[nodiscard]] const Vec3& pivotInCamera() const { return prior_.p_C; }
  [[nodiscard]] const PoseCovariance& covariance() const { return prior_.cov; }
  // 1-sigma of p_B and p_C per axis, metres.
  [[nodiscard]] Vec3 sigmaBody() const;
  [[nodiscard]] Vec3 sigmaCamera() const;
  // The pivot residual's largest sigma at the latest learnt attitude (what lock_sigma_m
  // is compared with), metres.
  [[nodiscard]] double residualSigma() const { return residual_sigma_m_; }
  [[nodiscard]] int framesInFit() const { return frames_in_fit_; }
  [[nodiscard]] double fitChi2PerDof() const { return chi2_per_dof_; }
  // How much consecutive frames' errors are alike: the batch-means variance factor of
  // the fit's normalised residuals (1 independent .. 32 shared over a block of 32 samples).
  [[nodiscard]] double errorInflation() const { return inflation_; }
  [[nodiscard]] std::uint64_t moves() const { return moves_; }
  // Times moved_frames poses in a row disagreed with the learnt pivot but a refit with
  // them explained them and the earlier frames alike: the pivot was wrong, not moved.
  [[nodiscard]] std::uint64_t refitsOnDisagreement() const { return refits_on_disagreement_; }

  // A known pivot (from the configuration): locked at once, and held as given: it is
  // watched (a move is flagged, and the pivot is then learnt from the poses) but not
  // refitted from poses whose own errors may be larger than its stated sigma.
  void setKnown(const Vec3& p_B, const Vec3& p_C, const PoseCovariance& cov);
  [[nodiscard]] bool known() const { return known_; }
  // Forgets everything learnt (state kLearning).
  void reset();

 private:
  struct Sample {
    Mat3 R_CB = Mat3::Identity();
    Vec3 t_CB = Vec3::Zero();
    PoseCovariance cov = PoseCovariance::Zero();  // rad^2, m^2
  };
  // A pose as a sample (the image-only pose, its covariance at the corner noise); false
  // when it is not to be learnt from.
  bool makeSample(const BodyPoseResult& pose, Sample& s) const;
  void learn(const BodyPoseResult& pose);
  // Refits (the pose already learnt) and tells whether the new fit explains the pose.
  bool refitExplains(const BodyPoseResult& pose);
  // Fits x over the stored samples; true when the fit worked (prior_ updated).
  bool fit();

  PivotEstimatorConfig config_;
  PivotState state_ = PivotState::kLearning;
  PivotPrior prior_;
  bool fitted_ = false;
  bool known_ = false;           // setKnown's pivot, held until a move
  std::vector<Sample> samples_;  // ring of capacity, sized at construction
  std::vector<unsigned char> inlier_;
  int count_ = 0;    // samples_[0, count_) in time order
  int stride_ = 1;   // every stride_-th frame learnt from is kept
  int skipped_ = 0;  // frames since the last one kept
  int since_fit_ = 0;
  int disagreements_ = 0;
  int frames_in_fit_ = 0;
  int fits_ = 0;  // fits since learning began
  double chi2_per_dof_ = 0.0;
  double inflation_ = 1.0;
  double residual_sigma_m_ = 0.0;
  std::uint64_t moves_ = 0;
  std::uint64_t refits_on_disagreement_ = 0;
  Mat3 latest_R_CB_ = Mat3::Identity();
  static constexpr int kMaxDriftFits = 32;
  // The last drift_fits fits (a ring): x = [p_B; p_C] and its covariance before the drift.
  std::array<Eigen::Matrix<double, 6, 1>, kMaxDriftFits> drift_x_{};
  std::array<PoseCovariance, kMaxDriftFits> drift_cov_{};
  int drift_count_ = 0;
  int drift_next_ = 0;
};

}  // namespace tagtruth::core
