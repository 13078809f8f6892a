#include "tagtruth/platform/sim/scenario.hpp"

#include <algorithm>
#include <cmath>

namespace tagtruth::platform::sim {
namespace {

using core::deg2rad;
using core::Mat3;
using core::Vec3;

// The testbed body of the presets: a 0.40 x 0.40 x 0.30 m box on the bearing. B has z
// down, so the box spans z in [-0.35, -0.05] and its top face is z = -0.35.
constexpr double kBoxHalfWidth_m = 0.20;
constexpr double kBoxTop_m = -0.35;
constexpr double kSideTagHeight_m = -0.20;
constexpr double kTopTagSize_m = 0.12;
constexpr double kSideTagSize_m = 0.10;
constexpr double kTagOffset_m = 0.10;  // tag centres from the face centre, both faces

// Frame T on a face with outward normal n (in B): z_T = n; on the sides y_T points up
// (-z_B) as a tag printed upright and stuck on would.
Mat3 sideTagRotation(const Vec3& n) {
  const Vec3 y = -Vec3::UnitZ();
  Mat3 R;
  R.col(0) = y.cross(n);
  R.col(1) = y;
  R.col(2) = n;
  return R;
}

core::TagLayout testbedLayout() {
  core::TagLayout layout;
  int id = 0;
  // Top face, printed face up (z_T = -z_B, as on the calibration plate), each tag turned a
  // further quarter turn in its own plane so that pose code cannot assume one orientation.
  const double o = kTagOffset_m;
  const Vec3 top_centres[4] = {
      {o, -o, kBoxTop_m}, {o, o, kBoxTop_m}, {-o, o, kBoxTop_m}, {-o, -o, kBoxTop_m}};
  const Mat3 face_up = Vec3(1.0, -1.0, -1.0).asDiagonal();
  for (int k = 0; k < 4; ++k) {
    core::TagPlacement t;
    t.id = id++;
    t.size_m = kTopTagSize_m;
    t.R_BT = face_up * core::rotZ(deg2rad(90.0 * k));
    t.p_B = top_centres[k];
    (void)layout.add(t);
  }
  // Two tags on each side face: +x, +y, -x, -y.
  const Vec3 normals[4] = {Vec3::UnitX(), Vec3::UnitY(), -Vec3::UnitX(), -Vec3::UnitY()};
  for (const Vec3& n : normals) {
    const Mat3 R_BT = sideTagRotation(n);
    for (double side : {-1.0, 1.0}) {
      core::TagPlacement t;
      t.id = id++;
      t.size_m = kSideTagSize_m;
      t.R_BT = R_BT;
      t.p_B = kBoxHalfWidth_m * n + side * kTagOffset_m * R_BT.col(0) +
              kSideTagHeight_m * Vec3::UnitZ();
      (void)layout.add(t);
    }
  }
  return layout;
}

}  // namespace

Mat3 cameraAttitude(double azimuth_rad, double depression_rad, double roll_rad) {
  Mat3 R_level;
  R_level << 0, 0, 1,  //
      1, 0, 0,         //
      0, 1, 0;
  return core::rotZ(azimuth_rad) * core::rotY(-depression_rad) * R_level * core::rotZ(roll_rad);
}

Mat3 calibrationPlateAttitude(int slot) {
  return core::rotZ(deg2rad(60.0 * slot));
}

std::uint64_t frameCount(const TestbedScenario& s) {
  return static_cast<std::uint64_t>(std::llround(std::max(0.0, s.duration_s * s.fps)));
}

TestbedScenario defaultScenario() {
  TestbedScenario s;
  // A Logitech C920-like webcam at 1280x720: about 70 deg horizontal field of view, the
  // principal point a little off centre, mild barrel/pincushion terms.
  s.intrinsics.width = 1280;
  s.intrinsics.height = 720;
  s.intrinsics.fx = 930.0;
  s.intrinsics.fy = 930.0;
  s.intrinsics.cx = 641.2;
  s.intrinsics.cy = 358.7;
  s.intrinsics.distortion = {0.06, -0.12, 0.0004, -0.0003, 0.0};
  // Beside the testbed on its +x side, 2.0 m from the point (0, 0, -0.25) m it looks at,
  // 32 deg down so the top tags are always seen, rolled 2 deg as a hand-mounted camera is.
  s.R_IC = cameraAttitude(deg2rad(180.0), deg2rad(32.0), deg2rad(2.0));
  const Vec3 aim(0.0, 0.0, -0.25);
  s.p_I_camera = aim - 2.0 * s.R_IC.col(2);
  s.layout = testbedLayout();
  s.motion = MotionProfile::paperManeuvers();
  s.imaging = ImagingConfig{};
  s.fps = 30.0;
  s.duration_s = 60.0;
  return s;
}

TestbedScenario hardScenario() {
  TestbedScenario s = defaultScenario();
  s.intrinsics.width = 640;
  s.intrinsics.height = 480;
  s.intrinsics.fx = 560.0;
  s.intrinsics.fy = 560.0;
  s.intrinsics.cx = 322.4;
  s.intrinsics.cy = 237.1;
  s.intrinsics.distortion = {0.09, -0.20, 0.0008, -0.0005, 0.05};
  s.R_IC = cameraAttitude(deg2rad(186.0), deg2rad(15.0), deg2rad(-3.0));
  const Vec3 aim(0.0, 0.0, -0.25);
  s.p_I_camera = aim - 2.8 * s.R_IC.col(2);
  s.motion = MotionProfile::vigorousManeuvers();
  s.imaging.exposure_s = 0.030;
  s.imaging.blur_subsamples = 8;
  s.imaging.noise_sigma_dn = 8.0;
  s.imaging.lighting_amplitude = 0.25;
  s.imaging.lighting_period_s = 11.0;
  s.imaging.seed = 7;
  return s;
}

TestbedScenario fastScenario() {
  TestbedScenario s = defaultScenario();
  s.motion = MotionProfile::fastManeuvers();
  s.imaging.exposure_s = 0.020;
  s.imaging.blur_subsamples = 8;
  s.imaging.noise_sigma_dn = 3.0;
  s.imaging.seed = 11;
  return s;
}

bool projectTagCorners(const core::CameraIntrinsics& K, const Mat3& R_IC, const Vec3& p_I_camera,
                       const Mat3& R_IB, const core::TagPlacement& tag,
                       std::array<core::Vec2, 4>& corners_px) {
  const double h = tag.size_m / 2.0;
  const Vec3 corners_T[4] = {{-h, -h, 0.0}, {h, -h, 0.0}, {h, h, 0.0}, {-h, h, 0.0}};
  const Mat3 R_CI = R_IC.transpose();
  for (int i = 0; i < 4; ++i) {
    const Vec3 p_B = tag.p_B + tag.R_BT * corners_T[i];
    const Vec3 p_C = R_CI * (R_IB * p_B - p_I_camera);
    if (!core::projectPoint(K, p_C, corners_px[static_cast<std::size_t>(i)])) return false;
  }
  return true;
}

double tagObliquity(const Vec3& p_I_camera, const Mat3& R_IB, const core::TagPlacement& tag) {
  const Vec3 n_I = R_IB * tag.R_BT.col(2);
  const Vec3 to_camera = (p_I_camera - R_IB * tag.p_B).normalized();
  return std::acos(std::clamp(n_I.dot(to_camera), -1.0, 1.0));
}

}  // namespace tagtruth::platform::sim
