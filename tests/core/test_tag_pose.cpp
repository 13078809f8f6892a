// Per-tag pose with both IPPE solutions (docs/frames-and-pose.md), on synthetic corners projected
// from known poses through the camera model, with and without distortion and noise.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

using namespace tagtruth::core;

namespace {

constexpr double kTagSize = 0.1;

CameraIntrinsics designCamera(bool distorted) {
  CameraIntrinsics K;  // DESIGN.md: 1280x720, fx = fy = 920
  if (distorted) K.distortion = {0.1, -0.2, 0.001, -0.0005, 0.0};
  return K;
}

// A tag facing the camera squarely, upright: x_T = x_C, y_T (up) = -y_C, z_T = -z_C.
Mat3 frontalR_CT() {
  return Vec3(1.0, -1.0, -1.0).asDiagonal();
}

bool projectTag(const CameraIntrinsics& K, const Mat3& R_CT, const Vec3& t_CT, double size,
                std::array<Vec2, 4>& corners) {
  for (int i = 0; i < 4; ++i) {
    Vec2 px;
    if (!projectPoint(K, R_CT * tagCornerInTag(i, size) + t_CT, px)) return false;
    if (px.x() < 0 || px.y() < 0 || px.x() > K.width - 1 || px.y() > K.height - 1) return false;
    corners[static_cast<std::size_t>(i)] = px;
  }
  return true;
}

// Random pose with the printed face towards the camera, tilted up to max_tilt from
// facing it squarely, anywhere in the image, 1..2.5 m away.
void randomPose(std::mt19937& rng, double max_tilt_rad, Mat3& R_CT, Vec3& t_CT) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), dist(1.0, 2.5);
  const double z = dist(rng);
  t_CT = Vec3(u(rng) * 0.55 * z, u(rng) * 0.3 * z, z);
  Vec3 axis(u(rng), u(rng), 0.3 * u(rng));
  axis.normalize();
  const double tilt = max_tilt_rad * std::abs(u(rng));
  const double spin = kPi * u(rng);  // any rotation about the tag normal
  R_CT = expSO3(tilt * axis) * frontalR_CT() * rotZ(spin);
}

// Angle between the tag's normal and the direction from the tag to the camera.
double viewAngle(const Mat3& R_CT, const Vec3& t_CT) {
  return std::acos(std::clamp(-R_CT.col(2).dot(t_CT.normalized()), -1.0, 1.0));
}

double signedAreaPx(const std::array<Vec2, 4>& c) {
  double a = 0.0;
  for (std::size_t i = 0; i < 4; ++i) {
    const Vec2& p = c[i];
    const Vec2& q = c[(i + 1) % 4];
    a += p.x() * q.y() - q.x() * p.y();
  }
  return 0.5 * a;
}

double bestAngle(const TagPoseCandidates& c, const Mat3& R_true) {
  double best = 1e9;
  for (int k = 0; k < c.count; ++k)
    best = std::min(best,
                    rotationAngleBetween(c.candidates[static_cast<std::size_t>(k)].R_CT, R_true));
  return best;
}

}  // namespace

// DESIGN.md's frame T and AprilTag's corner order, checked by projection: seen face-on and
// upright, corner 0 (-s/2,-s/2) is the bottom-left one in the image and the corners run
// counter-clockwise as the viewer sees them (negative shoelace area with y down).
TEST(TagPose, CornerOrderAndHandedness) {
  const CameraIntrinsics K = designCamera(false);
  std::array<Vec2, 4> c;
  ASSERT_TRUE(projectTag(K, frontalR_CT(), Vec3(0.0, 0.0, 1.5), kTagSize, c));
  EXPECT_LT(c[0].x(), K.cx);  // bottom-left
  EXPECT_GT(c[0].y(), K.cy);
  EXPECT_GT(c[1].x(), K.cx);  // bottom-right
  EXPECT_GT(c[1].y(), K.cy);
  EXPECT_GT(c[2].x(), K.cx);  // top-right
  EXPECT_LT(c[2].y(), K.cy);
  EXPECT_LT(c[3].x(), K.cx);  // top-left
  EXPECT_LT(c[3].y(), K.cy);
  EXPECT_NEAR(c[1].x() - c[0].x(), 920.0 * kTagSize / 1.5, 1e-9);
  EXPECT_LT(signedAreaPx(c), 0.0);
  // T is right-handed: z_T = x_T x y_T points at the camera for a visible face.
  const Mat3 R = frontalR_CT();
  EXPECT_NEAR((R.col(0).cross(R.col(1)) - R.col(2)).norm(), 0.0, 1e-15);
  EXPECT_NEAR(R.determinant(), 1.0, 1e-15);

  // Any visible pose keeps that winding, and solveTagPose returns faces towards the camera.
  std::mt19937 rng(11);
  for (int trial = 0; trial < 200; ++trial) {
    Mat3 R_CT;
    Vec3 t_CT;
    randomPose(rng, deg2rad(60.0), R_CT, t_CT);
    if (viewAngle(R_CT, t_CT) > deg2rad(75.0)) continue;
    if (!projectTag(K, R_CT, t_CT, kTagSize, c)) continue;
    EXPECT_LT(signedAreaPx(c), 0.0);
    TagPoseCandidates out;
    ASSERT_TRUE(solveTagPose(K, c, kTagSize, out));
    for (int k = 0; k < out.count; ++k) {
      const TagPoseCandidate& cand = out.candidates[static_cast<std::size_t>(k)];
      EXPECT_LT(cand.R_CT.col(2).dot(cand.t_CT), 0.0) << "candidate " << k << " faces away";
    }
  }
}

TEST(TagPose, NoiseFreeCandidatesContainTruthExactly) {
  for (bool distorted : {false, true}) {
    const CameraIntrinsics K = designCamera(distorted);
    std::mt19937 rng(distorted ? 3 : 2);
    int tested = 0;
    for (int trial = 0; trial < 400; ++trial) {
      Mat3 R_CT;
      Vec3 t_CT;
      randomPose(rng, deg2rad(70.0), R_CT, t_CT);
      std::array<Vec2, 4> c;
      if (viewAngle(R_CT, t_CT) > deg2rad(75.0)) continue;  // too oblique to detect
      if (!projectTag(K, R_CT, t_CT, kTagSize, c)) continue;
      ++tested;
      TagPoseCandidates out;
      ASSERT_TRUE(solveTagPose(K, c, kTagSize, out));
      ASSERT_GE(out.count, 1);
      const TagPoseCandidate& best = out.candidates[0];
      EXPECT_LT(rotationAngleBetween(best.R_CT, R_CT), 1e-6) << "trial " << trial;
      EXPECT_LT((best.t_CT - t_CT).norm(), 1e-7);
      EXPECT_LT(best.reprojection_rms_px, 1e-6);
      if (out.count == 2 && viewAngle(R_CT, t_CT) > deg2rad(1.0)) {
        // Sorted best first, and the second is the other (mirrored) pose, not a copy.
        EXPECT_LE(out.candidates[0].reprojection_rms_px, out.candidates[1].reprojection_rms_px);
        EXPECT_GT(rotationAngleBetween(out.candidates[1].R_CT, R_CT), deg2rad(0.01));
      }
    }
    EXPECT_GT(tested, 300);
  }
}

// Near a frontal view a lone 40-90 px tag's tilt is weakly observable: a few degrees of
// error at 0.1 px are the geometry, not the solver. So the sharp checks are on the bulk of
// the ~950 random trials, not on the single worst one, whose value depends on which few
// near-frontal far poses the random sample happens to hold (and so on the platform's libm:
// aarch64 draws a different sample from the same seed). Seen over 40 seeds per camera, on
// x86-64 and under qemu-aarch64 alike: mean 0.41-0.50 deg, 99th percentile 1.9-3.5 deg,
// worst trial 3.7-7.8 deg. The bounds: mean < 0.6 deg and 99th percentile < 4.5 deg (a
// solver half as accurate, or wrong on more than 1% of tags, fails them), and every
// trial < 10 deg (a lost or wrong second IPPE solution is off by the mirrored candidate's
// 12+ deg, AmbiguityShrinksWithObliqueness; a flipped pose by far more).
TEST(TagPose, NoisyCandidatesContainTruth) {
  for (bool distorted : {false, true}) {
    const CameraIntrinsics K = designCamera(distorted);
    std::mt19937 rng(distorted ? 5 : 4);
    std::normal_distribution<double> noise(0.0, 0.1);
    std::vector<double> errors_deg;
    errors_deg.reserve(1000);
    double sum_deg = 0.0;
    double best_pick_wrong = 0;
    for (int trial = 0; trial < 1000; ++trial) {
      Mat3 R_CT;
      Vec3 t_CT;
      randomPose(rng, deg2rad(70.0), R_CT, t_CT);
      std::array<Vec2, 4> c;
      if (viewAngle(R_CT, t_CT) > deg2rad(75.0)) continue;  // too oblique to detect
      if (!projectTag(K, R_CT, t_CT, kTagSize, c)) continue;
      for (Vec2& p : c) p += Vec2(noise(rng), noise(rng));
      TagPoseCandidates out;
      ASSERT_TRUE(solveTagPose(K, c, kTagSize, out));
      const double err = rad2deg(bestAngle(out, R_CT));
      errors_deg.push_back(err);
      sum_deg += err;
      if (rotationAngleBetween(out.candidates[0].R_CT, R_CT) > 2.0 * bestAngle(out, R_CT) + 1e-3)
        ++best_pick_wrong;
      EXPECT_LT(err, 10.0) << "trial " << trial;
      EXPECT_LT(out.candidates[0].reprojection_rms_px, 0.3);  // 0.1 px noise, 8 residuals
    }
    const int tested = static_cast<int>(errors_deg.size());
    ASSERT_GT(tested, 700);
    std::sort(errors_deg.begin(), errors_deg.end());
    const double p99_deg = errors_deg[static_cast<std::size_t>(0.99 * (tested - 1))];
    const double mean_deg = sum_deg / tested;
    std::printf(
        "[ tag pose ] distortion %d, 0.1 px noise, %d tags of 0.1 m at 1-2.5 m: "
        "nearest candidate error mean %.3f deg, 99th percentile %.3f deg, max %.3f deg; "
        "best-RMS candidate is the mirrored one in %.0f cases\n",
        distorted ? 1 : 0, tested, mean_deg, p99_deg, errors_deg.back(), best_pick_wrong);
    EXPECT_LT(mean_deg, 0.6);
    EXPECT_LT(p99_deg, 4.5);
  }
}

// Oblique views are not ambiguous: the mirrored candidate explains the corners much worse.
// Near-frontal views of a small, far tag are: the mirrored candidate, many degrees away,
// fits to within a typical detector noise.
TEST(TagPose, AmbiguityShrinksWithObliqueness) {
  const CameraIntrinsics K = designCamera(false);
  std::array<Vec2, 4> c;
  ASSERT_TRUE(
      projectTag(K, rotY(deg2rad(45.0)) * frontalR_CT(), Vec3(0.05, -0.03, 1.2), kTagSize, c));
  TagPoseCandidates oblique;
  ASSERT_TRUE(solveTagPose(K, c, kTagSize, oblique));
  ASSERT_EQ(oblique.count, 2);
  EXPECT_LT(oblique.candidates[0].reprojection_rms_px, 1e-6);
  EXPECT_GT(oblique.candidates[1].reprojection_rms_px, 1.0);

  ASSERT_TRUE(projectTag(K, rotY(deg2rad(8.0)) * frontalR_CT(), Vec3(0.0, 0.0, 2.0), kTagSize, c));
  TagPoseCandidates frontal;
  ASSERT_TRUE(solveTagPose(K, c, kTagSize, frontal));
  ASSERT_EQ(frontal.count, 2);
  const double separation_deg =
      rad2deg(rotationAngleBetween(frontal.candidates[0].R_CT, frontal.candidates[1].R_CT));
  std::printf(
      "[ tag pose ] 0.1 m tag at 2 m tilted 8 deg: candidates %.2f deg apart, RMS "
      "%.2g px and %.3f px; at 45 deg from 1.2 m the mirrored one has %.2f px\n",
      separation_deg, frontal.candidates[0].reprojection_rms_px,
      frontal.candidates[1].reprojection_rms_px, oblique.candidates[1].reprojection_rms_px);
  EXPECT_LT(frontal.candidates[0].reprojection_rms_px, 1e-6);
  EXPECT_LT(frontal.candidates[1].reprojection_rms_px, 0.25);
  EXPECT_GT(separation_deg, 12.0);
}

TEST(TagPose, DegenerateInputIsRejected) {
  const CameraIntrinsics K = designCamera(false);
  TagPoseCandidates out;
  std::array<Vec2, 4> line = {Vec2(100, 100), Vec2(150, 100), Vec2(200, 100), Vec2(250, 100)};
  EXPECT_FALSE(solveTagPose(K, line, kTagSize, out));
  EXPECT_EQ(out.count, 0);
  std::array<Vec2, 4> c;
  ASSERT_TRUE(projectTag(K, frontalR_CT(), Vec3(0, 0, 1.5), kTagSize, c));
  EXPECT_FALSE(solveTagPose(K, c, 0.0, out));
  EXPECT_FALSE(solveTagPose(K, c, -0.1, out));
  std::array<Vec2, 4> nan = c;
  nan[2].x() = std::nan("");
  EXPECT_FALSE(solveTagPose(K, nan, kTagSize, out));
  EXPECT_EQ(out.count, 0);
  // Corners in the mirrored order (a tag seen from behind) are not a physical pose.
  ASSERT_TRUE(projectTag(K, rotY(deg2rad(30.0)) * frontalR_CT(), Vec3(0, 0, 1.5), kTagSize, c));
  const std::array<Vec2, 4> mirrored = {c[1], c[0], c[3], c[2]};
  EXPECT_FALSE(solveTagPose(K, mirrored, kTagSize, out));
  EXPECT_EQ(out.count, 0);
}

// Scale: the translation follows the stated tag size (a tag twice as big is twice as far).
TEST(TagPose, TranslationScalesWithTagSize) {
  const CameraIntrinsics K = designCamera(true);
  std::array<Vec2, 4> c;
  const Mat3 R = rotX(deg2rad(20.0)) * frontalR_CT();
  const Vec3 t(-0.2, 0.1, 1.6);
  ASSERT_TRUE(projectTag(K, R, t, kTagSize, c));
  TagPoseCandidates a, b;
  ASSERT_TRUE(solveTagPose(K, c, kTagSize, a));
  ASSERT_TRUE(solveTagPose(K, c, 2.0 * kTagSize, b));
  EXPECT_LT((a.candidates[0].t_CT - t).norm(), 1e-8);
  EXPECT_LT((b.candidates[0].t_CT - 2.0 * t).norm(), 1e-8);
  EXPECT_LT(rotationAngleBetween(a.candidates[0].R_CT, b.candidates[0].R_CT), 1e-8);
}
