// Joint multi-tag body pose (docs/frames-and-pose.md) on synthetic detections projected from known
// body poses through the DESIGN.md camera, and the inertial chain R_IB = R_IC * R_CB.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "../support/body_frames.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

using namespace tagtruth::core;
using tagtruth::testing::nominalR_CB;
using tagtruth::testing::sideFaceR_BT;

namespace {

constexpr double kTagSize = 0.1;

CameraIntrinsics designCamera(bool distorted) {
  CameraIntrinsics K;  // DESIGN.md: 1280x720, fx = fy = 920
  if (distorted) K.distortion = {0.1, -0.2, 0.0, 0.0, 0.0};
  return K;
}

// Six 0.1 m tags on the camera-facing side of a ~0.5 m testbed, at different depths and
// tilted by up to 25 deg (a testbed is not one flat plate). `count` of them are used.
TagLayout spreadLayout(int count, int first_id = 10) {
  const double pos[6][3] = {{0.00, -0.22, -0.10}, {0.12, 0.20, -0.12}, {-0.12, 0.02, 0.12},
                            {0.08, -0.15, 0.15},  {-0.10, 0.16, 0.10}, {0.10, 0.00, -0.18}};
  const double tilt_deg[6][2] = {{20, -10}, {-15, 25}, {5, 0}, {-20, -20}, {10, 15}, {0, -25}};
  TagLayout layout;
  for (int i = 0; i < count; ++i) {
    TagPlacement t;
    t.id = first_id + i;
    t.size_m = kTagSize;
    t.R_BT = sideFaceR_BT() * rotX(deg2rad(tilt_deg[i][0])) * rotY(deg2rad(tilt_deg[i][1]));
    t.p_B = Vec3(pos[i][0], pos[i][1], pos[i][2]);
    EXPECT_TRUE(layout.add(t));
  }
  return layout;
}

// Four coplanar, untilted tags on one flat face: the hardest case for the mirrored pose.
TagLayout flatLayout() {
  TagLayout layout;
  const double yz[4][2] = {{-0.15, -0.10}, {0.15, -0.10}, {0.15, 0.10}, {-0.15, 0.10}};
  for (int i = 0; i < 4; ++i) {
    TagPlacement t;
    t.id = 20 + i;
    t.size_m = kTagSize;
    t.R_BT = sideFaceR_BT();
    t.p_B = Vec3(0.0, yz[i][0], yz[i][1]);
    EXPECT_TRUE(layout.add(t));
  }
  return layout;
}

// Detections of every layout tag at body pose (R_CB, t_CB), with Gaussian pixel noise.
// Returns false if a corner falls outside the image or a tag shows its back.
bool render(const CameraIntrinsics& K, const TagLayout& layout, const Mat3& R_CB, const Vec3& t_CB,
            double noise_px, std::mt19937& rng, DetectionSet& out) {
  std::normal_distribution<double> noise(0.0, noise_px > 0.0 ? noise_px : 1.0);
  out.clear();
  for (const TagPlacement& tag : layout) {
    TagDetection d;
    d.id = tag.id;
    const Mat3 R_CT = R_CB * tag.R_BT;
    const Vec3 t_CT = R_CB * tag.p_B + t_CB;
    if (R_CT.col(2).dot(t_CT) >= 0.0) return false;
    for (int i = 0; i < 4; ++i) {
      Vec2 px;
      if (!projectPoint(K, R_CT * tagCornerInTag(i, tag.size_m) + t_CT, px)) return false;
      if (px.x() < 0 || px.y() < 0 || px.x() > K.width - 1 || px.y() > K.height - 1) return false;
      if (noise_px > 0.0) px += Vec2(noise(rng), noise(rng));
      d.corners_px[static_cast<std::size_t>(i)] = px;
    }
    if (!out.push(d)) return false;
  }
  return true;
}

// Testbed attitude: yaw anywhere in +-40 deg, roll and pitch within +-12 deg (the tower's
// limits), body 1.5..2 m from the camera, a little off the optical axis.
void randomBodyPose(std::mt19937& rng, Mat3& R_CB, Vec3& t_CB) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Euler321 e{deg2rad(12.0 * u(rng)), deg2rad(12.0 * u(rng)), deg2rad(40.0 * u(rng))};
  R_CB = nominalR_CB() * rotationFromEuler321(e);
  t_CB = Vec3(0.15 * u(rng), 0.1 * u(rng), 1.75 + 0.25 * u(rng));
}

bool hasId(const BodyPoseResult& r, int id) {
  return std::find(r.used_ids.begin(), r.used_ids.begin() + r.tags_used, id) !=
         r.used_ids.begin() + r.tags_used;
}

}  // namespace

// The right-multiplied increment refinePose uses: d proj(R exp([w]x) p + t)/dw =
// J_proj * (-R [p]x). Checked against central differences, with distortion.
TEST(BodyPose, RotationIncrementJacobianMatchesNumerical) {
  const CameraIntrinsics K = designCamera(true);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 100; ++trial) {
    const Mat3 R = expSO3(Vec3(u(rng), u(rng), u(rng)) * 0.3) * nominalR_CB();
    const Vec3 t(0.1 * u(rng), 0.1 * u(rng), 1.8);
    const Vec3 p(0.2 * u(rng), 0.2 * u(rng), 0.2 * u(rng));
    Vec2 px;
    Mat23 Jp;
    ASSERT_TRUE(projectPointWithJacobian(K, R * p + t, px, Jp));
    const Mat23 J = -Jp * R * skew(p);
    Mat23 Jn;
    for (int k = 0; k < 3; ++k) {
      Vec3 w = Vec3::Zero();
      w(k) = 1e-6;
      Vec2 plus, minus;
      ASSERT_TRUE(projectPoint(K, R * expSO3(w) * p + t, plus));
      ASSERT_TRUE(projectPoint(K, R * expSO3(-w) * p + t, minus));
      Jn.col(k) = (plus - minus) / 2e-6;
    }
    EXPECT_LT((J - Jn).cwiseAbs().maxCoeff(), 1e-4 * (1.0 + J.cwiseAbs().maxCoeff()));
  }
}

TEST(BodyPose, NoiseFreeIsExactWithAndWithoutDistortion) {
  BodyPoseSolver solver;
  for (bool distorted : {false, true}) {
    const CameraIntrinsics K = designCamera(distorted);
    const TagLayout layout = spreadLayout(6);
    std::mt19937 rng(distorted ? 21 : 20);
    int tested = 0;
    for (int trial = 0; trial < 100; ++trial) {
      Mat3 R_CB;
      Vec3 t_CB;
      randomBodyPose(rng, R_CB, t_CB);
      DetectionSet det;
      if (!render(K, layout, R_CB, t_CB, 0.0, rng, det)) continue;
      ++tested;
      BodyPoseResult r;
      ASSERT_TRUE(solver.solve(K, layout, det, nullptr, r));
      EXPECT_LT(rotationAngleBetween(r.R_CB, R_CB), 1e-7);
      EXPECT_LT((r.t_CB - t_CB).norm(), 1e-7);
      EXPECT_LT(r.reprojection_rms_px, 1e-6);
      EXPECT_EQ(r.tags_used, 6);
      EXPECT_EQ(r.tags_dropped, 0);
      for (int id = 10; id < 16; ++id) EXPECT_TRUE(hasId(r, id)) << id;
    }
    EXPECT_GT(tested, 60);
  }
}

// Joint body pose error below 0.05 deg at 0.1 px noise for the DESIGN.md camera.
TEST(BodyPose, AccuracyAtTenthPixelNoise) {
  BodyPoseSolver solver;
  for (int tags : {4, 6}) {
    for (bool distorted : {false, true}) {
      const CameraIntrinsics K = designCamera(distorted);
      const TagLayout layout = spreadLayout(tags);
      std::mt19937 rng(static_cast<unsigned>(100 + tags + (distorted ? 50 : 0)));
      double sum_deg = 0.0, max_deg = 0.0, sum_rms = 0.0;
      int tested = 0;
      for (int trial = 0; trial < 400; ++trial) {
        Mat3 R_CB;
        Vec3 t_CB;
        randomBodyPose(rng, R_CB, t_CB);
        DetectionSet det;
        if (!render(K, layout, R_CB, t_CB, 0.1, rng, det)) continue;
        ++tested;
        BodyPoseResult r;
        ASSERT_TRUE(solver.solve(K, layout, det, nullptr, r));
        EXPECT_EQ(r.tags_used, tags);
        const double err = rad2deg(rotationAngleBetween(r.R_CB, R_CB));
        sum_deg += err;
        max_deg = std::max(max_deg, err);
        sum_rms += r.reprojection_rms_px;
      }
      ASSERT_GT(tested, 250);
      std::printf(
          "[ body pose ] %d tags of 0.1 m at 1.5-2 m, distortion %d, 0.1 px noise, %d "
          "trials: attitude error mean %.4f deg, max %.4f deg, reprojection RMS "
          "%.3f px\n",
          tags, distorted ? 1 : 0, tested, sum_deg / tested, max_deg, sum_rms / tested);
      EXPECT_LT(sum_deg / tested, 0.05);
      EXPECT_LT(max_deg, 0.25);  // no trial picked a mirrored pose
      // Per-corner RMS of 2-D noise of 0.1 px per axis, less the 6 fitted parameters.
      EXPECT_NEAR(sum_rms / tested, 0.1 * std::sqrt(2.0 * (1.0 - 6.0 / (8.0 * tags))), 0.01);
    }
  }
}

// A lone tag at a near-frontal view: its two candidates fit about equally well, so the
// image alone picks the mirrored pose in many trials; the filter's prediction (here 1 deg
// off the truth) must pick the right one every time.
TEST(BodyPose, SingleTagNearFrontalAmbiguityResolvedByPrediction) {
  const CameraIntrinsics K = designCamera(false);
  TagLayout layout;
  TagPlacement tag;
  tag.id = 5;
  tag.size_m = kTagSize;
  tag.R_BT = sideFaceR_BT();
  ASSERT_TRUE(layout.add(tag));
  BodyPoseSolver solver;
  std::mt19937 rng(33);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int tested = 0, wrong_without = 0, wrong_with = 0, ambiguous = 0, used_prediction = 0;
  int unrefined = 0;
  for (int trial = 0; trial < 300; ++trial) {
    // Tilted 8..14 deg from facing the camera, 2 m away: the mirrored pose is 16..28 deg off.
    Vec3 axis(u(rng), u(rng), 0.0);
    axis.normalize();
    const double tilt = deg2rad(8.0 + 6.0 * std::abs(u(rng)));
    const Mat3 R_CB = nominalR_CB() * expSO3(tilt * axis);
    const Vec3 t_CB(0.0, 0.0, 2.0);
    DetectionSet det;
    ASSERT_TRUE(render(K, layout, R_CB, t_CB, 0.1, rng, det));
    ++tested;
    Vec3 off(u(rng), u(rng), u(rng));
    const Mat3 predicted = R_CB * expSO3(deg2rad(1.0) * off.normalized());

    BodyPoseResult without, with;
    ASSERT_TRUE(solver.solve(K, layout, det, nullptr, without));
    ASSERT_TRUE(solver.solve(K, layout, det, &predicted, with));
    const double mirror_deg = 2.0 * rad2deg(tilt);
    if (rad2deg(rotationAngleBetween(without.R_CB, R_CB)) > 0.5 * mirror_deg) ++wrong_without;
    if (rad2deg(rotationAngleBetween(with.R_CB, R_CB)) > 0.5 * mirror_deg) {
      ++wrong_with;
      ADD_FAILURE() << "trial " << trial << ": mirrored pose chosen despite the prediction, "
                    << rad2deg(rotationAngleBetween(with.R_CB, R_CB)) << " deg off";
    }
    unrefined += with.unrefined ? 1 : 0;
    ambiguous += with.ambiguous ? 1 : 0;
    used_prediction += with.used_prediction ? 1 : 0;
    EXPECT_EQ(with.tags_used, 1);
  }
  std::printf(
      "[ body pose ] lone tag at 2 m, 8-14 deg from frontal, 0.1 px: mirrored pose "
      "chosen in %d/%d trials without prediction, %d with; %d flagged ambiguous, "
      "prediction decided %d (%d of them an unrefined candidate)\n",
      wrong_without, tested, wrong_with, ambiguous, used_prediction, unrefined);
  EXPECT_GT(wrong_without, tested / 50);  // the ambiguity is real
  EXPECT_EQ(wrong_with, 0);
  EXPECT_GE(used_prediction, wrong_without);
}

// Several coplanar tags at a near-frontal view: each tag alone is ambiguous, but only the
// true body pose is consistent with all of them. No prediction needed.
TEST(BodyPose, MultiTagNearFrontalResolvedByConsistency) {
  const CameraIntrinsics K = designCamera(false);
  const TagLayout layout = flatLayout();
  BodyPoseSolver solver;
  std::mt19937 rng(44);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int tested = 0, single_wrong = 0;
  for (int trial = 0; trial < 200; ++trial) {
    Vec3 axis(u(rng), u(rng), 0.0);
    axis.normalize();
    const double tilt = deg2rad(6.0 + 6.0 * std::abs(u(rng)));
    const Mat3 R_CB = nominalR_CB() * expSO3(tilt * axis);
    const Vec3 t_CB(0.05 * u(rng), 0.05 * u(rng), 2.0);
    DetectionSet det;
    ASSERT_TRUE(render(K, layout, R_CB, t_CB, 0.1, rng, det));
    ++tested;
    // Count how often a single tag's best candidate would have been the mirrored one.
    for (const TagDetection& d : det) {
      TagPoseCandidates c;
      ASSERT_TRUE(solveTagPose(K, d.corners_px, kTagSize, c));
      const Mat3 R_CT_true = R_CB * sideFaceR_BT();
      if (rotationAngleBetween(c.candidates[0].R_CT, R_CT_true) > tilt) ++single_wrong;
    }
    BodyPoseResult r;
    ASSERT_TRUE(solver.solve(K, layout, det, nullptr, r));
    // Coplanar tags leave some tilt noise; the mirrored pose would be 12-24 deg off.
    EXPECT_LT(rad2deg(rotationAngleBetween(r.R_CB, R_CB)), 1.0) << "trial " << trial;
    EXPECT_FALSE(r.ambiguous);
    EXPECT_EQ(r.tags_used, 4);
  }
  std::printf(
      "[ body pose ] 4 coplanar tags at 2 m, 6-12 deg from frontal: a lone tag's best "
      "candidate was the mirrored one in %d of %d cases; joint pose always right\n",
      single_wrong, 4 * tested);
  EXPECT_GT(single_wrong, tested / 10);  // the per-tag ambiguity is real
}

// The image outranks the prediction: with several tags the true pose wins even when the
// predicted attitude is 30 deg off (a diverged filter must not lock the pose solver).
TEST(BodyPose, WrongPredictionDoesNotOverrideUnambiguousImage) {
  const CameraIntrinsics K = designCamera(false);
  const TagLayout layout = spreadLayout(4);
  BodyPoseSolver solver;
  std::mt19937 rng(55);
  int tested = 0;
  for (int trial = 0; trial < 50; ++trial) {
    Mat3 R_CB;
    Vec3 t_CB;
    randomBodyPose(rng, R_CB, t_CB);
    DetectionSet det;
    if (!render(K, layout, R_CB, t_CB, 0.1, rng, det)) continue;
    ++tested;
    const Mat3 predicted = R_CB * rotY(deg2rad(30.0));
    BodyPoseResult r;
    ASSERT_TRUE(solver.solve(K, layout, det, &predicted, r));
    EXPECT_LT(rad2deg(rotationAngleBetween(r.R_CB, R_CB)), 0.25);
    EXPECT_FALSE(r.used_prediction);
  }
  EXPECT_GT(tested, 30);
}

// Two small coplanar tags seen obliquely (the hard preset's face: 17 px tags, 50-65 deg
// from face on, 0.25 px corner noise) can both flip alike: the joint fit then has a second minimum
// as good as the true one that no tag's own candidates lead to. Started from the prediction too,
// the solver finds the true one and takes it (bench_filter_mc --vary-motion, hard: two-tag poses
// 25-31 deg off at 0.26 px before).
TEST(BodyPose, ObliqueCoplanarPairFlippedAlikeIsFoundFromThePrediction) {
  CameraIntrinsics K;
  K.width = 640;
  K.height = 480;
  K.fx = K.fy = 560.0;
  K.cx = 319.5;
  K.cy = 239.5;
  TagLayout layout;
  for (int i = 0; i < 2; ++i) {
    TagPlacement t;
    t.id = 30 + i;
    t.size_m = 0.06;
    t.R_BT = sideFaceR_BT();
    t.p_B = Vec3(0.0, i == 0 ? -0.08 : 0.08, 0.0);
    ASSERT_TRUE(layout.add(t));
  }
  std::mt19937 rng(66);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int tested = 0, wrong_without = 0, wrong_with = 0, found = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const double view = deg2rad(50.0 + 7.5 * (1.0 + u(rng)));
    Vec3 axis(u(rng), 1.0, 0.0);
    const Mat3 R_CB = nominalR_CB() * expSO3(view * axis.normalized());
    const Vec3 t_CB(0.1 * u(rng), 0.1 * u(rng), 2.0);
    DetectionSet det;
    if (!render(K, layout, R_CB, t_CB, 0.25, rng, det)) continue;
    ++tested;
    for (const bool seed : {false, true}) {
      BodyPoseOptions options;
      options.seed_from_prediction = seed;
      BodyPoseSolver solver(options);
      BodyPoseResult r;
      ASSERT_TRUE(solver.solve(K, layout, det, &R_CB, r));
      const double error_deg = rad2deg(rotationAngleBetween(r.R_CB, R_CB));
      if (error_deg > 5.0) ++(seed ? wrong_with : wrong_without);
      if (seed && r.used_prediction && !r.ambiguous) ADD_FAILURE() << "used without a rival";
      if (seed && error_deg <= 5.0 && r.used_prediction) ++found;
    }
  }
  std::printf(
      "[ body pose ] 2 coplanar 17 px tags, 50-65 deg from face on, prediction true: flipped "
      "pose in %d of %d without the prediction's seed, %d with it (%d found from it)\n",
      wrong_without, tested, wrong_with, found);
  EXPECT_GT(tested, 200);
  EXPECT_GT(wrong_without, 2);  // the case is real (9 here)
  EXPECT_EQ(wrong_with, 0);
}

TEST(BodyPose, UnknownAndDuplicateIdsAreIgnored) {
  const CameraIntrinsics K = designCamera(true);
  const TagLayout layout = spreadLayout(3);
  BodyPoseSolver solver;
  std::mt19937 rng(66);
  Mat3 R_CB;
  Vec3 t_CB;
  DetectionSet det;
  do randomBodyPose(rng, R_CB, t_CB);
  while (!render(K, layout, R_CB, t_CB, 0.1, rng, det));
  BodyPoseResult clean;
  ASSERT_TRUE(solver.solve(K, layout, det, nullptr, clean));

  // A tag of another id (not in the layout) with corners of a big square elsewhere, and a
  // garbage quadrilateral of yet another id.
  DetectionSet noisy = det;
  TagDetection stranger;
  stranger.id = 99;
  stranger.corners_px = {Vec2(100, 600), Vec2(300, 610), Vec2(290, 400), Vec2(95, 410)};
  ASSERT_TRUE(noisy.push(stranger));
  stranger.id = 7;
  stranger.corners_px = {Vec2(900, 100), Vec2(905, 100), Vec2(1200, 650), Vec2(800, 300)};
  ASSERT_TRUE(noisy.push(stranger));
  BodyPoseResult r;
  ASSERT_TRUE(solver.solve(K, layout, noisy, nullptr, r));
  EXPECT_EQ(r.tags_used, 3);
  EXPECT_EQ(r.tags_dropped, 0);
  EXPECT_FALSE(hasId(r, 99));
  EXPECT_FALSE(hasId(r, 7));
  EXPECT_LT(rotationAngleBetween(r.R_CB, clean.R_CB), 1e-12);
  EXPECT_LT((r.t_CB - clean.t_CB).norm(), 1e-12);

  // The same id seen twice in one frame is not trusted at all.
  DetectionSet twice = det;
  TagDetection copy = det.items[0];
  for (Vec2& p : copy.corners_px) p += Vec2(40.0, 0.0);
  ASSERT_TRUE(twice.push(copy));
  ASSERT_TRUE(solver.solve(K, layout, twice, nullptr, r));
  EXPECT_EQ(r.tags_used, 2);
  EXPECT_FALSE(hasId(r, det.items[0].id));
  EXPECT_LT(rad2deg(rotationAngleBetween(r.R_CB, R_CB)), 0.3);

  // Only strangers: no pose.
  DetectionSet none;
  ASSERT_TRUE(none.push(stranger));
  EXPECT_FALSE(solver.solve(K, layout, none, nullptr, r));
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.tags_used, 0);
  none.clear();
  EXPECT_FALSE(solver.solve(K, layout, none, nullptr, r));
}

// A misdetected tag is dropped and does not bias the pose: once with corners that are no
// square at all (rejected on its own), once as a clean square 12 px off where it should be
// (consistent alone, inconsistent with the other tags: dropped by the joint fit).
TEST(BodyPose, GrosslyWrongTagIsDroppedWithoutBias) {
  const CameraIntrinsics K = designCamera(true);
  const TagLayout layout = spreadLayout(5);
  BodyPoseSolver solver;
  std::mt19937 rng(77);
  std::normal_distribution<double> gross(0.0, 15.0);
  int tested = 0;
  double sum_bad_deg = 0.0, sum_shift_deg = 0.0;
  for (int trial = 0; trial < 100; ++trial) {
    Mat3 R_CB;
    Vec3 t_CB;
    randomBodyPose(rng, R_CB, t_CB);
    DetectionSet det;
    if (!render(K, layout, R_CB, t_CB, 0.0, rng, det)) continue;
    ++tested;
    const std::size_t victim = static_cast<std::size_t>(trial) % det.count;
    const int victim_id = det.items[victim].id;

    DetectionSet scrambled = det;
    for (Vec2& p : scrambled.items[victim].corners_px) p += Vec2(gross(rng), gross(rng));
    BodyPoseResult r;
    ASSERT_TRUE(solver.solve(K, layout, scrambled, nullptr, r));
    EXPECT_EQ(r.tags_used, 4);
    EXPECT_EQ(r.tags_dropped, 1);
    EXPECT_FALSE(hasId(r, victim_id));
    const double bad_deg = rad2deg(rotationAngleBetween(r.R_CB, R_CB));
    EXPECT_LT(bad_deg, 1e-5);
    sum_bad_deg += bad_deg;

    DetectionSet shifted = det;
    for (Vec2& p : shifted.items[victim].corners_px) p += Vec2(12.0, -5.0);
    ASSERT_TRUE(solver.solve(K, layout, shifted, nullptr, r));
    EXPECT_EQ(r.tags_used, 4);
    EXPECT_FALSE(hasId(r, victim_id));
    EXPECT_LT(r.reprojection_rms_px, 1e-6);
    const double shift_deg = rad2deg(rotationAngleBetween(r.R_CB, R_CB));
    EXPECT_LT(shift_deg, 1e-5);
    sum_shift_deg += shift_deg;
  }
  EXPECT_GT(tested, 60);
  std::printf(
      "[ body pose ] one of 5 tags misdetected (noise-free others): mean error %.2g deg "
      "(scrambled corners), %.2g deg (square shifted 13 px)\n",
      sum_bad_deg / tested, sum_shift_deg / tested);
}

// The Huber loss limits the pull of a tag with one bad corner (a partial occlusion, 8 px
// off) compared with plain least squares. The drop logic is switched off in both solvers
// to compare the losses alone.
TEST(BodyPose, HuberLimitsInfluenceOfBadCorner) {
  const CameraIntrinsics K = designCamera(false);
  const TagLayout layout = spreadLayout(4);
  BodyPoseOptions robust_options;
  robust_options.max_tag_rms_px = 1e3;
  robust_options.consistency_px = 1e3;
  BodyPoseOptions plain_options = robust_options;
  plain_options.huber_px = 0.0;
  BodyPoseSolver robust(robust_options);
  BodyPoseSolver plain(plain_options);
  std::mt19937 rng(88);
  double sum_robust = 0.0, sum_plain = 0.0;
  int tested = 0;
  for (int trial = 0; trial < 100; ++trial) {
    Mat3 R_CB;
    Vec3 t_CB;
    randomBodyPose(rng, R_CB, t_CB);
    DetectionSet det;
    if (!render(K, layout, R_CB, t_CB, 0.05, rng, det)) continue;
    ++tested;
    det.items[static_cast<std::size_t>(trial) % det.count].corners_px[2] += Vec2(6.0, -5.0);
    BodyPoseResult a, b;
    ASSERT_TRUE(robust.solve(K, layout, det, nullptr, a));
    ASSERT_TRUE(plain.solve(K, layout, det, nullptr, b));
    EXPECT_EQ(a.tags_used, 4);
    sum_robust += rad2deg(rotationAngleBetween(a.R_CB, R_CB));
    sum_plain += rad2deg(rotationAngleBetween(b.R_CB, R_CB));
  }
  ASSERT_GT(tested, 60);
  std::printf(
      "[ body pose ] one corner 8 px off: mean error %.3f deg with Huber (2 px), %.3f deg "
      "plain least squares\n",
      sum_robust / tested, sum_plain / tested);
  EXPECT_LT(sum_robust, 0.7 * sum_plain);
}

// R_IB = R_IC * R_CB, checked on a case built by hand: the camera looks along +x_I
// (x_C = y_I, y_C = z_I, z_C = x_I) and the body is yawed +90 deg (x_B = y_I, y_B = -x_I,
// z_B = z_I). In C: x_B = (1,0,0), y_B = (0,0,-1), z_B = (0,1,0).
TEST(BodyPose, InertialAttitudeChain) {
  Mat3 R_IC;
  R_IC.col(0) = Vec3(0, 1, 0);
  R_IC.col(1) = Vec3(0, 0, 1);
  R_IC.col(2) = Vec3(1, 0, 0);
  Mat3 R_CB;
  R_CB.col(0) = Vec3(1, 0, 0);
  R_CB.col(1) = Vec3(0, 0, -1);
  R_CB.col(2) = Vec3(0, 1, 0);
  const Euler321 e = inertialAttitude(R_IC, R_CB);
  EXPECT_NEAR(e.roll, 0.0, 1e-12);
  EXPECT_NEAR(e.pitch, 0.0, 1e-12);
  EXPECT_NEAR(e.yaw, kPi / 2, 1e-12);

  // The same body rolled +10 deg about its own x axis: R_IB = Rz(90 deg) Rx(10 deg).
  const Mat3 R_CB_rolled = R_CB * rotX(deg2rad(10.0));
  const Euler321 r = inertialAttitude(R_IC, R_CB_rolled);
  EXPECT_NEAR(rad2deg(r.roll), 10.0, 1e-9);
  EXPECT_NEAR(rad2deg(r.pitch), 0.0, 1e-9);
  EXPECT_NEAR(rad2deg(r.yaw), 90.0, 1e-9);

  // And the order matters: R_CB * R_IC would be another attitude entirely.
  const Euler321 wrong = euler321FromRotation(R_CB * R_IC);
  EXPECT_GT(std::abs(rad2deg(wrong.yaw) - 90.0) + std::abs(rad2deg(wrong.roll)), 10.0);
}

// BodyPoseResult::rotation_cov_per_px2 is what the filter weighs each frame by, so it must
// say how far the fitted attitude really scatters: Monte Carlo over corner noise of 0.5 px
// per coordinate, at one pose, the spread of the fitted attitude error w (truth = fit
// exp([w]x)) against sigma^2 times the predicted covariance, per axis. With 3000 trials a
// variance is known to about 3 %, so a ratio outside 0.85..1.15 is a wrong covariance, not
// bad luck. Three layouts: six spread tags, two tags, and one tilted tag.
TEST(BodyPose, RotationCovarianceMatchesScatterOfFits) {
  const CameraIntrinsics K = designCamera(true);
  const Mat3 R_CB =
      nominalR_CB() * rotationFromEuler321({deg2rad(5.0), deg2rad(-7.0), deg2rad(25.0)});
  const Vec3 t_CB(0.05, -0.03, 1.8);
  constexpr double kSigmaPx = 0.5;
  constexpr int kTrials = 3000;
  BodyPoseSolver solver;
  double previous_trace = 0.0;
  for (int tags : {6, 2, 1}) {
    const TagLayout layout = spreadLayout(tags, 10);
    std::mt19937 rng(static_cast<unsigned>(700 + tags));
    Mat3 scatter = Mat3::Zero();
    Mat3 predicted = Mat3::Zero();
    int fitted = 0, mirrored = 0;
    for (int trial = 0; trial < kTrials; ++trial) {
      DetectionSet det;
      ASSERT_TRUE(render(K, layout, R_CB, t_CB, kSigmaPx, rng, det));
      BodyPoseResult r;
      // The truth as prediction: a lone tag's mirrored pose is another question (tested
      // above); here only the scatter about the right minimum counts.
      if (!solver.solve(K, layout, det, &R_CB, r)) continue;
      ASSERT_TRUE(r.has_covariance);
      EXPECT_EQ(r.corners_used, 4 * tags);
      const Vec3 w = logSO3(r.R_CB.transpose() * R_CB);
      // A lone tag's mirrored pose, fitting the noisy corners better than the true one,
      // is a gross error (the filter's gate's business), not scatter: counted apart.
      if (rad2deg(w.norm()) > 20.0) {
        ++mirrored;
        continue;
      }
      scatter += w * w.transpose();
      predicted += r.rotation_cov_per_px2 * (kSigmaPx * kSigmaPx);
      ++fitted;
    }
    ASSERT_GT(fitted, kTrials * 9 / 10);
    EXPECT_LE(mirrored, tags == 1 ? kTrials / 100 : 0) << tags << " tags";
    scatter /= fitted;
    predicted /= fitted;
    std::printf(
        "[ body pose ] %d tag(s), %.1f px noise: attitude 1-sigma predicted %.3f %.3f %.3f deg, "
        "scatter %.3f %.3f %.3f deg (%d mirrored poses left out)\n",
        tags, kSigmaPx, rad2deg(std::sqrt(predicted(0, 0))), rad2deg(std::sqrt(predicted(1, 1))),
        rad2deg(std::sqrt(predicted(2, 2))), rad2deg(std::sqrt(scatter(0, 0))),
        rad2deg(std::sqrt(scatter(1, 1))), rad2deg(std::sqrt(scatter(2, 2))), mirrored);
    for (int i = 0; i < 3; ++i) {
      const double ratio = scatter(i, i) / predicted(i, i);
      EXPECT_GT(ratio, 0.85) << tags << " tags, axis " << i;
      EXPECT_LT(ratio, 1.15) << tags << " tags, axis " << i;
    }
    // Fewer tags, less certain: the filter must be told so.
    EXPECT_GT(predicted.trace(), previous_trace) << tags << " tags";
    previous_trace = predicted.trace();
  }
}

// Points that fix no pose give no covariance (and leave it untouched), rather than a
// meaningless matrix: too few points, or a point behind the camera.
TEST(BodyPose, RotationCovarianceRefusesDegenerateInput) {
  const CameraIntrinsics K = designCamera(false);
  const Vec3 pts[3] = {{-0.05, -0.05, 0.0}, {0.05, -0.05, 0.0}, {0.05, 0.05, 0.0}};
  Mat3 cov = Mat3::Constant(7.0);
  EXPECT_FALSE(poseRotationCovariance(K, pts, 2, Mat3::Identity(), Vec3(0, 0, 2), cov));
  EXPECT_FALSE(poseRotationCovariance(K, pts, 3, Mat3::Identity(), Vec3(0, 0, -2), cov));
  EXPECT_EQ(cov, Mat3::Constant(7.0));
  // Three points do fix a pose (6 equations, 6 unknowns): a covariance comes out.
  EXPECT_TRUE(poseRotationCovariance(K, pts, 3, Mat3::Identity(), Vec3(0, 0, 2), cov));
  EXPECT_TRUE(cov.allFinite());
  EXPECT_GT(cov.trace(), 0.0);
}

// Three tags on the side face at the positions the view-limit tests use: ids first_id..+2,
// each turned about y by its tilt, of the given sizes.
TagLayout threeTiltedTags(int first_id, const double (&tilt_deg)[3], const double (&size_m)[3]) {
  TagLayout layout;
  const double pos[3][3] = {{0.00, -0.15, -0.05}, {0.00, 0.15, 0.05}, {0.10, 0.0, -0.15}};
  for (int i = 0; i < 3; ++i) {
    TagPlacement t;
    t.id = first_id + i;
    t.size_m = size_m[i];
    t.R_BT = sideFaceR_BT() * rotY(deg2rad(tilt_deg[i]));
    t.p_B = Vec3(pos[i][0], pos[i][1], pos[i][2]);
    EXPECT_TRUE(layout.add(t));
  }
  return layout;
}

// A tag seen almost edge-on fixes the attitude poorly and carries the detector's largest
// corner errors. With max_view_rad the solver leaves such a tag out when another tag
// within the limit remains (an image-space bias on the oblique tag then no longer reaches
// the pose), keeps it when it is all there is, and keeps it once the body turns it
// towards the camera.
TEST(BodyPose, ObliqueTagIsLeftOutWhenAFrontalOneRemains) {
  const CameraIntrinsics K = designCamera(true);
  const double tilt_deg[3] = {10.0, -10.0, 80.0};  // the third one nearly edge-on
  const double size_m[3] = {kTagSize, kTagSize, kTagSize};
  const TagLayout layout = threeTiltedTags(40, tilt_deg, size_m);
  const Mat3 R_CB = nominalR_CB();
  const Vec3 t_CB(0.02, -0.03, 1.8);
  std::mt19937 rng(5);
  DetectionSet det;
  ASSERT_TRUE(render(K, layout, R_CB, t_CB, 0.0, rng, det));
  ASSERT_EQ(det.count, 3u);
  for (Vec2& p : det.items[2].corners_px) p += Vec2(0.6, -0.4);  // the oblique tag's error

  BodyPoseOptions every_tag;
  BodyPoseSolver all(every_tag);
  BodyPoseResult r_all;
  ASSERT_TRUE(all.solve(K, layout, det, nullptr, r_all));
  EXPECT_EQ(r_all.tags_used, 3);
  EXPECT_EQ(r_all.tags_oblique, 0);
  const double err_all_deg = rad2deg(rotationAngleBetween(r_all.R_CB, R_CB));

  BodyPoseOptions cut;
  cut.max_view_rad = deg2rad(75.0);
  BodyPoseSolver solver(cut);
  BodyPoseResult r;
  ASSERT_TRUE(solver.solve(K, layout, det, nullptr, r));
  EXPECT_EQ(r.tags_used, 2);
  EXPECT_EQ(r.tags_oblique, 1);
  EXPECT_EQ(r.tags_dropped, 0);
  EXPECT_FALSE(hasId(r, 42));
  const double err_deg = rad2deg(rotationAngleBetween(r.R_CB, R_CB));
  EXPECT_LT(err_deg, 1e-5);
  EXPECT_GT(err_all_deg, 100.0 * std::max(err_deg, 1e-7));
  std::printf(
      "[ body pose ] a 0.7 px error on a tag seen at ~80 deg: %.4f deg with it, %.2g deg "
      "without it\n",
      err_all_deg, err_deg);

  // The oblique tag alone: kept, since nothing would remain.
  TagLayout lone;
  ASSERT_TRUE(lone.add(*layout.find(42)));
  DetectionSet lone_det;
  ASSERT_TRUE(lone_det.push(det.items[2]));
  BodyPoseResult r_lone;
  ASSERT_TRUE(solver.solve(K, lone, lone_det, nullptr, r_lone));
  EXPECT_EQ(r_lone.tags_used, 1);
  EXPECT_EQ(r_lone.tags_oblique, 0);

  // Turned 40 deg towards the camera, the same tag is within the limit and is used.
  const Mat3 R_turned = R_CB * rotZ(deg2rad(40.0));
  DetectionSet turned;
  ASSERT_TRUE(render(K, layout, R_turned, t_CB, 0.0, rng, turned));
  BodyPoseResult r_turned;
  ASSERT_TRUE(solver.solve(K, layout, turned, nullptr, r_turned));
  EXPECT_EQ(r_turned.tags_used, 3);
  EXPECT_EQ(r_turned.tags_oblique, 0);
}

// A small tag seen at 65 degrees is within a 75-degree view limit, but only about 6.5 px
// wide across its foreshortened side: under a pixel per cell. min_width_px leaves it out
// (with the same rule as max_view_rad: while a wider tag remains), and keeps it once it
// is wide enough.
TEST(BodyPose, NarrowTagIsLeftOutWhenAWideOneRemains) {
  const CameraIntrinsics K = designCamera(true);
  const double tilt_deg[3] = {10.0, -10.0, 65.0};
  const double size_m[3] = {kTagSize, kTagSize, 0.03};
  const TagLayout layout = threeTiltedTags(50, tilt_deg, size_m);
  const Mat3 R_CB = nominalR_CB();
  const Vec3 t_CB(0.02, -0.03, 1.8);
  std::mt19937 rng(6);
  DetectionSet det;
  ASSERT_TRUE(render(K, layout, R_CB, t_CB, 0.0, rng, det));
  ASSERT_EQ(det.count, 3u);
  const double narrow_px = quadWidthPx(det.items[2].corners_px);
  ASSERT_GT(narrow_px, 4.0);
  ASSERT_LT(narrow_px, 8.0);
  ASSERT_GT(quadWidthPx(det.items[0].corners_px), 40.0);
  for (Vec2& p : det.items[2].corners_px) p += Vec2(0.3, -0.2);  // the narrow tag's bias

  BodyPoseOptions view_only;
  view_only.max_view_rad = deg2rad(75.0);
  BodyPoseSolver kept(view_only);
  BodyPoseResult r_kept;
  ASSERT_TRUE(kept.solve(K, layout, det, nullptr, r_kept));
  EXPECT_EQ(r_kept.tags_used, 3);
  EXPECT_EQ(r_kept.tags_oblique, 0);
  const double err_kept_deg = rad2deg(rotationAngleBetween(r_kept.R_CB, R_CB));

  BodyPoseOptions cut = view_only;
  cut.min_width_px = 8.0;
  BodyPoseSolver solver(cut);
  BodyPoseResult r;
  ASSERT_TRUE(solver.solve(K, layout, det, nullptr, r));
  EXPECT_EQ(r.tags_used, 2);
  EXPECT_EQ(r.tags_oblique, 1);
  EXPECT_FALSE(hasId(r, 52));
  const double err_deg = rad2deg(rotationAngleBetween(r.R_CB, R_CB));
  EXPECT_LT(err_deg, 1e-5);
  EXPECT_GT(err_kept_deg, 100.0 * std::max(err_deg, 1e-7));
  std::printf(
      "[ body pose ] a 0.36 px error on a tag %.1f px wide: %.4f deg with it, %.2g deg without "
      "it\n",
      narrow_px, err_kept_deg, err_deg);

  // A limit under its width keeps it.
  cut.min_width_px = narrow_px - 0.5;
  BodyPoseSolver lenient(cut);
  BodyPoseResult r_lenient;
  ASSERT_TRUE(lenient.solve(K, layout, det, nullptr, r_lenient));
  EXPECT_EQ(r_lenient.tags_used, 3);
  EXPECT_EQ(r_lenient.tags_oblique, 0);

  // Alone, it is kept: nothing would remain.
  TagLayout lone;
  ASSERT_TRUE(lone.add(*layout.find(52)));
  DetectionSet lone_det;
  ASSERT_TRUE(lone_det.push(det.items[2]));
  BodyPoseResult r_lone;
  ASSERT_TRUE(solver.solve(K, lone, lone_det, nullptr, r_lone));
  EXPECT_EQ(r_lone.tags_used, 1);
  EXPECT_EQ(r_lone.tags_oblique, 0);
}
