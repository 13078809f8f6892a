// The simulated testbed: camera, tags, placement, motion and imaging of one scenario.
// defaultScenario() is what `tagtruth run` shows a new user and what the end-to-end tests
// measure against; README.md describes its geometry.
#pragma once

#include <array>
#include <cstdint>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"
#include "tagtruth/platform/sim/motion_profile.hpp"

namespace tagtruth::platform::sim {

struct ImagingConfig {
  double exposure_s = 0.008;  // shutter open time; the frame is blurred over it
  int blur_subsamples = 4;    // sub-frame poses averaged across the exposure (1 = sharp)
  // Rolling shutter: first to last row, seconds (0: global shutter). Row y is exposed
  // readout_s * (y / h - 0.5) after the frame's time, which stays the middle row's
  // mid-exposure (the truth is given at it).
  double readout_s = 0.0;
  double noise_sigma_dn = 1.5;       // Gaussian sensor noise, 8-bit digital numbers
  double lighting_amplitude = 0.05;  // relative swing of the global gain (0.05 = +-5 %)
  double lighting_period_s = 23.0;   // period of the slow lighting change
  std::uint32_t seed = 1;            // background texture and noise; noise also mixes in the
                                     // frame sequence, so frames differ and runs repeat
  int supersampling = 4;             // S x S samples per pixel where a pixel straddles an edge
  double black_dn = 32.0;            // printed black under nominal light
  double white_dn = 212.0;           // paper white under nominal light
  // White margin around each tag's black square, in tag cells (the family's own white ring
  // is 1 cell; printed tags usually have more). Tags closer together than this (the
  // calibration plate) are drawn with their ring only.
  double quiet_zone_cells = 2.0;
  double ambient_shading = 0.78;  // face brightness = ambient + (1 - ambient) * max(0, n.l)
};

struct TestbedScenario {
  core::CameraIntrinsics intrinsics;           // incl. a realistic small distortion
  core::Mat3 R_IC = core::Mat3::Identity();    // camera placement (the known calibration)
  core::Vec3 p_I_camera = core::Vec3::Zero();  // camera centre in I, metres
  core::TagLayout layout;                      // tags on the testbed, in B
  MotionProfile motion;
  ImagingConfig imaging;
  double fps = 30.0;
  double duration_s = 60.0;
};

// 1280x720 at 30 fps: a C920-like camera 2.0 m from the testbed, looking down 32 deg, rolled
// 2 deg; a 0.40 x 0.40 x 0.30 m box with four 0.12 m tags on top (ids 0..3) and two 0.10 m
// tags on each side face (ids 4..11); paper-like manoeuvres for 60 s.
[[nodiscard]] TestbedScenario defaultScenario();
// 640x480 with a wider lens (fx 560) 2.8 m away and only 15 deg down, so the side tags are
// 15-20 px and the top ones seen at a grazing angle; 30 ms exposure (more blur), 8 DN noise,
// +-25 % lighting, vigorous manoeuvres (wobble up to about 9 deg): most frames give a pose
// from two tags of one face, some from one tag or none, and the raw pose is off by more than
// 10 deg at times (tests/e2e/test_sim_accuracy.cpp prints how often).
[[nodiscard]] TestbedScenario hardScenario();

// The default geometry with fast slews and reversals (MotionProfile::fastManeuvers: yaw
// up to 60 deg/s, accelerations up to about 70 deg/s^2) and a long 20 ms exposure, so the
// tags smear by up to several pixels during the slews; 3 DN noise.
[[nodiscard]] TestbedScenario fastScenario();

// Number of frames the scenario lasts (duration_s * fps, rounded).
[[nodiscard]] std::uint64_t frameCount(const TestbedScenario& s);

// The camera attitude used by the presets, built from three angles so it can be written
// down exactly: the optical axis points at azimuth azimuth_rad (about z_I, from x_I) and
// depression_rad below the horizon, then rolls roll_rad about itself:
// R_IC = Rz(azimuth) * Ry(-depression) * R_level * Rz(roll), with R_level the camera looking
// along x_I (x_C = y_I, y_C = z_I, z_C = x_I).
[[nodiscard]] core::Mat3 cameraAttitude(double azimuth_rad, double depression_rad, double roll_rad);

// The calibration plate's attitude in tower slot k (0..5): R_IP = Rz(k * 60 deg), at the
// origin of I (paper Sec. IV).
inline constexpr int kCalibrationSlots = 6;
[[nodiscard]] core::Mat3 calibrationPlateAttitude(int slot);

// Where a tag's corners appear in the image (OpenCV pixel convention, with distortion), in
// DESIGN.md's order: T (-s/2,-s/2), (+s/2,-s/2), (+s/2,+s/2), (-s/2,+s/2). The body (or
// plate) rotates about the origin of I: p_I = R_IB * p_B. False when a corner is behind
// the camera.
[[nodiscard]] bool projectTagCorners(const core::CameraIntrinsics& K, const core::Mat3& R_IC,
                                     const core::Vec3& p_I_camera, const core::Mat3& R_IB,
                                     const core::TagPlacement& tag,
                                     std::array<core::Vec2, 4>& corners_px);

// Angle between the tag's face normal and the line of sight to the camera (0 = seen face
// on, > 90 deg = seen from behind).
[[nodiscard]] double tagObliquity(const core::Vec3& p_I_camera, const core::Mat3& R_IB,
                                  const core::TagPlacement& tag);

}  // namespace tagtruth::platform::sim
