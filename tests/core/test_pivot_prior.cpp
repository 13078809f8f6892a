// The pivot prior in the joint pose solve (core/pivot_prior.hpp, BodyPoseSolver step 5):
// synthetic detections of a testbed that turns about a pivot off B's origin, seen by the
// DESIGN.md camera. Measures single- and two-tag attitude accuracy with and without it.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "tagtruth/core/estimation/pivot_prior.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

using namespace tagtruth::core;

namespace {

// The pivot 0.15 m below the tags' origin, the camera 1.8 m away (p_C).
const Vec3 kPriorPivotB(0.02, -0.01, 0.15);
const Vec3 kPriorPivotC(0.05, -0.03, 1.8);

// Tags on the camera-facing side (outward normal -x_B), tilted a little.
TagLayout sideLayout(int count) {
  const double pos[3][3] = {{0.0, -0.12, -0.05}, {0.0, 0.14, 0.02}, {0.05, 0.0, 0.12}};
  const double tilt_deg[3] = {12.0, -18.0, 6.0};
  TagLayout layout;
  for (int i = 0; i < count; ++i) {
    TagPlacement t;
    t.id = 30 + i;
    t.size_m = 0.1;
    Mat3 R;
    R.col(0) = Vec3(0.0, 1.0, 0.0);
    R.col(1) = Vec3(0.0, 0.0, -1.0);
    R.col(2) = Vec3(-1.0, 0.0, 0.0);
    t.R_BT = R * rotY(deg2rad(tilt_deg[i]));
    t.p_B = Vec3(pos[i][0], pos[i][1], pos[i][2]);
    EXPECT_TRUE(layout.add(t));
  }
  return layout;
}

Mat3 facingR_CB() {
  Mat3 R;
  R << 0, 1, 0, 0, 0, 1, 1, 0, 0;
  return R;
}

// Attitude within the tower's limits; the translation that keeps the pivot fixed.
void pivotingPose(std::mt19937& rng, Mat3& R_CB, Vec3& t_CB) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Euler321 e{deg2rad(10.0 * u(rng)), deg2rad(10.0 * u(rng)), deg2rad(30.0 * u(rng))};
  R_CB = facingR_CB() * rotationFromEuler321(e);
  t_CB = kPriorPivotC - R_CB * kPriorPivotB;
}

bool render(const CameraIntrinsics& K, const TagLayout& layout, const Mat3& R_CB, const Vec3& t_CB,
            double noise_px, std::mt19937& rng, DetectionSet& out) {
  std::normal_distribution<double> noise(0.0, noise_px);
  out.clear();
  for (const TagPlacement& tag : layout) {
    TagDetection d;
    d.id = tag.id;
    for (int i = 0; i < 4; ++i) {
      Vec2 px;
      if (!projectPoint(K, R_CB * (tag.p_B + tag.R_BT * tagCornerInTag(i, tag.size_m)) + t_CB, px))
        return false;
      d.corners_px[static_cast<std::size_t>(i)] = px + Vec2(noise(rng), noise(rng));
    }
    if (!out.push(d)) return false;
  }
  return true;
}

PivotPrior knownPivot(double sigma_m) {
  PivotPrior p;
  p.p_B = kPriorPivotB;
  p.p_C = kPriorPivotC;
  p.cov = (sigma_m * sigma_m) * PoseCovariance::Identity();
  p.corner_sigma_px = 0.3;
  return p;
}

struct Accuracy {
  double sum_deg = 0.0;
  double sum_sq = 0.0;
  int n = 0;
  void add(double deg) {
    sum_deg += deg;
    sum_sq += deg * deg;
    ++n;
  }
  double mean() const { return sum_deg / n; }
  double rms() const { return std::sqrt(sum_sq / n); }
};

}  // namespace

// The figure the prior is for: a lone tag's attitude is weak in tilt because the tilt
// trades against the translation; with the pivot fixing the translation it is not.
TEST(PivotPrior, ImprovesSingleAndTwoTagAttitude) {
  const CameraIntrinsics K;  // 1280x720, f = 920
  BodyPoseSolver solver;
  for (int tags : {1, 2}) {
    const TagLayout layout = sideLayout(tags);
    std::mt19937 rng(static_cast<unsigned>(7 + tags));
    Accuracy without, with;
    int prior_used = 0, rotation_only = 0;
    for (int trial = 0; trial < 400; ++trial) {
      Mat3 R_CB;
      Vec3 t_CB;
      pivotingPose(rng, R_CB, t_CB);
      DetectionSet det;
      if (!render(K, layout, R_CB, t_CB, 0.3, rng, det)) continue;
      // The filter's prediction, 1 deg off, picks between a lone tag's two poses.
      const Mat3 predicted = R_CB * expSO3(Vec3(0.01, -0.01, 0.01));
      BodyPoseResult a, b;
      ASSERT_TRUE(solver.solve(K, layout, det, &predicted, a));
      const PivotPrior prior = knownPivot(0.0005);
      ASSERT_TRUE(solver.solve(K, layout, det, &predicted, &prior, b));
      EXPECT_TRUE(b.pivot_checked);
      prior_used += b.pivot_used ? 1 : 0;
      rotation_only += b.pivot_rotation_only ? 1 : 0;
      without.add(rad2deg(rotationAngleBetween(a.R_CB, R_CB)));
      with.add(rad2deg(rotationAngleBetween(b.R_CB, R_CB)));
    }
    ASSERT_GT(without.n, 300);
    // A lone tag keeps one weak axis even with its translation pinned: turning about the
    // pivot moves it mostly in depth, which changes its 51 px image by a fraction of a
    // pixel per degree. Two tags gain more.
    std::printf(
        "[ pivot prior ] %d tag(s) of 0.1 m at 1.8 m, 0.3 px noise, pivot known to 0.5 mm, %d "
        "trials: attitude error without prior mean %.3f rms %.3f deg; with prior mean %.3f "
        "rms %.3f deg (prior used %d, rotation only %d)\n",
        tags, without.n, without.mean(), without.rms(), with.mean(), with.rms(), prior_used,
        rotation_only);
    EXPECT_GE(prior_used, without.n * 95 / 100);  // consistent poses pass the test
    EXPECT_LT(with.rms(), (tags == 1 ? 0.85 : 0.7) * without.rms());
    EXPECT_LT(with.mean(), (tags == 1 ? 0.75 : 0.7) * without.mean());
  }
}

// A prior far tighter than what the image says about the translation: rotation only, and
// the translation is exactly the pivot's.
TEST(PivotPrior, TightPriorSolvesForRotationOnly) {
  const CameraIntrinsics K;
  BodyPoseSolver solver;
  const TagLayout layout = sideLayout(1);
  std::mt19937 rng(3);
  Mat3 R_CB;
  Vec3 t_CB;
  pivotingPose(rng, R_CB, t_CB);
  DetectionSet det;
  ASSERT_TRUE(render(K, layout, R_CB, t_CB, 0.2, rng, det));
  const PivotPrior prior = knownPivot(1e-6);
  BodyPoseResult r;
  ASSERT_TRUE(solver.solve(K, layout, det, &R_CB, &prior, r));
  EXPECT_TRUE(r.pivot_used);
  EXPECT_TRUE(r.pivot_rotation_only);
  EXPECT_LT((r.t_CB - (kPriorPivotC - r.R_CB * kPriorPivotB)).norm(), 1e-12);
  // The constrained minimum: it explains the corners at least as well as the truth.
  Vec3 points[4];
  Vec2 observed[4];
  const TagPlacement& tag = layout[0];
  for (int i = 0; i < 4; ++i) {
    points[i] = tag.p_B + tag.R_BT * tagCornerInTag(i, tag.size_m);
    observed[i] = det.items[0].corners_px[static_cast<std::size_t>(i)];
  }
  EXPECT_LE(reprojectionCost(K, points, observed, 4, 0.0, r.R_CB, r.t_CB),
            reprojectionCost(K, points, observed, 4, 0.0, R_CB, t_CB) + 1e-9);
  EXPECT_TRUE(r.has_covariance);
}

// A bumped testbed: the body 4 cm off the pivot. The image-only pose disagrees with the
// pivot, keeps its own translation, and says so.
TEST(PivotPrior, PoseThatDisagreesWithThePivotKeepsTheImagePose) {
  const CameraIntrinsics K;
  BodyPoseSolver solver;
  const TagLayout layout = sideLayout(2);
  std::mt19937 rng(5);
  int disagreed = 0;
  for (int trial = 0; trial < 50; ++trial) {
    Mat3 R_CB;
    Vec3 t_CB;
    pivotingPose(rng, R_CB, t_CB);
    t_CB += Vec3(0.04, 0.0, 0.0);
    DetectionSet det;
    ASSERT_TRUE(render(K, layout, R_CB, t_CB, 0.3, rng, det));
    const PivotPrior prior = knownPivot(0.0005);
    BodyPoseResult r;
    ASSERT_TRUE(solver.solve(K, layout, det, &R_CB, &prior, r));
    EXPECT_TRUE(r.pivot_checked);
    if (r.pivot_consistent) continue;
    ++disagreed;
    EXPECT_FALSE(r.pivot_used);
    EXPECT_LT((r.t_CB - t_CB).norm(), 0.03);  // the image's own depth error, not the pivot's 4 cm
    EXPECT_EQ(r.t_CB, r.t_CB_image);
  }
  EXPECT_EQ(disagreed, 50);
}

// The test statistic is honest: for poses that do turn about the pivot its mean is the
// chi-square's 3 (so the gate's probability means what it says).
TEST(PivotPrior, NisOfConsistentPosesIsChiSquareWithThreeDof) {
  const CameraIntrinsics K;
  BodyPoseSolver solver;
  const TagLayout layout = sideLayout(2);
  std::mt19937 rng(11);
  double sum = 0.0;
  int n = 0, beyond_gate = 0;
  for (int trial = 0; trial < 600; ++trial) {
    Mat3 R_CB;
    Vec3 t_CB;
    pivotingPose(rng, R_CB, t_CB);
    DetectionSet det;
    if (!render(K, layout, R_CB, t_CB, 0.3, rng, det)) continue;
    // The pivot exactly known: the statistic then carries the image's noise alone.
    PivotPrior prior = knownPivot(1e-7);
    BodyPoseResult r;
    ASSERT_TRUE(solver.solve(K, layout, det, &R_CB, &prior, r));
    ASSERT_TRUE(r.pivot_checked);
    sum += r.pivot_nis;
    beyond_gate += r.pivot_consistent ? 0 : 1;
    ++n;
  }
  ASSERT_GT(n, 500);
  std::printf("[ pivot prior ] NIS of %d consistent two-tag poses: mean %.2f, %d beyond the gate\n",
              n, sum / n, beyond_gate);
  // The corner noise assumed (0.3 px, or the fit's residual when larger) matches the
  // noise rendered, so the mean sits near 3, a little below (the larger of the two);
  // its standard error here is about 0.1.
  EXPECT_GT(sum / n, 2.3);
  EXPECT_LT(sum / n, 3.5);
  EXPECT_LE(beyond_gate, 3);
}

// The attitude covariance of a fit with the prior, in its two parts, against Monte-Carlo
// refits: the pixels' noise alone (an exact pivot), and the pivot's own error alone (exact
// pixels). The second is the same in every frame while the pivot holds, so the filter
// must not average it away (AttitudeSample::systematic_covariance).
TEST(PivotPrior, RotationCovarianceSplitsIntoPixelNoiseAndThePivotsOwnError) {
  const CameraIntrinsics K;
  const TagLayout layout = sideLayout(2);
  std::mt19937 rng(11);
  Mat3 R_true;
  Vec3 t_true;
  pivotingPose(rng, R_true, t_true);
  Vec3 points[8];
  Vec2 exact[8];
  int n = 0;
  for (const TagPlacement& tag : layout)
    for (int i = 0; i < 4; ++i, ++n) {
      points[n] = tag.p_B + tag.R_BT * tagCornerInTag(i, tag.size_m);
      ASSERT_TRUE(projectPoint(K, R_true * points[n] + t_true, exact[n]));
    }
  constexpr double kSigmaPx = 0.3;
  for (const bool rotation_only : {false, true}) {
    // Rotation only needs a pivot far tighter than the image's translation; the joint fit
    // one that weighs about as much as the pixels.
    const double sigma_m = rotation_only ? 0.0003 : 0.004;
    const PivotPrior prior = knownPivot(sigma_m);
    Mat3 white, systematic;
    ASSERT_TRUE(pivotRotationCovariance(K, points, n, R_true, t_true, prior, kSigmaPx,
                                        rotation_only, white, &systematic));
    std::normal_distribution<double> unit(0.0, 1.0);
    Mat3 from_pixels = Mat3::Zero(), from_pivot = Mat3::Zero();
    constexpr int kTrials = 1500;
    for (int trial = 0; trial < kTrials; ++trial) {
      // Pixel noise, exact pivot.
      Vec2 noisy[8];
      for (int i = 0; i < n; ++i) noisy[i] = exact[i] + kSigmaPx * Vec2(unit(rng), unit(rng));
      Mat3 R = R_true;
      Vec3 t = t_true;
      ASSERT_GE(
          refinePoseWithPivot(K, points, noisy, n, 0.0, 50, prior, kSigmaPx, rotation_only, R, t),
          0);
      Vec3 w = logSO3(R_true.transpose() * R);
      from_pixels += w * w.transpose();
      // Exact pixels, the pivot off by a draw from its covariance.
      PivotPrior off = prior;
      for (int k = 0; k < 3; ++k) {
        off.p_B[k] += sigma_m * unit(rng);
        off.p_C[k] += sigma_m * unit(rng);
      }
      R = R_true;
      t = t_true;
      ASSERT_GE(
          refinePoseWithPivot(K, points, exact, n, 0.0, 50, off, kSigmaPx, rotation_only, R, t), 0);
      w = logSO3(R_true.transpose() * R);
      from_pivot += w * w.transpose();
    }
    from_pixels /= kTrials;
    from_pivot /= kTrials;
    const Mat3 predicted_pixels = (kSigmaPx * kSigmaPx) * white;
    std::printf(
        "[ pivot split ] %s: pixel part trace %.3g (Monte Carlo %.3g), pivot part trace "
        "%.3g (Monte Carlo %.3g) rad^2\n",
        rotation_only ? "rotation only" : "joint", predicted_pixels.trace(), from_pixels.trace(),
        systematic.trace(), from_pivot.trace());
    EXPECT_NEAR(predicted_pixels.trace() / from_pixels.trace(), 1.0, 0.12);
    EXPECT_NEAR(systematic.trace() / from_pivot.trace(), 1.0, 0.12);
    // Neither part is negligible here: both matter to an honest sigma.
    EXPECT_GT(systematic.trace(), 0.1 * predicted_pixels.trace());
  }
}

// A covariance read from a file: within 1e-6 of symmetric is symmetrised (in place too),
// beyond it refused; symmetric but not positive definite refused.
TEST(PivotPrior, CovarianceFromAFileMustBeSymmetricAndPositiveDefinite) {
  PoseCovariance c = PoseCovariance::Identity() * 1e-6;
  c(0, 1) = 2e-7;
  c(1, 0) = 2e-7 + 1e-13;  // within 1e-6 of the largest diagonal entry
  PoseCovariance out = PoseCovariance::Zero();
  ASSERT_EQ(checkPivotCovariance(c, out), PivotCovarianceCheck::kOk);
  EXPECT_DOUBLE_EQ(out(0, 1), out(1, 0));
  EXPECT_NEAR(out(0, 1), 2e-7, 1e-12);
  ASSERT_EQ(checkPivotCovariance(c, c), PivotCovarianceCheck::kOk);  // in place
  EXPECT_DOUBLE_EQ(c(0, 1), c(1, 0));

  PoseCovariance skew = PoseCovariance::Identity() * 1e-6;
  skew(2, 3) = 1e-7;  // 1e-7 against 0: far beyond 1e-6 of 1e-6
  EXPECT_EQ(checkPivotCovariance(skew, out), PivotCovarianceCheck::kNotSymmetric);

  PoseCovariance indefinite = PoseCovariance::Identity() * 1e-6;
  indefinite(4, 4) = -1e-6;
  EXPECT_EQ(checkPivotCovariance(indefinite, out), PivotCovarianceCheck::kNotPositiveDefinite);
  EXPECT_EQ(checkPivotCovariance(PoseCovariance::Zero(), out),
            PivotCovarianceCheck::kNotPositiveDefinite);
}
