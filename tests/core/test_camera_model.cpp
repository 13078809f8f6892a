// Camera model (DESIGN.md "Frames and conventions"): OpenCV pinhole + [k1 k2 p1 p2 k3],
// pixel centres at integer coordinates, and the analytic projection Jacobian the pose
// solvers use (tag_pose.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

using namespace tagtruth::core;

namespace {

CameraIntrinsics c920Like() {
  CameraIntrinsics K;  // DESIGN.md camera: 1280x720, fx = fy = 920
  K.distortion = {0.1, -0.2, 0.0, 0.0, 0.0};
  return K;
}

CameraIntrinsics withTangential() {
  CameraIntrinsics K;
  K.fx = 915.0;
  K.fy = 921.0;
  K.cx = 641.2;
  K.cy = 357.9;
  K.distortion = {0.1, -0.2, 0.0015, -0.0008, 0.05};
  return K;
}

}  // namespace

TEST(CameraModel, PixelCentreConventionAndAprilTagOffset) {
  const CameraIntrinsics K;
  Vec2 px;
  ASSERT_TRUE(projectPoint(K, Vec3(0.0, 0.0, 2.0), px));
  EXPECT_DOUBLE_EQ(px.x(), K.cx);
  EXPECT_DOUBLE_EQ(px.y(), K.cy);
  // x right, y down: a point right of and below the axis lands right of and below centre.
  ASSERT_TRUE(projectPoint(K, Vec3(0.1, 0.05, 1.0), px));
  EXPECT_NEAR(px.x(), K.cx + 92.0, 1e-9);
  EXPECT_NEAR(px.y(), K.cy + 46.0, 1e-9);
  const Vec2 cv = fromAprilTagPixel(100.5, 20.25);
  EXPECT_DOUBLE_EQ(cv.x(), 100.0);
  EXPECT_DOUBLE_EQ(cv.y(), 19.75);
}

TEST(CameraModel, BehindCameraIsRejected) {
  const CameraIntrinsics K;
  Vec2 px(-7.0, -7.0);
  EXPECT_FALSE(projectPoint(K, Vec3(0.1, 0.1, 0.0), px));
  EXPECT_FALSE(projectPoint(K, Vec3(0.1, 0.1, -1.0), px));
  EXPECT_EQ(px, Vec2(-7.0, -7.0));
  Mat23 J;
  EXPECT_FALSE(projectPointWithJacobian(K, Vec3(0.0, 0.0, -0.5), px, J));
}

TEST(CameraModel, DistortionKnownValue) {
  CameraIntrinsics K;
  K.distortion = {0.1, -0.2, 0.01, 0.02, 0.3};
  // By hand: x = 0.3, y = -0.2, r2 = 0.13, radial = 1 + 0.013 - 0.00338 + 0.000659100
  const Vec2 d = distortNormalized(K, Vec2(0.3, -0.2));
  const double radial = 1.0 + 0.1 * 0.13 - 0.2 * 0.0169 + 0.3 * 0.002197;
  EXPECT_NEAR(d.x(), 0.3 * radial + 2 * 0.01 * 0.3 * -0.2 + 0.02 * (0.13 + 2 * 0.09), 1e-15);
  EXPECT_NEAR(d.y(), -0.2 * radial + 0.01 * (0.13 + 2 * 0.04) + 2 * 0.02 * 0.3 * -0.2, 1e-15);
}

// undistortPixel(normalizedToPixel(x)) == x up to the image corners, for a C920-like lens.
TEST(CameraModel, DistortionRoundTripToImageCorners) {
  for (const CameraIntrinsics& K : {c920Like(), withTangential()}) {
    const double corners[][2] = {{0.0, 0.0},
                                 {K.width - 1.0, 0.0},
                                 {K.width - 1.0, K.height - 1.0},
                                 {0.0, K.height - 1.0},
                                 {K.cx, K.cy},
                                 {K.width - 1.0, K.cy},
                                 {K.cx, 0.0}};
    for (const auto& c : corners) {
      const Vec2 px(c[0], c[1]);
      const Vec2 xn = undistortPixel(K, px);
      const Vec2 back = normalizedToPixel(K, xn);
      EXPECT_NEAR((back - px).norm(), 0.0, 1e-7) << px.transpose();
      // The other direction: normalised point -> pixel -> normalised point.
      const Vec2 again = undistortPixel(K, normalizedToPixel(K, xn));
      EXPECT_NEAR((again - xn).norm(), 0.0, 1e-10) << px.transpose();
    }
    // Distortion is real here: the corner of the image moves by many pixels.
    const Vec2 corner_xn = undistortPixel(K, Vec2(0.0, 0.0));
    const Vec2 pinhole(K.fx * corner_xn.x() + K.cx, K.fy * corner_xn.y() + K.cy);
    EXPECT_GT((pinhole - Vec2(0.0, 0.0)).norm(), 3.0);
  }
}

// The analytic d(pixel)/d(p_C) equals central differences, with distortion.
TEST(CameraModel, ProjectionJacobianMatchesNumerical) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> xy(-0.6, 0.6), z(0.4, 3.0);
  for (const CameraIntrinsics& K : {CameraIntrinsics{}, c920Like(), withTangential()}) {
    for (int trial = 0; trial < 200; ++trial) {
      const double depth = z(rng);
      const Vec3 p(xy(rng) * depth, xy(rng) * depth * 0.6, depth);
      Vec2 px;
      Mat23 J;
      ASSERT_TRUE(projectPointWithJacobian(K, p, px, J));
      Vec2 ref;
      ASSERT_TRUE(projectPoint(K, p, ref));
      EXPECT_NEAR((px - ref).norm(), 0.0, 1e-9);
      Mat23 Jn;
      for (int k = 0; k < 3; ++k) {
        const double h = 1e-6 * depth;
        Vec3 dp = Vec3::Zero();
        dp(k) = h;
        Vec2 plus, minus;
        ASSERT_TRUE(projectPoint(K, p + dp, plus));
        ASSERT_TRUE(projectPoint(K, p - dp, minus));
        Jn.col(k) = (plus - minus) / (2.0 * h);
      }
      EXPECT_LT((J - Jn).cwiseAbs().maxCoeff(), 1e-5 * (1.0 + J.cwiseAbs().maxCoeff()))
          << "J\n"
          << J << "\nnumerical\n"
          << Jn;
    }
  }
}
