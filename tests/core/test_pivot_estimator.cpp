// PivotEstimator (core/pivot_estimator.hpp) fed with real joint-pose fits of synthetic
// detections: it learns the pivot with an honest sigma, leaves a lone rotation axis loose,
// keeps what the whole run showed, and flags a moved camera, then learns the new pivot.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "tagtruth/core/estimation/pivot_estimator.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

using namespace tagtruth::core;

namespace {

const Vec3 kPivotB(0.03, -0.02, 0.20);

// Three tags on the camera-facing side and one on top, as on a testbed.
TagLayout testbedLayout() {
  TagLayout layout;
  Mat3 side;
  side.col(0) = Vec3(0.0, 1.0, 0.0);
  side.col(1) = Vec3(0.0, 0.0, -1.0);
  side.col(2) = Vec3(-1.0, 0.0, 0.0);
  const double pos[3][3] = {{-0.1, -0.12, -0.05}, {-0.1, 0.14, 0.02}, {-0.1, 0.0, 0.10}};
  for (int i = 0; i < 3; ++i) {
    TagPlacement t;
    t.id = 40 + i;
    t.size_m = 0.1;
    t.R_BT = side * rotY(deg2rad(10.0 * (i - 1)));
    t.p_B = Vec3(pos[i][0], pos[i][1], pos[i][2]);
    EXPECT_TRUE(layout.add(t));
  }
  return layout;
}

Mat3 nominalR_CB() {
  Mat3 R;
  R << 0, 1, 0, 0, 0, 1, 1, 0, 0;
  return R;
}

struct Scene {
  CameraIntrinsics K;
  TagLayout layout = testbedLayout();
  BodyPoseSolver solver;
  std::mt19937 rng{21};
  Vec3 p_C = Vec3(0.04, 0.10, 1.9);
  Mat3 last_R_CB = Mat3::Identity();  // the truth of the last frame
  Vec3 last_t_CB = Vec3::Zero();
  double noise_px = 0.3;  // corner noise per coordinate

  // Frame k of a wobbling, slowly yawing testbed (wobble false: yaw only).
  BodyPoseResult frame(int k, bool wobble, const PivotPrior* prior,
                       Vec3 body_offset_C = Vec3::Zero()) {
    const double t = k / 30.0;
    const Euler321 e{wobble ? deg2rad(5.0 * std::sin(2.1 * t)) : 0.0,
                     wobble ? deg2rad(4.0 * std::sin(1.3 * t + 0.5)) : 0.0,
                     deg2rad(20.0 * std::sin(0.4 * t))};
    const Mat3 R_CB = nominalR_CB() * rotationFromEuler321(e);
    const Vec3 t_CB = p_C - R_CB * kPivotB + body_offset_C;
    last_R_CB = R_CB;
    last_t_CB = t_CB;
    std::normal_distribution<double> noise(0.0, noise_px);
    DetectionSet det;
    for (const TagPlacement& tag : layout) {
      TagDetection d;
      d.id = tag.id;
      bool ok = true;
      for (int i = 0; i < 4; ++i) {
        Vec2 px;
        ok = ok && projectPoint(
                       K, R_CB * (tag.p_B + tag.R_BT * tagCornerInTag(i, tag.size_m)) + t_CB, px);
        d.corners_px[static_cast<std::size_t>(i)] = px + Vec2(noise(rng), noise(rng));
      }
      if (ok) {
        EXPECT_TRUE(det.push(d));
      }
    }
    BodyPoseResult r;
    EXPECT_TRUE(solver.solve(K, layout, det, &R_CB, prior, r));
    return r;
  }
};

}  // namespace

TEST(PivotEstimator, LearnsThePivotFromTheFirstSecondsWithAnHonestSigma) {
  Scene scene;
  PivotEstimator est;
  int locked_at = -1;
  for (int k = 0; k < 300 && locked_at < 0; ++k)
    if (est.addFrame(scene.frame(k, true, est.prior())) == PivotEvent::kLocked) locked_at = k;
  ASSERT_GE(locked_at, 0) << "never locked";
  EXPECT_EQ(est.state(), PivotState::kLocked);
  ASSERT_NE(est.prior(), nullptr);
  const Vec3 eB = est.pivotInBody() - kPivotB;
  const Vec3 eC = est.pivotInCamera() - scene.p_C;
  std::printf(
      "[ pivot ] locked after %d frames: p_B error %.2f %.2f %.2f mm (sigma %.2f %.2f "
      "%.2f), p_C error %.2f %.2f %.2f mm (sigma %.2f %.2f %.2f), chi2/dof %.2f\n",
      locked_at + 1, eB.x() * 1e3, eB.y() * 1e3, eB.z() * 1e3, est.sigmaBody().x() * 1e3,
      est.sigmaBody().y() * 1e3, est.sigmaBody().z() * 1e3, eC.x() * 1e3, eC.y() * 1e3,
      eC.z() * 1e3, est.sigmaCamera().x() * 1e3, est.sigmaCamera().y() * 1e3,
      est.sigmaCamera().z() * 1e3, est.fitChi2PerDof());
  EXPECT_LE(locked_at, 150);  // within 5 s at 30 fps
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(std::abs(eB[i]), 4.0 * est.sigmaBody()[i] + 1e-4) << "axis " << i;
    EXPECT_LT(std::abs(eC[i]), 4.0 * est.sigmaCamera()[i] + 1e-4) << "axis " << i;
  }
  // What the prior is used for: at the attitudes seen, the pivot's residual is small.
  EXPECT_LT(pivotResidual(*est.prior(), scene.last_R_CB, scene.last_t_CB).norm(),
            4.0 * est.residualSigma() + 1e-3);
}

// Corners far better than the noise floor assumes (0.1 px against 0.3): the fit's own
// scatter (chi-square per dof) narrows the sigma to what a floor of 0.1 px gives, instead
// of keeping the floor's three-times-wider figure (which the pivot's share of the
// attitude sigma then carried into every output).
TEST(PivotEstimator, TheFitsScatterNarrowsASigmaTheNoiseFloorOverstates) {
  Vec3 sigma_C[2];
  for (int run = 0; run < 2; ++run) {
    Scene scene;
    scene.noise_px = 0.1;
    PivotEstimatorConfig config;
    config.corner_sigma_px = run == 0 ? 0.3 : 0.1;
    PivotEstimator est(config);
    for (int k = 0; k < 300; ++k) (void)est.addFrame(scene.frame(k, true, est.prior()));
    ASSERT_NE(est.prior(), nullptr);
    sigma_C[run] = est.sigmaCamera();
    const Vec3 eC = est.pivotInCamera() - scene.p_C;
    for (int i = 0; i < 3; ++i)
      EXPECT_LT(std::abs(eC[i]), 4.0 * sigma_C[run][i] + 1e-5) << "run " << run << " axis " << i;
  }
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(sigma_C[0][i] / sigma_C[1][i], 1.0, 0.3) << "axis " << i;
}

// Errors that persist from frame to frame (the same view, the same blur) carry less
// information than independent ones: a slowly wandering 2 mm error on every pose (about a
// second long) must widen the sigma so the learnt pivot stays within it.
TEST(PivotEstimator, CorrelatedPoseErrorsWidenTheSigma) {
  Scene scene;
  PivotEstimator est;
  std::mt19937 rng(5);
  std::normal_distribution<double> step(0.0, 1.0);
  Vec3 wander = Vec3::Zero();
  int worst_sigmas = 0;
  for (int k = 0; k < 256; ++k) {
    // AR(1), correlation 0.97 per frame, 2 mm stationary sigma.
    wander = 0.97 * wander +
             0.002 * std::sqrt(1.0 - 0.97 * 0.97) * Vec3(step(rng), step(rng), step(rng));
    (void)est.addFrame(scene.frame(k, true, nullptr, wander));
  }
  ASSERT_TRUE(est.fitted());
  const Vec3 eB = est.pivotInBody() - kPivotB;
  const Vec3 eC = est.pivotInCamera() - scene.p_C;
  for (int i = 0; i < 3; ++i) {
    worst_sigmas = std::max(worst_sigmas, static_cast<int>(std::abs(eB[i]) / est.sigmaBody()[i]));
    worst_sigmas = std::max(worst_sigmas, static_cast<int>(std::abs(eC[i]) / est.sigmaCamera()[i]));
  }
  std::printf(
      "[ pivot ] correlated errors: error inflation %.1f, p_C error %.1f %.1f %.1f mm "
      "(sigma %.1f %.1f %.1f), worst %d sigma\n",
      est.errorInflation(), eC.x() * 1e3, eC.y() * 1e3, eC.z() * 1e3, est.sigmaCamera().x() * 1e3,
      est.sigmaCamera().y() * 1e3, est.sigmaCamera().z() * 1e3, worst_sigmas);
  EXPECT_GT(est.errorInflation(), 2.0);
  EXPECT_LT(worst_sigmas, 3);
}

// Yaw alone fixes the pivot's position along the yaw axis (z_B) only through the
// translation noise: the estimate says so with a large sigma there (the fits' wander
// along that axis widens it further: 8 mm from the fits' own covariance, 35-40 mm with
// the drift term), and across it the error stays within 3 sigma. Along the loose axis the
// estimate is at the mercy of the noise and of rounding (33 mm off in a release build,
// 174 mm in the sanitizer build), so only its sigma is checked there.
TEST(PivotEstimator, ALoneRotationAxisLeavesThePivotLooseAlongIt) {
  Scene scene;
  PivotEstimator est;
  for (int k = 0; k < 256; ++k) (void)est.addFrame(scene.frame(k, false, nullptr));
  ASSERT_TRUE(est.fitted());
  const Vec3 eB = est.pivotInBody() - kPivotB;
  std::printf("[ pivot ] yaw only: p_B error %.2f %.2f %.2f mm, sigma %.2f %.2f %.2f mm\n",
              eB.x() * 1e3, eB.y() * 1e3, eB.z() * 1e3, est.sigmaBody().x() * 1e3,
              est.sigmaBody().y() * 1e3, est.sigmaBody().z() * 1e3);
  EXPECT_GT(est.sigmaBody().z(), 5.0 * est.sigmaBody().x());
  EXPECT_GT(est.sigmaBody().z(), 5.0 * est.sigmaBody().y());
  for (int i = 0; i < 2; ++i) EXPECT_LT(std::abs(eB[i]), 3.0 * est.sigmaBody()[i]) << "axis " << i;
}

// The pivot does not move, so frames from the start are as good as the newest: the samples
// kept span the whole run (every second one dropped when full). Wobble first, then a long
// yaw-only stretch: the early tilts still fix the pivot along the yaw axis, where a window
// of the newest frames alone would leave it loose (the test above).
TEST(PivotEstimator, TheSamplesKeptSpanTheWholeRun) {
  Scene scene;
  PivotEstimator est;
  int k = 0;
  for (; k < 200; ++k) (void)est.addFrame(scene.frame(k, true, est.prior()));
  ASSERT_EQ(est.state(), PivotState::kLocked);
  const Vec3 after_wobble = est.sigmaBody();
  for (; k < 1400; ++k) (void)est.addFrame(scene.frame(k, false, est.prior()));
  ASSERT_EQ(est.state(), PivotState::kLocked);
  const Vec3 sigma = est.sigmaBody();
  std::printf(
      "[ pivot ] sigma p_B after 200 frames of wobble %.2f %.2f %.2f mm, after 1200 more of "
      "yaw only %.2f %.2f %.2f mm (%d samples), %.2f mm off\n",
      after_wobble.x() * 1e3, after_wobble.y() * 1e3, after_wobble.z() * 1e3, sigma.x() * 1e3,
      sigma.y() * 1e3, sigma.z() * 1e3, est.framesInFit(),
      (est.pivotInBody() - kPivotB).norm() * 1e3);
  EXPECT_LE(est.framesInFit(), PivotEstimatorConfig{}.capacity);
  // The newest 256 frames alone: sigma z 7.95 mm and the pivot 56 mm off.
  EXPECT_LT(sigma.z(), 3.0 * after_wobble.z());
  EXPECT_LT((est.pivotInBody() - kPivotB).norm(), 0.005);
}

// A pivot given in the configuration is held as given while the poses agree with it, not
// replaced by a fit of those poses (whose own biases may exceed its stated sigma), and is
// still watched: a move is flagged and the pivot then learnt from the poses.
TEST(PivotEstimator, AKnownPivotIsHeldAsGivenAndStillWatched) {
  Scene scene;
  PivotEstimatorConfig config;
  config.moved_frames = 5;
  PivotEstimator est(config);
  // Given 1 mm off the truth with a 2 mm sigma: the poses agree with it.
  const Vec3 given_B = kPivotB + Vec3(0.001, 0.0, 0.0);
  const PoseCovariance cov = 4e-6 * PoseCovariance::Identity();
  est.setKnown(given_B, scene.p_C, cov);
  EXPECT_TRUE(est.known());
  ASSERT_NE(est.prior(), nullptr);
  int k = 0;
  for (; k < 300; ++k)
    ASSERT_EQ(est.addFrame(scene.frame(k, true, est.prior())), PivotEvent::kNone);
  EXPECT_EQ(est.state(), PivotState::kLocked);
  EXPECT_EQ(est.pivotInBody(), given_B);
  EXPECT_EQ(est.pivotInCamera(), scene.p_C);
  EXPECT_EQ(est.covariance(), cov);
  // The camera is knocked 3 cm sideways: flagged, and learnt again.
  scene.p_C += Vec3(0.03, 0.0, 0.0);
  int moved_after = -1;
  for (int i = 0; i < 20 && moved_after < 0; ++i, ++k)
    if (est.addFrame(scene.frame(k, true, est.prior())) == PivotEvent::kMoved) moved_after = i + 1;
  EXPECT_EQ(moved_after, 5);
  EXPECT_FALSE(est.known());
  int relocked = -1;
  for (int i = 0; i < 300 && relocked < 0; ++i, ++k)
    if (est.addFrame(scene.frame(k, true, est.prior())) == PivotEvent::kLocked) relocked = i;
  ASSERT_GE(relocked, 0);
  EXPECT_FALSE(est.known());
  EXPECT_LT(pivotResidual(*est.prior(), scene.last_R_CB, scene.last_t_CB).norm(),
            4.0 * est.residualSigma() + 1e-3);
}

TEST(PivotEstimator, AMovedCameraIsFlaggedAndThePivotLearntAgain) {
  Scene scene;
  PivotEstimatorConfig config;
  config.moved_frames = 5;
  PivotEstimator est(config);
  int k = 0;
  for (; k < 300 && est.state() != PivotState::kLocked; ++k)
    (void)est.addFrame(scene.frame(k, true, est.prior()));
  ASSERT_EQ(est.state(), PivotState::kLocked);
  // A few more frames: a lone outlier does not count as a move.
  for (int i = 0; i < 30; ++i, ++k)
    ASSERT_EQ(est.addFrame(scene.frame(k, true, est.prior())), PivotEvent::kNone);
  // The camera is knocked 3 cm sideways.
  scene.p_C += Vec3(0.03, 0.0, 0.0);
  int moved_after = -1;
  for (int i = 0; i < 20 && moved_after < 0; ++i, ++k) {
    const BodyPoseResult r = scene.frame(k, true, est.prior());
    EXPECT_TRUE(r.pivot_checked);
    EXPECT_FALSE(r.pivot_used);  // the image-only pose stands
    if (est.addFrame(r) == PivotEvent::kMoved) moved_after = i + 1;
  }
  EXPECT_EQ(moved_after, 5);
  EXPECT_EQ(est.state(), PivotState::kMoved);
  EXPECT_EQ(est.prior(), nullptr);
  EXPECT_EQ(est.moves(), 1u);
  // Learnt again at the new place; the flag stays up until then.
  int relocked = -1;
  for (int i = 0; i < 300 && relocked < 0; ++i, ++k) {
    if (est.addFrame(scene.frame(k, true, est.prior())) == PivotEvent::kLocked) relocked = i;
    if (relocked < 0) {
      EXPECT_EQ(est.state(), PivotState::kMoved);
    }
  }
  ASSERT_GE(relocked, 0);
  EXPECT_LT(pivotResidual(*est.prior(), scene.last_R_CB, scene.last_t_CB).norm(),
            4.0 * est.residualSigma() + 1e-3);
}

// A pose error that depends on the view (the same attitude, the same corner biases; 2 mm,
// zero on average over the wobble), which the per-frame covariances do not know: while the
// wobble has not yet filled its range the fits are biased by the attitudes seen so far and
// move as new ones come in, by more than their covariance allows. The excess scatter of
// the last fits (drift_fits) widens the sigma, so the locked pivot's normalised error
// comes down; without it (drift_fits = 0) it is twice as large.
TEST(PivotEstimator, AFitThatWandersMoreThanItsSigmaWidensIt) {
  double nees[2] = {0.0, 0.0};
  int fits[2] = {0, 0};
  for (int run = 0; run < 2; ++run) {
    for (int seed = 0; seed < 4; ++seed) {
      Scene scene;
      scene.rng.seed(100 + seed);
      PivotEstimatorConfig config;
      if (run == 1) config.drift_fits = 0;
      PivotEstimator est(config);
      for (int k = 0; k < 900; ++k) {
        const double t = k / 30.0;
        const double roll = 5.0 * std::sin(2.1 * t), pitch = 4.0 * std::sin(1.3 * t + 0.5);
        const double a = 2.0 * kPi * roll / 5.0, b = 2.0 * kPi * pitch / 4.0;
        const Vec3 view_error = 0.002 * Vec3(std::sin(a), std::sin(b), std::sin(a) * std::cos(b));
        (void)est.addFrame(scene.frame(k, true, est.prior(), view_error));
        if (est.state() != PivotState::kLocked || k % 15 != 0) continue;
        Eigen::Matrix<double, 6, 1> e;
        e.head<3>() = est.pivotInBody() - kPivotB;
        e.tail<3>() = est.pivotInCamera() - scene.p_C;
        nees[run] += e.dot(est.covariance().ldlt().solve(e));
        ++fits[run];
      }
    }
  }
  ASSERT_GT(fits[0], 0);
  ASSERT_GT(fits[1], 0);
  nees[0] /= fits[0];
  nees[1] /= fits[1];
  std::printf(
      "[ pivot ] view-dependent errors: the locked pivot's mean NEES %.1f over %d fits (6 for "
      "an honest sigma), %.1f over %d without the drift term\n",
      nees[0], fits[0], nees[1], fits[1]);
  EXPECT_LT(nees[0], 0.6 * nees[1]);
}

// A young fit whose frames err alike (the same view in the first seconds: on the hard
// preset the library's corner bias on 15-20 px tags) scatters as little as white noise of
// its corners would, so its first fit looks tight while it is off (hard: p_B 130 mm off at
// 1.9 s with sigma 10 mm). How far it is off shows only as new views move the next fit.
// Here the pose's translation errs by 2 mm as a function of the view, as in the test above:
// locked at its first fit, the pivot's residual at the latest attitude is far outside its
// sigma; no lock before the second fit (lock_after_fits = 2, the default) leaves it at
// most half as far out.
TEST(PivotEstimator, AYoungFitIsNotLockedBeforeItsDriftHasBeenSeen) {
  double nis_at_lock[2] = {0.0, 0.0};
  int locked_at[2] = {0, 0};
  constexpr int kSeeds = 6;
  for (int run = 0; run < 2; ++run) {
    for (int seed = 0; seed < kSeeds; ++seed) {
      Scene scene;
      scene.rng.seed(300 + seed);
      PivotEstimatorConfig config;
      if (run == 1) config.lock_after_fits = 1;
      PivotEstimator est(config);
      int k = 0;
      for (; k < 300; ++k) {
        const double t = k / 30.0;
        const double roll = 5.0 * std::sin(2.1 * t), pitch = 4.0 * std::sin(1.3 * t + 0.5);
        const double a = 2.0 * kPi * roll / 5.0 + seed, b = 2.0 * kPi * pitch / 4.0 + seed;
        const Vec3 view_error = 0.002 * Vec3(std::sin(a), std::sin(b), std::sin(a) * std::cos(b));
        if (est.addFrame(scene.frame(k, true, est.prior(), view_error)) == PivotEvent::kLocked)
          break;
      }
      ASSERT_EQ(est.state(), PivotState::kLocked) << run << " " << seed;
      const Vec3 r =
          pivotResidual(*est.prior(), scene.last_R_CB, scene.p_C - scene.last_R_CB * kPivotB);
      nis_at_lock[run] +=
          r.dot(pivotResidualCovariance(*est.prior(), scene.last_R_CB).ldlt().solve(r));
      locked_at[run] += k + 1;
    }
  }
  std::printf(
      "[ pivot ] poses alike in the first seconds: the pivot's residual NIS at its lock %.1f "
      "(3 for an honest sigma), locked after %.0f frames on average; %.1f after %.0f frames "
      "when locked at its first fit\n",
      nis_at_lock[0] / kSeeds, double(locked_at[0]) / kSeeds, nis_at_lock[1] / kSeeds,
      double(locked_at[1]) / kSeeds);
  EXPECT_GT(locked_at[0], locked_at[1]);
  EXPECT_LT(nis_at_lock[0], 0.5 * nis_at_lock[1]);
}

// Before a move is flagged the pivot is refitted with the disagreeing poses: a learnt
// pivot that was wrong for attitudes it had not seen is explained by the refit, a moved
// one is not. The refit must not hide a real move of a centimetre: the disagreeing frames
// are a handful against hundreds that agree on the old place. (Smaller knocks come near
// what one pose's check sees at 0.3 px here: 5 mm is flagged after 8 frames in a release
// build and 16 in the sanitizer build, as poses that happen to agree reset the count; 2 mm
// is never flagged. In neither is a refit tried.)
TEST(PivotEstimator, ARefitBeforeFlaggingAMoveDoesNotHideASmallOne) {
  for (const double knock_m : {0.01, 0.03}) {
    Scene scene;
    PivotEstimator est;
    int k = 0;
    for (; k < 300; ++k) (void)est.addFrame(scene.frame(k, true, est.prior()));
    ASSERT_EQ(est.state(), PivotState::kLocked);
    const std::uint64_t refits_before = est.refitsOnDisagreement();
    scene.p_C += Vec3(0.0, knock_m, 0.0);
    int moved_after = -1;
    for (int i = 0; i < 60 && moved_after < 0; ++i, ++k)
      if (est.addFrame(scene.frame(k, true, est.prior())) == PivotEvent::kMoved)
        moved_after = i + 1;
    std::printf("[ pivot ] camera knocked %.0f mm: flagged after %d frames, %llu refits first\n",
                knock_m * 1e3, moved_after,
                static_cast<unsigned long long>(est.refitsOnDisagreement() - refits_before));
    EXPECT_GT(moved_after, 0) << knock_m;
    EXPECT_LE(moved_after, 10) << knock_m;
  }
}
