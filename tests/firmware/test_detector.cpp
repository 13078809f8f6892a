// The detector wrapper on rendered frames: corners in OpenCV convention where the
// simulator projected them, stride honoured without a copy, input never modified.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "detection/detector.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"

namespace tagtruth::firmware {
namespace {

struct Rendered {
  platform::sim::TestbedScenario s = platform::sim::defaultScenario();
  std::vector<std::uint8_t> px;
  core::Mat3 R_IB;
  Rendered() {
    s.imaging.blur_subsamples = 1;  // a sharp frame: corners are where they are projected
    platform::sim::SimCamera cam(s, {});
    px.resize(static_cast<std::size_t>(s.intrinsics.width * s.intrinsics.height));
    cam.renderFrame(0, px.data(), s.intrinsics.width);
    R_IB = core::rotationFromEuler321(cam.truthForSequence(0).attitude);
  }
};

TEST(Detector, CornersAreInOpenCvConventionWhereTheyWereProjected) {
  const Rendered r;
  DetectorConfig cfg;
  cfg.decimate = 1.0;
  std::string error;
  auto det = TagDetector::create(cfg, error);
  ASSERT_TRUE(det) << error;
  core::DetectionSet set;
  const int n = det->detect(r.px.data(), r.s.intrinsics.width, r.s.intrinsics.height,
                            r.s.intrinsics.width, set);
  ASSERT_GE(n, 4);
  double worst = 0.0;
  int compared = 0;
  core::Vec2 bias = core::Vec2::Zero();
  for (const core::TagDetection& d : set) {
    const core::TagPlacement* t = r.s.layout.find(d.id);
    ASSERT_NE(t, nullptr) << "false id " << d.id;
    std::array<core::Vec2, 4> truth;
    ASSERT_TRUE(platform::sim::projectTagCorners(r.s.intrinsics, r.s.R_IC, r.s.p_I_camera, r.R_IB,
                                                 *t, truth));
    for (int c = 0; c < 4; ++c) {
      const core::Vec2 e =
          d.corners_px[static_cast<std::size_t>(c)] - truth[static_cast<std::size_t>(c)];
      worst = std::max(worst, e.norm());
      bias += e;
    }
    EXPECT_EQ(d.hamming, 0);
    EXPECT_GT(d.decision_margin, 20.0);
    ++compared;
  }
  bias /= 4.0 * compared;
  std::printf(
      "%d tags, worst corner error %.3f px, mean offset (%.3f, %.3f) px vs the projected "
      "corners\n",
      compared, worst, bias.x(), bias.y());
  // Without the 0.5 px shift the mean offset would be (+0.5, +0.5).
  EXPECT_LT(bias.cwiseAbs().maxCoeff(), 0.1);
  EXPECT_LT(worst, 0.5);
}

// A region searched on its 2x upsampled copy gives corners in the frame's OpenCV
// convention too: a wrong mapping back (pixel j of the copy is the crop's (j + 0.5) / 2 -
// 0.5) would offset every corner by 0.25 px. A region too large to upsample is searched as
// it is, and gives the library's own corners.
TEST(Detector, AnUpsampledRegionGivesCornersWhereTheyWereProjected) {
  const Rendered r;
  const int w = r.s.intrinsics.width, h = r.s.intrinsics.height, stride = w + 24;
  std::vector<std::uint8_t> padded(static_cast<std::size_t>(stride * h), 0);
  for (int y = 0; y < h; ++y)
    std::memcpy(&padded[static_cast<std::size_t>(y * stride)],
                &r.px[static_cast<std::size_t>(y * w)], static_cast<std::size_t>(w));
  DetectorConfig cfg;
  cfg.decimate = 1.0;
  std::string error;
  auto det = TagDetector::create(cfg, error);
  ASSERT_TRUE(det) << error;
  int compared = 0;
  double worst = 0.0;
  core::Vec2 bias = core::Vec2::Zero();
  for (const core::TagPlacement& t : r.s.layout) {
    std::array<core::Vec2, 4> truth;
    ASSERT_TRUE(platform::sim::projectTagCorners(r.s.intrinsics, r.s.R_IC, r.s.p_I_camera, r.R_IB,
                                                 t, truth));
    core::Vec2 lo = truth[0], hi = truth[0];
    for (const core::Vec2& c : truth) {
      lo = lo.cwiseMin(c);
      hi = hi.cwiseMax(c);
    }
    if (lo.x() < 16 || lo.y() < 16 || hi.x() > w - 16 || hi.y() > h - 16) continue;
    const PixelRect rect{static_cast<int>(lo.x()) - 12, static_cast<int>(lo.y()) - 12,
                         static_cast<int>(hi.x() - lo.x()) + 25,
                         static_cast<int>(hi.y() - lo.y()) + 25};
    core::DetectionSet found;
    det->detectRegion(padded.data(), w, h, stride, rect, found, true);
    EXPECT_TRUE(det->upsampled());
    const core::TagDetection* d = nullptr;
    for (const core::TagDetection& e : found)
      if (e.id == t.id) d = &e;
    if (d == nullptr) continue;  // seen too obliquely for the library
    for (std::size_t c = 0; c < 4; ++c) {
      const core::Vec2 e = d->corners_px[c] - truth[c];
      worst = std::max(worst, e.norm());
      bias += e;
    }
    ++compared;
  }
  ASSERT_GE(compared, 4);
  bias /= 4.0 * compared;
  std::printf(
      "upsampled regions: %d tags, worst corner error %.3f px, mean offset (%.3f, %.3f) px\n",
      compared, worst, bias.x(), bias.y());
  EXPECT_LT(bias.cwiseAbs().maxCoeff(), 0.1);
  EXPECT_LT(worst, 0.5);

  // Larger than kMaxUpsampleRegionPx: searched as it is, the same corners as without.
  const PixelRect large{0, 0, w, h};
  core::DetectionSet a, b;
  det->detectRegion(padded.data(), w, h, stride, large, a, true);
  EXPECT_FALSE(det->upsampled());
  det->detectRegion(padded.data(), w, h, stride, large, b, false);
  ASSERT_EQ(a.count, b.count);
  ASSERT_GT(a.count, 0u);
  for (std::size_t i = 0; i < a.count; ++i)
    EXPECT_LT((a.items[i].corners_px[0] - b.items[i].corners_px[0]).norm(), 1e-9);
}

TEST(Detector, StrideIsHonouredAndTheFrameIsNotModified) {
  const Rendered r;
  const int w = r.s.intrinsics.width, h = r.s.intrinsics.height, stride = w + 37;
  std::vector<std::uint8_t> padded(static_cast<std::size_t>(stride * h), 0);
  for (int y = 0; y < h; ++y) {
    std::memcpy(&padded[static_cast<std::size_t>(y * stride)],
                &r.px[static_cast<std::size_t>(y * w)], static_cast<std::size_t>(w));
    for (int x = w; x < stride; ++x)
      padded[static_cast<std::size_t>(y * stride + x)] = static_cast<std::uint8_t>(x * 7);
  }
  const std::vector<std::uint8_t> before = padded;
  for (double sigma : {0.0, 0.8}) {
    DetectorConfig cfg;
    cfg.decimate = 1.0;
    cfg.sigma = sigma;  // the library blurs its input in place at decimate 1: we copy then
    std::string error;
    auto det = TagDetector::create(cfg, error);
    ASSERT_TRUE(det) << error;
    core::DetectionSet a, b;
    det->detect(r.px.data(), w, h, w, a);
    hal::Frame f;
    f.pixels = padded.data();
    f.width = w;
    f.height = h;
    f.stride = stride;
    det->detect(f, b);
    ASSERT_EQ(a.count, b.count) << "sigma " << sigma;
    ASSERT_GT(a.count, 0u);
    for (std::size_t i = 0; i < a.count; ++i) {
      EXPECT_EQ(a.items[i].id, b.items[i].id);
      EXPECT_LT((a.items[i].corners_px[0] - b.items[i].corners_px[0]).norm(), 1e-9);
    }
    EXPECT_EQ(padded, before) << "the detector wrote into the camera's buffer (sigma " << sigma
                              << ")";
  }
}

TEST(Detector, SettingsAreCheckedAndFamiliesListed) {
  std::string error;
  DetectorConfig cfg;
  cfg.family = "tag99h9";
  EXPECT_FALSE(TagDetector::create(cfg, error));
  EXPECT_NE(error.find("tag36h11"), std::string::npos) << error;
  EXPECT_GE(supportedTagFamilies().size(), 8u);
  for (const std::string& f : supportedTagFamilies()) {
    DetectorConfig c;
    c.family = f;
    c.max_hamming = 0;  // small decode tables: fast to build
    EXPECT_TRUE(TagDetector::create(c, error)) << f << ": " << error;
  }
  core::DetectionSet set;
  DetectorConfig c;
  auto det = TagDetector::create(c, error);
  ASSERT_TRUE(det);
  std::vector<std::uint8_t> grey(320 * 240, 128);
  EXPECT_EQ(det->detect(grey.data(), 320, 240, 320, set), 0);
  EXPECT_EQ(set.count, 0u);
  EXPECT_EQ(det->detect(nullptr, 320, 240, 320, set), 0);
}

// The library reads and writes outside images smaller than a few tiles, and outside any
// image narrower than its blur kernel: such settings are refused at create(), such
// images give no detections and a message from checkImageSize(), never a crash.
TEST(Detector, SettingsTheLibraryCannotHandleAreRefused) {
  std::string error;
  for (const double sigma : {1000.0, -200.0, 10.5}) {
    DetectorConfig c;
    c.sigma = sigma;
    EXPECT_FALSE(TagDetector::create(c, error)) << "sigma " << sigma;
    EXPECT_NE(error.find("sigma"), std::string::npos) << error;
  }
  for (const double decimate : {400.0, 16.5}) {
    DetectorConfig c;
    c.decimate = decimate;
    EXPECT_FALSE(TagDetector::create(c, error)) << "decimate " << decimate;
  }
  DetectorConfig edge;
  edge.sigma = -kMaxAbsSigma;
  edge.decimate = kMaxDecimate;
  edge.max_hamming = 0;
  EXPECT_TRUE(TagDetector::create(edge, error)) << error;
}

TEST(Detector, ImagesTooSmallForTheLibraryGiveNoDetectionsAndAMessage) {
  std::string error;
  DetectorConfig c;
  c.max_hamming = 0;
  c.decimate = 2.0;
  auto det = TagDetector::create(c, error);
  ASSERT_TRUE(det) << error;
  core::DetectionSet set;
  // Sizes that crashed the library: 16x1 and 640x4 (a 2 px high image at decimate 2).
  std::vector<std::uint8_t> px(640 * 40);
  for (std::size_t i = 0; i < px.size(); ++i) px[i] = static_cast<std::uint8_t>(i * 37u);
  for (const auto& [w, h] : {std::pair{16, 1}, std::pair{640, 4}, std::pair{30, 40}}) {
    EXPECT_FALSE(det->checkImageSize(w, h, error)) << w << "x" << h;
    EXPECT_NE(error.find(std::to_string(w) + "x" + std::to_string(h)), std::string::npos) << error;
    EXPECT_EQ(det->detect(px.data(), w, h, w, set), 0);
  }
  EXPECT_TRUE(det->checkImageSize(32, 32, error)) << error;
  // A blur kernel wider than the image: 4 * 10 px + 1 against a 32 px image.
  DetectorConfig blur = c;
  blur.decimate = 1.0;
  blur.sigma = kMaxAbsSigma;
  auto blurred = TagDetector::create(blur, error);
  ASSERT_TRUE(blurred) << error;
  EXPECT_FALSE(blurred->checkImageSize(32, 32, error));
  EXPECT_NE(error.find("blur"), std::string::npos) << error;
  EXPECT_EQ(blurred->detect(px.data(), 32, 32, 32, set), 0);
  EXPECT_TRUE(blurred->checkImageSize(41, 41, error)) << error;
  EXPECT_EQ(blurred->detect(px.data(), 41, 41, 41, set), 0);
}

}  // namespace
}  // namespace tagtruth::firmware
