// The presets' geometry: the known calibration is a rotation, the camera looks at the
// testbed, and at every yaw enough tags are in full view and not too oblique. Also the
// promise of the hard preset: single-tag poses from the real detector go wrong by more
// than 10 deg at times.
#include <apriltag/apriltag.h>
#include <apriltag/apriltag_pose.h>
#include <apriltag/tag36h11.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <set>
#include <vector>

#include "tagtruth/platform/sim/sim_camera.hpp"

namespace {

using namespace tagtruth;
using namespace tagtruth::platform::sim;
using core::deg2rad;
using core::Mat3;
using core::rad2deg;
using core::Vec2;
using core::Vec3;

// Tags fully in the image, white margin included, and within max_obliquity of face on.
int tagsInGoodView(const TestbedScenario& s, const Mat3& R_IB, double max_obliquity_rad) {
  int n = 0;
  for (const core::TagPlacement& tag : s.layout) {
    core::TagPlacement outer = tag;
    outer.size_m = tag.size_m * (8.0 + 2.0 * s.imaging.quiet_zone_cells) / 8.0;
    std::array<Vec2, 4> c;
    if (!projectTagCorners(s.intrinsics, s.R_IC, s.p_I_camera, R_IB, outer, c)) continue;
    bool inside = true;
    for (const Vec2& p : c)
      inside = inside && p.x() >= 0 && p.y() >= 0 && p.x() <= s.intrinsics.width - 1 &&
               p.y() <= s.intrinsics.height - 1;
    if (inside && tagObliquity(s.p_I_camera, R_IB, tag) <= max_obliquity_rad) ++n;
  }
  return n;
}

TEST(SimScenario, KnownCalibrationIsAnExactRotation) {
  for (const TestbedScenario& s : {defaultScenario(), hardScenario()}) {
    EXPECT_NEAR((s.R_IC.transpose() * s.R_IC - Mat3::Identity()).norm(), 0.0, 1e-14);
    EXPECT_NEAR(s.R_IC.determinant(), 1.0, 1e-14);
    // Raised above the testbed and looking down at it: the optical axis points below the
    // horizon (z_I down), and the tower's origin projects near the image centre. The
    // default looks down 32 deg onto the top tags; the hard preset only 15 deg, so it sees
    // the top at a grazing angle.
    EXPECT_LT(s.p_I_camera.z(), -0.9);
    const double depression = std::asin(s.R_IC.col(2).z());
    EXPECT_GT(rad2deg(depression), 12.0);
    EXPECT_LT(rad2deg(depression), 36.0);
    Vec2 px;
    ASSERT_TRUE(core::projectPoint(s.intrinsics,
                                   s.R_IC.transpose() * (Vec3(0, 0, -0.25) - s.p_I_camera), px));
    EXPECT_NEAR(px.x(), s.intrinsics.cx, 1.0);
    EXPECT_NEAR(px.y(), s.intrinsics.cy, 1.0);
  }
  // The default is written down as three angles; check one entry by hand:
  // the optical axis (third column) = (-cos 32, 0, sin 32) in I.
  const TestbedScenario d = defaultScenario();
  EXPECT_NEAR(d.R_IC(0, 2), -std::cos(deg2rad(32.0)), 1e-15);
  EXPECT_NEAR(d.R_IC(1, 2), 0.0, 1e-15);
  EXPECT_NEAR(d.R_IC(2, 2), std::sin(deg2rad(32.0)), 1e-15);
  EXPECT_NEAR((d.p_I_camera - Vec3(0, 0, -0.25)).norm(), 2.0, 1e-12);
}

TEST(SimScenario, PresetsAreWhatTheirNamesSay) {
  const TestbedScenario d = defaultScenario(), h = hardScenario();
  EXPECT_EQ(d.intrinsics.width, 1280);
  EXPECT_EQ(d.intrinsics.height, 720);
  EXPECT_DOUBLE_EQ(d.fps, 30.0);
  EXPECT_EQ(frameCount(d), 1800u);
  EXPECT_TRUE(d.intrinsics.hasDistortion());
  EXPECT_EQ(h.intrinsics.width, 640);
  EXPECT_EQ(h.intrinsics.height, 480);
  EXPECT_GT(h.p_I_camera.norm(), d.p_I_camera.norm());
  EXPECT_GT(h.imaging.exposure_s, d.imaging.exposure_s);
  EXPECT_GT(h.imaging.noise_sigma_dn, d.imaging.noise_sigma_dn);
  // Layout: unique ids 0..11, proper rotations, every tag on the surface of the box.
  ASSERT_EQ(d.layout.size(), 12u);
  std::set<int> ids;
  for (const core::TagPlacement& t : d.layout) {
    ids.insert(t.id);
    EXPECT_NEAR((t.R_BT.transpose() * t.R_BT - Mat3::Identity()).norm(), 0.0, 1e-14);
    EXPECT_NEAR(t.R_BT.determinant(), 1.0, 1e-14);
    EXPECT_GE(t.size_m, 0.08);
    EXPECT_LE(t.size_m, 0.12);
    // The face normal points out of the box: the tag's centre lies on the face it faces.
    const Vec3 n = t.R_BT.col(2);
    const Vec3 box_centre(0, 0, -0.20);
    EXPECT_GT(n.dot(t.p_B - box_centre), 0.14) << t.id;
  }
  EXPECT_EQ(ids.size(), 12u);
  EXPECT_EQ(*ids.begin(), 0);
  EXPECT_EQ(*ids.rbegin(), 11);
}

TEST(SimScenario, EnoughTagsInGoodViewAtEveryYaw) {
  for (const bool hard : {false, true}) {
    const TestbedScenario s = hard ? hardScenario() : defaultScenario();
    int fewest = 100, fewest_top = 100;
    for (double roll : {-6.0, 0.0, 6.0}) {
      for (double pitch : {-6.0, 0.0, 6.0}) {
        for (int yaw = -180; yaw < 180; ++yaw) {
          const Mat3 R_IB = core::rotationFromEuler321(
              {deg2rad(roll), deg2rad(pitch), deg2rad(static_cast<double>(yaw))});
          const int n = tagsInGoodView(s, R_IB, deg2rad(60.0));
          fewest = std::min(fewest, n);
          EXPECT_GE(n, 2) << "yaw " << yaw << " roll " << roll << " pitch " << pitch;
          // At least three of the four top tags are seen within 70 deg of face on at every
          // yaw (the fourth may tilt away by a few degrees more).
          int top = 0;
          for (int id = 0; id < 4; ++id)
            top += tagObliquity(s.p_I_camera, R_IB, *s.layout.find(id)) < deg2rad(70.0);
          fewest_top = std::min(fewest_top, top);
        }
      }
    }
    // The default sees the top face well at every yaw; the hard preset's grazing view
    // need not (that is part of what makes it hard).
    if (!hard) {
      EXPECT_GE(fewest_top, 3);
    }
    std::printf(
        "%dx%d: at least %d tags within 60 deg of face on at every yaw, %d of them on top\n",
        s.intrinsics.width, s.intrinsics.height, fewest, fewest_top);
  }
}

TEST(SimScenario, TagsAreLargeEnoughToDetect) {
  // Edge of the black square in pixels for the default camera: tens of pixels.
  const TestbedScenario s = defaultScenario();
  std::array<Vec2, 4> c;
  ASSERT_TRUE(projectTagCorners(s.intrinsics, s.R_IC, s.p_I_camera, Mat3::Identity(),
                                *s.layout.find(4), c));
  const double edge = (c[1] - c[0]).norm();
  EXPECT_GT(edge, 35.0);
  EXPECT_LT(edge, 80.0);
}

// Single-tag attitude error of the library's own estimate_tag_pose() on rendered frames:
// the "raw" measurement whose failures the filter has to ride through.
double worstSingleTagError(const TestbedScenario& s, int frames, int& poses) {
  SimCamera cam(s, {});
  apriltag_family_t* tf = tag36h11_create();
  apriltag_detector_t* td = apriltag_detector_create();
  apriltag_detector_add_family(td, tf);
  td->nthreads = 1;
  std::vector<std::uint8_t> px(static_cast<std::size_t>(s.intrinsics.width) * s.intrinsics.height);
  double worst = 0.0;
  poses = 0;
  const Mat3 flip = Vec3(1, -1, -1).asDiagonal();
  for (int k = 0; k < frames; ++k) {
    const std::uint64_t seq = 300 + 9 * static_cast<std::uint64_t>(k);
    cam.renderFrame(seq, px.data(), s.intrinsics.width);
    image_u8_t im{s.intrinsics.width, s.intrinsics.height, s.intrinsics.width, px.data()};
    zarray_t* dets = apriltag_detector_detect(td, &im);
    const Mat3 R_IB_true = core::rotationFromEuler321(cam.truthForSequence(seq).attitude);
    for (int i = 0; i < zarray_size(dets); ++i) {
      apriltag_detection_t* det = nullptr;
      zarray_get(dets, i, &det);
      const core::TagPlacement* tag = s.layout.find(det->id);
      if (tag == nullptr) continue;
      apriltag_detection_info_t info{det,
                                     tag->size_m,
                                     s.intrinsics.fx,
                                     s.intrinsics.fy,
                                     s.intrinsics.cx + 0.5,
                                     s.intrinsics.cy + 0.5};
      apriltag_pose_t pose;
      estimate_tag_pose(&info, &pose);
      Mat3 R_apriltag;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) R_apriltag(r, c) = MATD_EL(pose.R, r, c);
      // DESIGN.md: R_apriltag = R_CT * diag(1, -1, -1).
      const Mat3 R_IB = s.R_IC * R_apriltag * flip * tag->R_BT.transpose();
      worst = std::max(worst, core::rotationAngleBetween(R_IB, R_IB_true));
      ++poses;
      // matd_destroy() is not exported by Debian's libapriltag; a matd_t is one calloc'ed
      // block (flexible array member).
      std::free(pose.R);
      std::free(pose.t);
    }
    apriltag_detections_destroy(dets);
  }
  apriltag_detector_destroy(td);
  tag36h11_destroy(tf);
  return worst;
}

TEST(SimScenario, HardPresetBreaksSingleTagPosesAtTimes) {
  int poses = 0;
  const double hard = rad2deg(worstSingleTagError(hardScenario(), 150, poses));
  std::printf("hard preset: worst single-tag attitude error %.1f deg over %d tag poses\n", hard,
              poses);
  EXPECT_GT(poses, 150);  // about two tags a frame: mostly the two of one side face
  EXPECT_GT(hard, 10.0);
}

}  // namespace
