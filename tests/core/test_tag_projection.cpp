// core::projectTag: the corners land where projectPoint puts the tag's corner points, in
// the detector's order, and the facing test tells the printed face from the back.
#include <gtest/gtest.h>

#include "tagtruth/core/geometry/tag_projection.hpp"

namespace tagtruth::core {
namespace {

CameraIntrinsics camera() {
  CameraIntrinsics K;
  K.width = 640;
  K.height = 480;
  K.fx = 500;
  K.fy = 500;
  K.cx = 319.5;
  K.cy = 239.5;
  K.distortion = {0.05, -0.1, 0.0, 0.0, 0.0};
  return K;
}

TEST(TagProjection, CornersAreTheProjectedCornerPointsInDetectorOrder) {
  const CameraIntrinsics K = camera();
  TagPlacement tag;
  tag.id = 3;
  tag.size_m = 0.1;
  tag.p_B = Vec3(0.05, -0.02, 0.0);
  tag.R_BT = rotationFromEuler321(Euler321{deg2rad(170.0), deg2rad(10.0), deg2rad(20.0)});
  const Mat3 R_CB = rotationFromEuler321(Euler321{deg2rad(5.0), deg2rad(-3.0), deg2rad(2.0)});
  const Vec3 t_CB(0.1, 0.05, 1.5);
  ProjectedTag p;
  ASSERT_TRUE(projectTag(K, tag, R_CB, t_CB, p));
  const double h = 0.05;
  const Vec3 corners[4] = {Vec3(-h, -h, 0), Vec3(h, -h, 0), Vec3(h, h, 0), Vec3(-h, h, 0)};
  for (int i = 0; i < 4; ++i) {
    const Vec3 p_C = R_CB * (tag.R_BT * corners[i] + tag.p_B) + t_CB;
    Vec2 px;
    ASSERT_TRUE(projectPoint(K, p_C, px));
    EXPECT_NEAR((p.corners_px[static_cast<std::size_t>(i)] - px).norm(), 0.0, 1e-9) << i;
    EXPECT_LE(p.min_px.x(), px.x());
    EXPECT_GE(p.max_px.y(), px.y());
  }
  EXPECT_GT(p.min_edge_px, 25.0);  // 0.1 m at ~1.5 m, f 500: ~33 px, a little tilted
  EXPECT_LT(p.min_edge_px, 34.0);
  EXPECT_NEAR(p.depth_m, (R_CB * tag.p_B + t_CB).z(), 1e-12);
}

TEST(TagProjection, FacingTellsTheFaceFromTheBack) {
  const CameraIntrinsics K = camera();
  TagPlacement tag;
  tag.size_m = 0.1;
  // Tag z (out of the face) along -z_C: the face looks at the camera.
  tag.R_BT = rotationFromEuler321(Euler321{deg2rad(180.0), 0.0, 0.0});
  ProjectedTag p;
  ASSERT_TRUE(projectTag(K, tag, Mat3::Identity(), Vec3(0, 0, 2), p));
  EXPECT_NEAR(p.facing_cos, 1.0, 1e-9);
  tag.R_BT = Mat3::Identity();  // z_T along +z_C: the camera sees its back
  ASSERT_TRUE(projectTag(K, tag, Mat3::Identity(), Vec3(0, 0, 2), p));
  EXPECT_NEAR(p.facing_cos, -1.0, 1e-9);
  EXPECT_FALSE(projectTag(K, tag, Mat3::Identity(), Vec3(0, 0, -2), p)) << "behind the camera";
  EXPECT_NEAR(faceOnTagPx(K, 0.1, 2.0), 25.0, 1e-12);
}

}  // namespace
}  // namespace tagtruth::core
