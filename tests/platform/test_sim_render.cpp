// The simulated camera's pictures, checked with the real AprilTag detector: the ids come
// back right and the corners land where the scenario's geometry says (DESIGN.md's corner
// order and the +0.5 px pixel convention included).
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "tagtruth/core/calibration/calibration_plate.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"

namespace {

using namespace tagtruth;
using namespace tagtruth::platform::sim;
using core::deg2rad;
using core::Vec2;

// The library's detector on one 8-bit frame (the camera buffer wrapped, not copied).
class AprilTagDetector {
 public:
  explicit AprilTagDetector(float decimate = 1.0f) {
    family_ = tag36h11_create();
    td_ = apriltag_detector_create();
    apriltag_detector_add_family(td_, family_);
    td_->quad_decimate = decimate;
    td_->nthreads = 1;
    td_->refine_edges = true;
  }
  ~AprilTagDetector() {
    apriltag_detector_destroy(td_);
    tag36h11_destroy(family_);
  }
  AprilTagDetector(const AprilTagDetector&) = delete;
  AprilTagDetector& operator=(const AprilTagDetector&) = delete;

  struct Found {
    int id;
    int hamming;
    std::array<Vec2, 4> corners;  // OpenCV convention (0.5 px subtracted)
  };
  std::vector<Found> detect(const std::uint8_t* pixels, int w, int h, int stride) {
    image_u8_t im{w, h, stride, const_cast<std::uint8_t*>(pixels)};
    zarray_t* dets = apriltag_detector_detect(td_, &im);
    std::vector<Found> out;
    for (int i = 0; i < zarray_size(dets); ++i) {
      apriltag_detection_t* d = nullptr;
      zarray_get(dets, i, &d);
      Found f{d->id, d->hamming, {}};
      for (int c = 0; c < 4; ++c) f.corners[c] = core::fromAprilTagPixel(d->p[c][0], d->p[c][1]);
      out.push_back(f);
    }
    apriltag_detections_destroy(dets);
    return out;
  }

 private:
  apriltag_family_t* family_ = nullptr;
  apriltag_detector_t* td_ = nullptr;
};

// A tag the camera should certainly see: all corners (and the white margin) inside the
// image and facing the camera within 70 deg.
bool clearlyVisible(const TestbedScenario& s, const core::Mat3& R_IB,
                    const core::TagPlacement& tag) {
  core::TagPlacement margin = tag;
  margin.size_m = tag.size_m * 12.0 / 8.0;
  std::array<Vec2, 4> c;
  if (!projectTagCorners(s.intrinsics, s.R_IC, s.p_I_camera, R_IB, margin, c)) return false;
  for (const Vec2& p : c)
    if (p.x() < 2 || p.y() < 2 || p.x() > s.intrinsics.width - 3 || p.y() > s.intrinsics.height - 3)
      return false;
  return tagObliquity(s.p_I_camera, R_IB, tag) < deg2rad(70.0);
}

struct CornerStats {
  int tags = 0;
  int corners = 0;
  double max_err = 0.0;
  double sum_sq = 0.0;
  Vec2 sum = Vec2::Zero();  // signed: a convention slip (0.5 px, corner order) shows here
};

using Detections = std::vector<AprilTagDetector::Found>;

// Checks every detection of one frame against the truth corners, and returns the number
// of clearly visible tags that were missed. Corners must land within 0.3 px of the truth
// for tags seen within 55 deg of face on, within 0.5 px up to 70 deg. Beyond that (the
// detector still finds side tags at 80 deg, squeezed to a few pixels across) only the id
// is checked: corner errors there are the detector's, up to 2 px.
int checkFrame(const TestbedScenario& s, const core::TagLayout& layout, const core::Mat3& R_IX,
               const Detections& found, CornerStats& stats) {
  std::vector<int> seen;
  for (const auto& f : found) {
    const core::TagPlacement* tag = layout.find(f.id);
    EXPECT_NE(tag, nullptr) << "detected id " << f.id << " is not in the layout";
    if (tag == nullptr) continue;
    std::array<Vec2, 4> truth;
    if (!projectTagCorners(s.intrinsics, s.R_IC, s.p_I_camera, R_IX, *tag, truth)) {
      ADD_FAILURE() << "tag " << f.id << " detected but behind the camera";
      continue;
    }
    const double obliquity = tagObliquity(s.p_I_camera, R_IX, *tag);
    seen.push_back(f.id);
    if (obliquity > deg2rad(70.0)) continue;
    EXPECT_EQ(f.hamming, 0) << "id " << f.id;
    const double tolerance = obliquity < deg2rad(55.0) ? 0.3 : 0.5;
    for (int c = 0; c < 4; ++c) {
      const Vec2 d = f.corners[c] - truth[c];
      const double e = d.norm();
      stats.max_err = std::max(stats.max_err, e);
      stats.sum_sq += e * e;
      stats.sum += d;
      ++stats.corners;
      EXPECT_LT(e, tolerance) << "tag " << f.id << " (obliquity " << core::rad2deg(obliquity)
                              << " deg) corner " << c << " at " << f.corners[c].transpose()
                              << " truth " << truth[c].transpose();
    }
    ++stats.tags;
  }
  int missed = 0;
  for (const core::TagPlacement& tag : layout)
    if (clearlyVisible(s, R_IX, tag) && std::find(seen.begin(), seen.end(), tag.id) == seen.end())
      ++missed;
  return missed;
}

void expectUnbiased(const CornerStats& stats, const char* what) {
  ASSERT_GT(stats.corners, 0);
  const Vec2 mean = stats.sum / stats.corners;
  std::printf("%s: %d tags, %d corners, corner error rms %.3f px, max %.3f px, mean (%.3f, %.3f)\n",
              what, stats.tags, stats.corners, std::sqrt(stats.sum_sq / stats.corners),
              stats.max_err, mean.x(), mean.y());
  EXPECT_LT(std::sqrt(stats.sum_sq / stats.corners), 0.15);
  EXPECT_LT(mean.norm(), 0.05);
}

// The default camera and tags, sharp and noise-free, the testbed turning at 45 deg/s from
// yaw -180 deg with a fixed tilt (no blur, so each frame is a still at a known yaw).
TestbedScenario sharpSweep() {
  TestbedScenario s = defaultScenario();
  s.imaging.noise_sigma_dn = 0.0;
  s.imaging.lighting_amplitude = 0.0;
  s.imaging.blur_subsamples = 1;
  s.imaging.exposure_s = 0.0;
  MotionSpec m;
  m.initial_yaw_rad = deg2rad(-180.0);
  m.roll_offset_rad = deg2rad(2.0);
  m.pitch_offset_rad = deg2rad(-1.5);
  m.yaw_segments[0] = {1.0, deg2rad(45.0)};
  m.yaw_segments[1] = {100.0, deg2rad(45.0)};
  m.yaw_segment_count = 2;
  s.motion = MotionProfile(m);
  return s;
}

TEST(SimRender, TagBitmapMatchesTheLibrarysOwnTagImage) {
  apriltag_family_t* family = tag36h11_create();
  for (int id : {0, 1, 7, 11, 100, 103, 586}) {
    TagBitmap bitmap;
    ASSERT_TRUE(makeTagBitmap(*family, id, bitmap));
    ASSERT_EQ(bitmap.total_width, 10);
    ASSERT_EQ(bitmap.width_at_border, 8);
    image_u8_t* im = apriltag_to_image(family, id);
    ASSERT_EQ(im->width, 10);
    int white = 0;
    for (int r = 0; r < 10; ++r) {
      for (int c = 0; c < 10; ++c) {
        EXPECT_EQ(bitmap.isWhite(c, r), im->buf[r * im->stride + c] > 127)
            << "id " << id << " cell " << c << "," << r;
        white += bitmap.isWhite(c, r);
      }
    }
    // The ring (36 cells) plus the set code bits; a tag is never all ring.
    EXPECT_GT(white, 36);
    // image_u8_destroy() lives in libapriltag-utils, which is not linked here; the image
    // and its buffer were calloc'ed by libapriltag (image_u8_create_stride).
    std::free(im->buf);
    std::free(im);
  }
  TagBitmap bitmap;
  EXPECT_FALSE(makeTagBitmap(*family, 587, bitmap));  // tag36h11 has 587 codes
  EXPECT_FALSE(makeTagBitmap(*family, -1, bitmap));
  tag36h11_destroy(family);
}

TEST(SimRender, RayTableInvertsTheCameraModel) {
  // Every tabulated ray, pushed back through the distortion model, lands on its pixel
  // corner; and it agrees with core's own undistortion.
  for (const TestbedScenario& s : {defaultScenario(), hardScenario()}) {
    const TagRenderer r(s.intrinsics, s.imaging);
    double worst_px = 0.0, worst_core = 0.0;
    for (int j = 0; j <= s.intrinsics.height; j += 7) {
      for (int i = 0; i <= s.intrinsics.width; i += 5) {
        const Vec2 ray = r.cornerRay(i, j);
        const Vec2 back = core::normalizedToPixel(s.intrinsics, ray);
        worst_px = std::max(worst_px, (back - Vec2(i - 0.5, j - 0.5)).norm());
        const Vec2 ref = core::undistortPixel(s.intrinsics, Vec2(i - 0.5, j - 0.5));
        worst_core = std::max(worst_core, (ref - ray).norm() * s.intrinsics.fx);
      }
    }
    EXPECT_LT(worst_px, 1e-3);  // the table is float: 1e-7 relative
    EXPECT_LT(worst_core, 1e-3);
  }
}

TEST(SimRender, SharpFramesDetectedWithTruthCornersAtSeveralYaws) {
  const TestbedScenario s = sharpSweep();
  SimCamera cam(s, {});
  AprilTagDetector detector;
  std::vector<std::uint8_t> frame(static_cast<std::size_t>(s.intrinsics.width) *
                                  s.intrinsics.height);
  CornerStats stats;
  // Yaw -177 .. +123 deg in steps of 37.5 deg.
  for (std::uint64_t seq = 32; seq < 32 + 9 * 25; seq += 25) {
    cam.renderFrame(seq, frame.data(), s.intrinsics.width);
    const Truth truth = cam.truthForSequence(seq);
    const core::Mat3 R_IB = core::rotationFromEuler321(truth.attitude);
    const int before = stats.tags;
    const Detections found =
        detector.detect(frame.data(), s.intrinsics.width, s.intrinsics.height, s.intrinsics.width);
    EXPECT_EQ(checkFrame(s, s.layout, R_IB, found, stats), 0)
        << "yaw " << core::rad2deg(truth.attitude.yaw);
    EXPECT_GE(stats.tags - before, 5) << "yaw " << core::rad2deg(truth.attitude.yaw);
  }
  expectUnbiased(stats, "sharp frames");
}

TEST(SimRender, BlurredNoisyDefaultFramesStillDetected) {
  // The default imaging (8 ms blur, noise, lighting) during the 30 deg/s slew.
  const TestbedScenario s = defaultScenario();
  SimCamera cam(s, {});
  AprilTagDetector detector;
  std::vector<std::uint8_t> frame(static_cast<std::size_t>(s.intrinsics.width) *
                                  s.intrinsics.height);
  int tags = 0;
  double max_err = 0.0;
  for (std::uint64_t seq : {30u, 500u, 520u, 900u, 1500u}) {
    cam.renderFrame(seq, frame.data(), s.intrinsics.width);
    const core::Mat3 R_IB = core::rotationFromEuler321(cam.truthForSequence(seq).attitude);
    for (const auto& f : detector.detect(frame.data(), s.intrinsics.width, s.intrinsics.height,
                                         s.intrinsics.width)) {
      const core::TagPlacement* tag = s.layout.find(f.id);
      ASSERT_NE(tag, nullptr) << f.id;
      std::array<Vec2, 4> truth;
      ASSERT_TRUE(projectTagCorners(s.intrinsics, s.R_IC, s.p_I_camera, R_IB, *tag, truth));
      for (int c = 0; c < 4; ++c) max_err = std::max(max_err, (f.corners[c] - truth[c]).norm());
      ++tags;
    }
  }
  std::printf("default imaging: %d tags in 5 frames, worst corner %.2f px\n", tags, max_err);
  EXPECT_GE(tags, 5 * 4);
  EXPECT_LT(max_err, 1.5);
}

// The simulator's frame time is the middle of the exposure: a long blurred exposure during
// a steady slew is detected where the testbed was at the frame's time, not where it was
// when the shutter opened or closed.
TEST(SimRender, BlurIsCentredOnTheFramesTime) {
  TestbedScenario s = sharpSweep();
  s.imaging.exposure_s = 0.030;
  s.imaging.blur_subsamples = 8;
  SimCamera cam(s, {});
  AprilTagDetector detector;
  std::vector<std::uint8_t> frame(static_cast<std::size_t>(s.intrinsics.width) *
                                  s.intrinsics.height);
  double at_mid = 0.0, at_open = 0.0, at_close = 0.0;
  int corners = 0;
  for (std::uint64_t seq = 32; seq < 32 + 4 * 25; seq += 25) {
    cam.renderFrame(seq, frame.data(), s.intrinsics.width);
    const double t = cam.timeOfSequence(seq);
    for (const auto& f : detector.detect(frame.data(), s.intrinsics.width, s.intrinsics.height,
                                         s.intrinsics.width)) {
      const core::TagPlacement* tag = s.layout.find(f.id);
      ASSERT_NE(tag, nullptr);
      const core::Mat3 R_mid = core::rotationFromEuler321(cam.truthAt(t).attitude);
      if (tagObliquity(s.p_I_camera, R_mid, *tag) > deg2rad(55.0)) continue;
      std::array<Vec2, 4> mid, open, close;
      ASSERT_TRUE(projectTagCorners(s.intrinsics, s.R_IC, s.p_I_camera, R_mid, *tag, mid));
      ASSERT_TRUE(projectTagCorners(s.intrinsics, s.R_IC, s.p_I_camera,
                                    core::rotationFromEuler321(cam.truthAt(t - 0.015).attitude),
                                    *tag, open));
      ASSERT_TRUE(projectTagCorners(s.intrinsics, s.R_IC, s.p_I_camera,
                                    core::rotationFromEuler321(cam.truthAt(t + 0.015).attitude),
                                    *tag, close));
      for (int c = 0; c < 4; ++c) {
        at_mid += (f.corners[c] - mid[c]).norm();
        at_open += (f.corners[c] - open[c]).norm();
        at_close += (f.corners[c] - close[c]).norm();
        ++corners;
      }
    }
  }
  ASSERT_GT(corners, 20);
  std::printf(
      "30 ms blur at 45 deg/s: mean corner distance to the truth at mid-exposure %.3f px, "
      "at the shutter's opening %.3f px, closing %.3f px\n",
      at_mid / corners, at_open / corners, at_close / corners);
  EXPECT_LT(at_mid, 0.5 * at_open);
  EXPECT_LT(at_mid, 0.5 * at_close);
}

// A blurred frame of a still testbed averages its sub-exposures, each sampled on a coarser
// grid (2 x 2 at the hard preset's 8 sub-exposures). The grids must not coincide: with one
// shared grid an edge can fall only at two places per pixel, and the library's corners
// follow that by a tenth of a pixel or more (docs/simulator.md, "Edges"). Against one sharp
// frame of 8 x 8 samples per pixel (itself good to about 1/16 px), the corners of the hard
// preset's small tags agree within a few hundredths of a pixel.
TEST(SimRender, ABlurredStillFrameSamplesEdgesAsFinelyAsASharpOne) {
  TestbedScenario blurred = hardScenario();
  blurred.imaging.noise_sigma_dn = 0.0;
  blurred.imaging.lighting_amplitude = 0.0;
  TestbedScenario sharp = blurred;
  sharp.imaging.exposure_s = 0.0;
  sharp.imaging.blur_subsamples = 1;
  sharp.imaging.supersampling = 8;
  ASSERT_GE(blurred.imaging.blur_subsamples, 4);
  ASSERT_GT(blurred.imaging.exposure_s, 0.0);
  AprilTagDetector detector;
  const int w = blurred.intrinsics.width;
  const int h = blurred.intrinsics.height;
  std::vector<std::uint8_t> a(static_cast<std::size_t>(w) * h), b(a.size());
  std::vector<double> distances;
  for (int k = 0; k < 12; ++k) {
    // Still attitudes that put the tags at many places within their pixels.
    const core::Euler321 attitude{deg2rad(1.3 * k - 7.0), deg2rad(0.7 * k - 4.0),
                                  deg2rad(31.0 * k)};
    blurred.motion = MotionProfile::stationary(attitude);
    sharp.motion = blurred.motion;
    SimCamera cam_blurred(blurred, {});
    SimCamera cam_sharp(sharp, {});
    cam_blurred.renderFrame(0, a.data(), w);
    cam_sharp.renderFrame(0, b.data(), w);
    const core::Mat3 R_IB = core::rotationFromEuler321(attitude);
    const Detections in_sharp = detector.detect(b.data(), w, h, w);
    for (const auto& f : detector.detect(a.data(), w, h, w)) {
      const core::TagPlacement* tag = blurred.layout.find(f.id);
      // Grazing tags' corners move by tenths of a pixel with any change of their pixels.
      if (tag == nullptr || tagObliquity(blurred.p_I_camera, R_IB, *tag) > deg2rad(60.0)) continue;
      for (const auto& g : in_sharp)
        if (g.id == f.id)
          for (int c = 0; c < 4; ++c) distances.push_back((f.corners[c] - g.corners[c]).norm());
    }
  }
  ASSERT_GT(distances.size(), 80u);
  std::sort(distances.begin(), distances.end());
  const double median = distances[distances.size() / 2];
  const double p90 = distances[distances.size() * 9 / 10];
  std::printf(
      "still frames, 8 sub-exposures of 2 x 2 against one of 8 x 8 samples: %zu corners, "
      "median distance %.3f px, 90th percentile %.3f px\n",
      distances.size(), median, p90);
  // One grid shared by the sub-exposures: median 0.095 px, 90th percentile 0.21 px.
  EXPECT_LT(median, 0.06);
  EXPECT_LT(p90, 0.15);
}

// [camera] readout_s in the simulator: row y is exposed readout_s (y/h - 0.5) after the
// frame's time. At 120 deg/s with a 30 ms readout the tags' corners, found by the real
// detector, sit where the testbed was when their own row was exposed, not where it was
// at the frame's time (the truth's time, the middle row's).
TEST(SimRender, RollingShutterShowsEachRowAtItsOwnTime) {
  TestbedScenario s = sharpSweep();
  s.imaging.readout_s = 0.030;
  // A fast slew (120 deg/s), so the tags, which span the middle third of the rows, are
  // seen clearly displaced.
  MotionSpec m = s.motion.spec();
  m.yaw_segments[0] = {0.5, deg2rad(120.0)};
  m.yaw_segments[1] = {100.0, deg2rad(120.0)};
  s.motion = MotionProfile(m);
  SimCamera cam(s, {});
  AprilTagDetector detector;
  std::vector<std::uint8_t> frame(static_cast<std::size_t>(s.intrinsics.width) *
                                  s.intrinsics.height);
  double sum_row_time = 0.0, sum_frame_time = 0.0;
  int corners = 0;
  for (std::uint64_t seq = 32; seq < 32 + 6 * 9; seq += 9) {
    cam.renderFrame(seq, frame.data(), s.intrinsics.width);
    const double t = cam.timeOfSequence(seq);
    const core::Mat3 R_IB = core::rotationFromEuler321(cam.truthAt(t).attitude);
    for (const auto& f : detector.detect(frame.data(), s.intrinsics.width, s.intrinsics.height,
                                         s.intrinsics.width)) {
      const core::TagPlacement* tag = s.layout.find(f.id);
      ASSERT_NE(tag, nullptr);
      if (tagObliquity(s.p_I_camera, R_IB, *tag) > deg2rad(70.0)) continue;
      std::array<Vec2, 4> at_frame;
      ASSERT_TRUE(projectTagCorners(s.intrinsics, s.R_IC, s.p_I_camera, R_IB, *tag, at_frame));
      for (int c = 0; c < 4; ++c) {
        const double t_row =
            t + s.imaging.readout_s * (f.corners[c].y() / s.intrinsics.height - 0.5);
        std::array<Vec2, 4> at_row;
        ASSERT_TRUE(projectTagCorners(s.intrinsics, s.R_IC, s.p_I_camera,
                                      core::rotationFromEuler321(cam.truthAt(t_row).attitude), *tag,
                                      at_row));
        sum_row_time += (f.corners[c] - at_row[c]).norm();
        sum_frame_time += (f.corners[c] - at_frame[c]).norm();
        ++corners;
      }
    }
  }
  ASSERT_GT(corners, 6 * 4 * 4);
  std::printf(
      "rolling shutter 30 ms at 120 deg/s: %d corners, mean distance to the row-time "
      "truth %.3f px, to the frame-time truth %.3f px\n",
      corners, sum_row_time / corners, sum_frame_time / corners);
  EXPECT_LT(sum_row_time / corners, 0.15);
  EXPECT_GT(sum_frame_time / corners, 3.0 * (sum_row_time / corners));
}

TEST(SimRender, CalibrationPlateDetectedInAllSixSlots) {
  const TestbedScenario s = sharpSweep();
  SimCamera cam(s, {});
  const core::TagLayout plate = core::defaultCalibrationPlate();
  AprilTagDetector detector;
  std::vector<std::uint8_t> frame(static_cast<std::size_t>(s.intrinsics.width) *
                                  s.intrinsics.height);
  CornerStats stats;
  for (int slot = 0; slot < kCalibrationSlots; ++slot) {
    cam.showCalibrationPlate(slot, plate);
    cam.renderFrame(0, frame.data(), s.intrinsics.width);
    const Detections found =
        detector.detect(frame.data(), s.intrinsics.width, s.intrinsics.height, s.intrinsics.width);
    std::vector<int> ids;
    for (const auto& f : found) ids.push_back(f.id);
    std::sort(ids.begin(), ids.end());
    EXPECT_EQ(ids, (std::vector<int>{100, 101, 102, 103})) << "slot " << slot;
    // The corners sit where the plate's known pose in slot k puts them:
    // R_IP = Rz(60 k deg), at the origin of I.
    EXPECT_EQ(checkFrame(s, plate, calibrationPlateAttitude(slot), found, stats), 0);
  }
  expectUnbiased(stats, "calibration plate");
  // Back to the testbed: its tags, not the plate's.
  cam.showTestbed();
  cam.renderFrame(0, frame.data(), s.intrinsics.width);
  const Detections found =
      detector.detect(frame.data(), s.intrinsics.width, s.intrinsics.height, s.intrinsics.width);
  EXPECT_GE(found.size(), 5u);
  for (const auto& f : found) EXPECT_LT(f.id, 12);
}

}  // namespace
