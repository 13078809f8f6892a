// Rolling-shutter correction (core/rolling_shutter.hpp) on synthetic corners, each imaged
// at its own row's time while the body turns about a pivot.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rolling_shutter.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

using namespace tagtruth::core;

namespace {

TagLayout sideLayout() {
  TagLayout layout;
  Mat3 side;
  side.col(0) = Vec3(0.0, 1.0, 0.0);
  side.col(1) = Vec3(0.0, 0.0, -1.0);
  side.col(2) = Vec3(-1.0, 0.0, 0.0);
  const double pos[4][3] = {
      {-0.1, -0.15, -0.12}, {-0.1, 0.15, -0.10}, {-0.1, 0.0, 0.13}, {-0.05, 0.2, 0.1}};
  for (int i = 0; i < 4; ++i) {
    TagPlacement t;
    t.id = i;
    t.size_m = 0.1;
    t.R_BT = side * rotY(deg2rad(8.0 * (i - 1.5)));
    t.p_B = Vec3(pos[i][0], pos[i][1], pos[i][2]);
    EXPECT_TRUE(layout.add(t));
  }
  return layout;
}

// The pixel of body point P when the body, at (R_CB, t_CB) at the frame's time, has
// turned for dt at omega about the pivot c.
bool pixelAt(const CameraIntrinsics& K, const Mat3& R_CB, const Vec3& t_CB, const Vec3& c,
             const Vec3& omega, double dt, const Vec3& P, Vec2& px) {
  const Vec3 centre_C = R_CB * c + t_CB;
  return projectPoint(K, centre_C + R_CB * expSO3(omega * dt) * (P - c), px);
}

}  // namespace

TEST(RollingShutter, CornersAreMovedToTheFramesTimeAndThePoseFollows) {
  CameraIntrinsics K;  // 1280x720
  K.distortion = {0.05, -0.1, 0.0, 0.0, 0.0};
  const TagLayout layout = sideLayout();
  Mat3 R_CB;
  R_CB << 0, 1, 0, 0, 0, 1, 1, 0, 0;
  R_CB = R_CB * rotationFromEuler321({deg2rad(3.0), deg2rad(-2.0), deg2rad(15.0)});
  const Vec3 c(0.0, 0.0, 0.2);  // the pivot in B
  const Vec3 t_CB = Vec3(0.02, 0.05, 1.8) - R_CB * c;
  const Vec3 omega(deg2rad(8.0), deg2rad(-6.0), deg2rad(50.0));  // a fast yaw slew
  const double readout = 0.030;

  // Each corner where it is imaged: at its own row's time (solved for the row by a few
  // fixed-point steps, as the row depends on where the corner is).
  DetectionSet observed, at_frame_time;
  for (const TagPlacement& tag : layout) {
    TagDetection d, ref;
    d.id = ref.id = tag.id;
    for (int i = 0; i < 4; ++i) {
      const Vec3 P = tag.p_B + tag.R_BT * tagCornerInTag(i, tag.size_m);
      Vec2 px;
      ASSERT_TRUE(pixelAt(K, R_CB, t_CB, c, omega, 0.0, P, px));
      ref.corners_px[static_cast<std::size_t>(i)] = px;
      for (int it = 0; it < 5; ++it)
        ASSERT_TRUE(pixelAt(K, R_CB, t_CB, c, omega, readout * (px.y() / K.height - 0.5), P, px));
      d.corners_px[static_cast<std::size_t>(i)] = px;
    }
    ASSERT_TRUE(observed.push(d));
    ASSERT_TRUE(at_frame_time.push(ref));
  }

  // The prediction: the attitude and rates a little off (what a filter gives), the
  // translation from the last frame, 5 mm off.
  const Mat3 R_pred = R_CB * expSO3(Vec3(0.002, -0.001, 0.003));
  const Vec3 omega_pred = omega * 1.05 + Vec3(0.005, 0.0, -0.005);
  DetectionSet corrected = observed;
  EXPECT_EQ(correctRollingShutter(K, layout, readout, R_pred, t_CB + Vec3(0.005, 0.0, 0.0), c,
                                  omega_pred, corrected),
            16);
  double before = 0.0, after = 0.0;
  for (std::size_t k = 0; k < corrected.count; ++k)
    for (std::size_t i = 0; i < 4; ++i) {
      before = std::max(
          before, (observed.items[k].corners_px[i] - at_frame_time.items[k].corners_px[i]).norm());
      after = std::max(
          after, (corrected.items[k].corners_px[i] - at_frame_time.items[k].corners_px[i]).norm());
    }
  BodyPoseSolver solver;
  BodyPoseResult raw, fixed;
  ASSERT_TRUE(solver.solve(K, layout, observed, &R_CB, raw));
  ASSERT_TRUE(solver.solve(K, layout, corrected, &R_CB, fixed));
  const double raw_deg = rad2deg(rotationAngleBetween(raw.R_CB, R_CB));
  const double fixed_deg = rad2deg(rotationAngleBetween(fixed.R_CB, R_CB));
  std::printf(
      "[ rolling shutter ] 30 ms readout at 50 deg/s: worst corner %.3f px -> %.4f px, "
      "pose error %.4f -> %.5f deg\n",
      before, after, raw_deg, fixed_deg);
  // The tags span ~200 of 720 rows: +-4 ms about the middle row, a quarter pixel.
  EXPECT_GT(before, 0.2);
  EXPECT_LT(after, 0.1 * before);
  EXPECT_LT(fixed_deg, 0.1 * raw_deg);
}

TEST(RollingShutter, NoReadoutOrUnknownTagsLeaveCornersAlone) {
  const CameraIntrinsics K;
  const TagLayout layout = sideLayout();
  DetectionSet det;
  TagDetection d;
  d.id = 99;  // not in the layout
  d.corners_px = {Vec2(10, 20), Vec2(30, 20), Vec2(30, 40), Vec2(10, 40)};
  ASSERT_TRUE(det.push(d));
  const Mat3 R = Mat3::Identity();
  EXPECT_EQ(
      correctRollingShutter(K, layout, 0.03, R, Vec3(0, 0, 2), Vec3::Zero(), Vec3(0, 0, 1), det),
      0);
  EXPECT_EQ(det.items[0].corners_px[0], Vec2(10, 20));
  det.items[0].id = 0;
  EXPECT_EQ(
      correctRollingShutter(K, layout, 0.0, R, Vec3(0, 0, 2), Vec3::Zero(), Vec3(0, 0, 1), det), 0);
}
