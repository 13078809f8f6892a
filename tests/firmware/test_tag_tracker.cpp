// The tracking detector on rendered frames (the real AprilTag library on real pixels):
// tags searched where the (here: true) pose predicts them agree with the library's own
// full-frame decimate-1 detection, corner for corner; only the layout's tags come out;
// the decision-margin threshold drops and counts; and through the whole loop, tracking
// comes back within 3 frames of the tags reappearing after 1 s hidden or after the filter
// re-initialised.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <thread>
#include <vector>

#include "app/system.hpp"
#include "config/config.hpp"
#include "detection/decimation.hpp"
#include "detection/detector.hpp"
#include "detection/tag_tracker.hpp"
#include "loop/pipeline.hpp"
#include "tagtruth/core/geometry/tag_projection.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"

namespace tagtruth::firmware {
namespace {

using platform::sim::SimCamera;
using platform::sim::TestbedScenario;

struct Rendered {
  std::vector<std::uint8_t> pixels;
  hal::Frame frame;
  core::Mat3 R_CB;
  core::Vec3 t_CB;
};

Rendered render(SimCamera& cam, const TestbedScenario& s, std::uint64_t seq) {
  Rendered r;
  const int w = s.intrinsics.width;
  const int h = s.intrinsics.height;
  r.pixels.resize(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  cam.renderFrame(seq, r.pixels.data(), w);
  r.frame.pixels = r.pixels.data();
  r.frame.width = w;
  r.frame.height = h;
  r.frame.stride = w;
  r.frame.sequence = seq;
  r.frame.capture_time_ns = static_cast<std::int64_t>(cam.timeOfSequence(seq) * 1e9);
  const core::Mat3 R_IB = core::rotationFromEuler321(cam.truthForSequence(seq).attitude);
  r.R_CB = s.R_IC.transpose() * R_IB;
  // B rotates about I's origin: the body origin in C is the camera-to-origin vector.
  r.t_CB = -(s.R_IC.transpose() * s.p_I_camera);
  return r;
}

core::BodyPoseResult truePose(const Rendered& r) {
  core::BodyPoseResult pose;
  pose.ok = true;
  pose.R_CB = r.R_CB;
  pose.t_CB = r.t_CB;
  return pose;
}

TrackingPrediction truePrediction(const Rendered& r) {
  TrackingPrediction p;
  p.valid = true;
  p.R_CB = r.R_CB;
  p.sigma_rad = core::deg2rad(0.2);
  return p;
}

const core::TagDetection* findId(const core::DetectionSet& set, int id) {
  for (const core::TagDetection& d : set)
    if (d.id == id) return &d;
  return nullptr;
}

struct Agreement {
  int library_tags = 0;  // layout tags the library finds full-frame at decimate 1
  int tracked_tags = 0;  // of those, found by tracking (regions only, no full search)
  int frames_tracked_only = 0;
  int within_002_px = 0;  // tracked tags whose four corners are within 0.02 px of the library's
  int slightly_off = 0;   // tracked tags 0.02..0.1 px from the library's corners
  int differing = 0;      // tracked tags more than 0.1 px from the library's corners
  int worse_than_library = 0;  // of those, farther from the true corners than the library's
  double max_corner_diff_px = 0.0;
  // Tracked tags more than 0.02 px from the library's corners: their mean distance from the
  // true corners, tracked and library (px, mean over the four corners and the tags).
  int beyond_002_px = 0;
  double beyond_tracked_err_px = 0.0;
  double beyond_library_err_px = 0.0;
  // The library against itself: the same frame shifted by two of its threshold tiles
  // (8 px), full frame at decimate 1 again. Its tags more than 0.02 px from where the
  // unshifted frame put them (after the shift), of library_self_tags.
  int library_self_tags = 0;
  int library_self_beyond_002_px = 0;
  double library_self_max_px = 0.0;
};

// The frame moved right and down by `shift` px inside a larger one (its edge pixels
// repeated), as the library sees the same tags elsewhere in an image.
std::vector<std::uint8_t> shifted(const Rendered& r, int shift, int& width, int& height) {
  const int w = r.frame.width, h = r.frame.height;
  width = w + shift;
  height = h + shift;
  std::vector<std::uint8_t> out(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      out[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
          static_cast<std::size_t>(x)] =
          r.pixels[static_cast<std::size_t>(std::clamp(y - shift, 0, h - 1)) *
                       static_cast<std::size_t>(w) +
                   static_cast<std::size_t>(std::clamp(x - shift, 0, w - 1))];
  return out;
}

Agreement compareWithLibrary(const char* preset, int frames, int step) {
  Config c = defaultConfig();
  c.camera.preset = preset;
  const TestbedScenario s = simScenario(c);
  SimCamera cam(s, {});
  DetectorConfig lib_cfg;
  lib_cfg.decimate = 1.0;
  std::string error;
  std::unique_ptr<TagDetector> library = TagDetector::create(lib_cfg, error);
  EXPECT_TRUE(library) << error;
  DetectorConfig cfg;  // defaults: decimate auto, tracking
  cfg.full_search_period = 1000;
  cfg.upsample_below_px = 0.0;  // regions as the frame has them (upsampling: its own test)
  std::unique_ptr<TagTracker> tracker = TagTracker::create(cfg, s.intrinsics, s.layout, error);
  EXPECT_TRUE(tracker) << error;
  Agreement a;
  core::DetectionSet lib, out;
  for (int k = 0; k < frames; ++k) {
    const auto seq = static_cast<std::uint64_t>(k * step);
    const Rendered r = render(cam, s, seq);
    tracker->detect(r.frame, truePrediction(r), out);
    tracker->notePose(truePose(r));
    if (tracker->lastFrame().full_search) continue;  // the first frame: no t_CB yet
    ++a.frames_tracked_only;
    library->detect(r.frame, lib);
    {
      constexpr int kShift = 8;
      int w = 0, h = 0;
      const std::vector<std::uint8_t> moved = shifted(r, kShift, w, h);
      core::DetectionSet again;
      (void)library->detect(moved.data(), w, h, w, again);
      for (const core::TagDetection& d : lib) {
        const core::TagDetection* e = findId(again, d.id);
        if (s.layout.find(d.id) == nullptr || e == nullptr) continue;
        ++a.library_self_tags;
        double diff = 0.0;
        for (std::size_t i = 0; i < 4; ++i)
          diff = std::max(diff,
                          (e->corners_px[i] - core::Vec2(kShift, kShift) - d.corners_px[i]).norm());
        a.library_self_max_px = std::max(a.library_self_max_px, diff);
        if (diff > 0.02) ++a.library_self_beyond_002_px;
      }
    }
    for (const core::TagDetection& d : lib) {
      if (s.layout.find(d.id) == nullptr) continue;
      ++a.library_tags;
      const core::TagDetection* t = findId(out, d.id);
      if (t == nullptr) continue;
      ++a.tracked_tags;
      double diff = 0.0;
      for (std::size_t i = 0; i < 4; ++i)
        diff = std::max(diff, (t->corners_px[i] - d.corners_px[i]).norm());
      a.max_corner_diff_px = std::max(a.max_corner_diff_px, diff);
      if (diff <= 0.02) {
        ++a.within_002_px;
        continue;
      }
      // Not the same answer: then the tracked corners must be no farther from the truth.
      core::ProjectedTag truth;
      if (!core::projectTag(s.intrinsics, *s.layout.find(d.id), r.R_CB, r.t_CB, truth)) continue;
      double tracked_err = 0.0, library_err = 0.0;
      for (std::size_t i = 0; i < 4; ++i) {
        tracked_err += 0.25 * (t->corners_px[i] - truth.corners_px[i]).norm();
        library_err += 0.25 * (d.corners_px[i] - truth.corners_px[i]).norm();
      }
      ++a.beyond_002_px;
      a.beyond_tracked_err_px += tracked_err;
      a.beyond_library_err_px += library_err;
      std::printf(
          "%s frame %llu tag %d: %.3f px from the library's corners; from the truth: tracked "
          "%.3f px, library %.3f px\n",
          preset, static_cast<unsigned long long>(seq), d.id, diff, tracked_err, library_err);
      if (diff <= 0.1) ++a.slightly_off;
      if (diff > 0.1) {
        ++a.differing;
        if (tracked_err > library_err + 0.05) ++a.worse_than_library;
      }
    }
  }
  return a;
}

// Corners: a region aligned to the library's threshold tiles segments a tag as the full
// frame does; what is left are small differences inside the library's quad fit on the crop
// (docs/detector.md): a few tags differ by up to ~0.06 px, as far from the truth either
// way. A tag seen almost edge on
// can come out differently when its black border touches dark background beyond the
// region (the full frame's segmentation joins them): then the tracked corners must be no
// worse against the true corners. A wrong +0.5 px convention or misaligned tiles
// (0.05-0.15 px on most tags) fail this.
void expectAgreement(const char* preset, const Agreement& a, int min_frames, int min_tags) {
  std::printf(
      "%s: %d of %d library tags tracked in %d frames; corners within 0.02 px: %d, "
      "max difference %.4f px\n",
      preset, a.tracked_tags, a.library_tags, a.frames_tracked_only, a.within_002_px,
      a.max_corner_diff_px);
  EXPECT_GE(a.frames_tracked_only, min_frames);
  EXPECT_GT(a.library_tags, min_tags);
  EXPECT_GE(a.tracked_tags * 100, a.library_tags * 98);
  // 0.02 px is finer than the library reproduces itself: the same pixels 8 px elsewhere
  // move a few tags' corners by up to ~0.07 px (the cause is inside the library; 0 and 11 % of
  // the tags on default and hard). Tracked tags agree with the full frame within 0.02 px at least
  // as often as the full frame agrees with itself, less 3 % of the tags, and those off by 0.02-0.1
  // px are no more frequent than the full frame's disagreement with itself, give or take 1 % of the
  // tags. (Beyond 0.1 px the region's context differs, below.)
  EXPECT_GE(a.within_002_px * a.library_self_tags * 100,
            (a.library_self_tags - a.library_self_beyond_002_px) * a.tracked_tags * 100 -
                3 * a.tracked_tags * a.library_self_tags);
  std::printf(
      "%s: the library against itself shifted 8 px: %d of %d tags beyond 0.02 px, "
      "max %.4f px; tracked against the library: %d of %d off by 0.02-0.1 px, %d "
      "beyond\n",
      preset, a.library_self_beyond_002_px, a.library_self_tags, a.library_self_max_px,
      a.slightly_off, a.tracked_tags, a.differing);
  EXPECT_GT(a.library_self_tags, min_tags);
  EXPECT_LE(a.slightly_off * a.library_self_tags, a.library_self_beyond_002_px * a.tracked_tags +
                                                      a.tracked_tags * a.library_self_tags / 100);
  EXPECT_LE(a.differing * 100, a.tracked_tags * 2);
  EXPECT_EQ(a.worse_than_library, 0);
  // Where the two differ at all, tracking is no farther from the truth on average.
  if (a.beyond_002_px > 0) {
    const double n = a.beyond_002_px;
    std::printf(
        "%s: %d tags beyond 0.02 px; mean distance from the true corners: tracked %.3f "
        "px, library full frame %.3f px\n",
        preset, a.beyond_002_px, a.beyond_tracked_err_px / n, a.beyond_library_err_px / n);
    EXPECT_LE(a.beyond_tracked_err_px, a.beyond_library_err_px + 0.01 * n);
  }
}

TEST(TagTracker, TracksEveryTagTheLibraryFindsFullFrameWithTheSameCorners1280x720) {
  const Agreement a = compareWithLibrary("default", 16, 97);
  expectAgreement("default", a, 14, 14 * 5);
}

TEST(TagTracker, TracksEveryTagTheLibraryFindsFullFrameWithTheSameCorners640x480SmallTags) {
  const Agreement a = compareWithLibrary("hard", 24, 61);
  expectAgreement("hard", a, 16, 20);
}

// Small tags (the hard preset's 15-20 px, 640x480, blur and noise): regions searched on an
// upsampled copy (the default upsample_below_px) find at least the tags the regions as they
// are find, and put their corners closer to the truth (docs/detector.md "Small tags").
TEST(TagTracker, UpsampledRegionsFindSmallTagsWithCornersCloserToTheTruth) {
  Config c = defaultConfig();
  c.camera.preset = "hard";
  const TestbedScenario s = simScenario(c);
  SimCamera cam(s, {});
  std::string error;
  DetectorConfig as_is;
  as_is.full_search_period = 1000;
  as_is.upsample_below_px = 0.0;
  DetectorConfig upsampled = as_is;
  upsampled.upsample_below_px = DetectorConfig{}.upsample_below_px;
  ASSERT_GT(upsampled.upsample_below_px, 20.0);
  std::unique_ptr<TagTracker> plain = TagTracker::create(as_is, s.intrinsics, s.layout, error);
  std::unique_ptr<TagTracker> up = TagTracker::create(upsampled, s.intrinsics, s.layout, error);
  ASSERT_TRUE(plain && up) << error;
  struct Tally {
    int tags = 0;
    double err_px = 0.0;  // mean over the four corners, summed over the tags
  };
  Tally t_plain, t_up, both_plain, both_up;
  int upsampled_regions = 0;
  core::DetectionSet a, b;
  for (int k = 0; k < 48; ++k) {
    const Rendered r = render(cam, s, static_cast<std::uint64_t>(k * 13));
    plain->detect(r.frame, truePrediction(r), a);
    up->detect(r.frame, truePrediction(r), b);
    plain->notePose(truePose(r));
    up->notePose(truePose(r));
    if (plain->lastFrame().full_search || up->lastFrame().full_search) continue;
    upsampled_regions += up->lastFrame().upsampled;
    const auto error_px = [&](const core::TagDetection& d, double& out) {
      core::ProjectedTag truth;
      if (!core::projectTag(s.intrinsics, *s.layout.find(d.id), r.R_CB, r.t_CB, truth))
        return false;
      out = 0.0;
      for (std::size_t i = 0; i < 4; ++i)
        out += 0.25 * (d.corners_px[i] - truth.corners_px[i]).norm();
      return true;
    };
    for (const core::TagDetection& d : a) {
      double e = 0.0;
      if (!error_px(d, e)) continue;
      ++t_plain.tags;
      t_plain.err_px += e;
      const core::TagDetection* o = findId(b, d.id);
      double eo = 0.0;
      if (o == nullptr || !error_px(*o, eo)) continue;
      ++both_plain.tags;
      both_plain.err_px += e;
      ++both_up.tags;
      both_up.err_px += eo;
    }
    for (const core::TagDetection& d : b) {
      double e = 0.0;
      if (!error_px(d, e)) continue;
      ++t_up.tags;
      t_up.err_px += e;
    }
  }
  std::printf(
      "hard: regions as they are %d tags (mean corner error %.3f px), upsampled %d tags "
      "(%.3f px; %d regions upsampled); on the %d tags both found: %.3f against %.3f px\n",
      t_plain.tags, t_plain.err_px / std::max(1, t_plain.tags), t_up.tags,
      t_up.err_px / std::max(1, t_up.tags), upsampled_regions, both_up.tags,
      both_up.err_px / std::max(1, both_up.tags), both_plain.err_px / std::max(1, both_plain.tags));
  ASSERT_GT(both_plain.tags, 40);
  EXPECT_GT(upsampled_regions, 40);
  EXPECT_GE(t_up.tags, t_plain.tags);
  EXPECT_LT(both_up.err_px, 0.9 * both_plain.err_px);
}

TEST(TagTracker, KeepsOnlyTheLayoutsTagsAndCountsTheOthers) {
  Config c = defaultConfig();
  const TestbedScenario s = simScenario(c);
  SimCamera cam(s, {});
  core::TagLayout sides;  // the side tags only: the four top tags become strangers
  for (const core::TagPlacement& t : s.layout)
    if (t.id >= 4) {
      ASSERT_TRUE(sides.add(t));
    }
  std::string error;
  std::unique_ptr<TagTracker> tracker =
      TagTracker::create(DetectorConfig{}, s.intrinsics, sides, error);
  ASSERT_TRUE(tracker) << error;
  core::DetectionSet out;
  int kept = 0;
  for (int k = 0; k < 3; ++k) {
    const Rendered r = render(cam, s, static_cast<std::uint64_t>(40 * k));
    tracker->detect(r.frame, truePrediction(r), out);
    tracker->notePose(truePose(r));
    for (const core::TagDetection& d : out) {
      EXPECT_GE(d.id, 4) << "a tag outside the layout came out";
      ++kept;
    }
  }
  EXPECT_GT(kept, 3);
  EXPECT_GT(tracker->stats().unknown_ids, 0u) << "the top tags are in view and must be counted";
}

// With two threads the periodic and missing-tag full-frame searches run in the background:
// a tag whose prediction is wrong (here: the layout puts it 0.15 m off) is found by them
// and searched in a region seeded from their find a few frames later, while the loop
// never ran a full-frame search itself.
TEST(TagTracker, BackgroundSearchPicksUpATagThePredictionMisses) {
  Config c = defaultConfig();
  const TestbedScenario s = simScenario(c);
  SimCamera cam(s, {});
  core::TagLayout wrong;
  int misplaced = -1;
  for (core::TagPlacement t : s.layout) {
    if (t.id == 4 || t.id == 6 || t.id == 8 || t.id == 10) {  // one of the side tags in view
      if (misplaced < 0) {
        const Rendered r = render(cam, s, 300);
        core::ProjectedTag p;
        if (core::projectTag(s.intrinsics, t, r.R_CB, r.t_CB, p) && p.facing_cos > 0.5 &&
            p.min_px.x() > 0 && p.max_px.x() < s.intrinsics.width - 1) {
          misplaced = t.id;
          t.p_B.z() += 0.15;
        }
      }
    }
    ASSERT_TRUE(wrong.add(t));
  }
  ASSERT_GE(misplaced, 0) << "no side tag in view at frame 300";
  DetectorConfig cfg;
  cfg.threads = 2;
  cfg.full_search_period = 5;
  std::string error;
  std::unique_ptr<TagTracker> tracker = TagTracker::create(cfg, s.intrinsics, wrong, error);
  ASSERT_TRUE(tracker) << error;
  core::DetectionSet out;
  int found_in_background_seed = 0;
  int sync_searches_after_start = 0;
  for (int k = 0; k < 15; ++k) {
    const Rendered r = render(cam, s, static_cast<std::uint64_t>(300 + k));
    tracker->detect(r.frame, truePrediction(r), out);
    tracker->notePose(truePose(r));
    if (k == 0) continue;  // no t_CB yet: a full-frame search in the frame
    if (tracker->lastFrame().full_search) ++sync_searches_after_start;
    if (findId(out, misplaced) != nullptr && tracker->lastFrame().from_full_search > 0)
      ++found_in_background_seed;
    // Let the background search finish, as a camera frame period would.
    std::this_thread::sleep_for(std::chrono::milliseconds(60));
  }
  std::printf("misplaced tag %d found from background searches in %d of 14 frames\n", misplaced,
              found_in_background_seed);
  EXPECT_GE(found_in_background_seed, 2);  // each background search gives it once
  EXPECT_EQ(sync_searches_after_start, 0);
  EXPECT_GE(tracker->stats().full_searches, 3u);
}

TEST(TagTracker, DropsAndCountsDetectionsUnderTheDecisionMarginThreshold) {
  Config c = defaultConfig();
  const TestbedScenario s = simScenario(c);
  SimCamera cam(s, {});
  std::string error;
  DetectorConfig strict;
  strict.min_decision_margin = 1e6;
  std::unique_ptr<TagTracker> tracker = TagTracker::create(strict, s.intrinsics, s.layout, error);
  ASSERT_TRUE(tracker) << error;
  DetectorConfig plain;
  std::unique_ptr<TagTracker> reference = TagTracker::create(plain, s.intrinsics, s.layout, error);
  ASSERT_TRUE(reference) << error;
  core::DetectionSet out;
  const Rendered r = render(cam, s, 10);
  reference->detect(r.frame, truePrediction(r), out);
  const std::size_t found = out.count;
  tracker->detect(r.frame, truePrediction(r), out);
  EXPECT_GT(found, 4u);
  EXPECT_EQ(out.count, 0u);
  EXPECT_GE(tracker->stats().low_margin, found);
}

TEST(TagSize, AutoDecimationKeepsTheSmallestTagLargeEnoughAndWarnsWhenNothingCan) {
  Config c = defaultConfig();
  const TestbedScenario s = simScenario(c);
  const core::Vec3 t_CB = -(s.R_IC.transpose() * s.p_I_camera);
  const core::Mat3 R_CB = s.R_IC.transpose();
  const TagSizeAdvice near = adviseTagSize(s.intrinsics, s.layout, R_CB, t_CB);
  ASSERT_TRUE(near.known);
  EXPECT_GE(near.smallest_px / near.decimate, kMinDecimatedTagPx);
  EXPECT_GT(near.decimate, 1.0);  // 0.10 m tags at about 2 m, fx 930: ~45 px
  EXPECT_FALSE(near.too_small);
  // Four times as far: about 11 px, under what the library detects reliably.
  const TagSizeAdvice far = adviseTagSize(s.intrinsics, s.layout, R_CB, 4.0 * t_CB);
  EXPECT_DOUBLE_EQ(far.decimate, 1.0);
  EXPECT_TRUE(far.too_small);
  char text[512];
  describeTagSize(far, text, sizeof(text));
  EXPECT_NE(std::strstr(text, "closer"), nullptr) << text;
  EXPECT_NE(std::strstr(text, "larger tags"), nullptr) << text;
  EXPECT_NE(std::strstr(text, "resolution"), nullptr) << text;
  describeTagSize(near, text, sizeof(text));
  EXPECT_EQ(std::strstr(text, "WARNING"), nullptr) << text;
}

// Renders the scenario, but frames in [hide_from, hide_to) show a blank grey image: the
// tags hidden (a person in front of the camera, a cover).
class HidingCamera final : public hal::Camera {
 public:
  HidingCamera(const TestbedScenario& s, std::uint64_t hide_from, std::uint64_t hide_to)
      : sim_(s, {}),
        hide_from_(hide_from),
        hide_to_(hide_to),
        pixels_(static_cast<std::size_t>(s.intrinsics.width * s.intrinsics.height)) {}
  hal::Status start() override { return hal::Status::kOk; }
  void stop() override {}
  hal::Status acquire(hal::Frame& f, int) override {
    const TestbedScenario& s = sim_.scenario();
    if (seq_ >= hide_from_ && seq_ < hide_to_) {
      std::fill(pixels_.begin(), pixels_.end(), std::uint8_t{128});
    } else {
      sim_.renderFrame(seq_, pixels_.data(), s.intrinsics.width);
    }
    f.pixels = pixels_.data();
    f.width = s.intrinsics.width;
    f.height = s.intrinsics.height;
    f.stride = s.intrinsics.width;
    f.capture_time_ns = static_cast<std::int64_t>(sim_.timeOfSequence(seq_) * 1e9);
    f.sequence = seq_++;
    return hal::Status::kOk;
  }
  void release(const hal::Frame&) override {}
  hal::CameraStats stats() const override { return {}; }

 private:
  SimCamera sim_;
  std::uint64_t hide_from_, hide_to_;
  std::vector<std::uint8_t> pixels_;
  std::uint64_t seq_ = 0;
};

struct Recovery {
  int frames_to_tracked = -1;  // after the tags reappear; -1: never within 10
  std::uint32_t reinitialisations = 0;
  bool lost_while_hidden = false;
};

Recovery hideAndReappear(std::uint64_t hide_from, std::uint64_t hide_to) {
  Config c = defaultConfig();
  const TestbedScenario s = simScenario(c);
  PipelineParts parts;
  parts.camera = std::make_unique<HidingCamera>(s, hide_from, hide_to);
  parts.intrinsics = s.intrinsics;
  parts.layout = s.layout;
  parts.R_IC = s.R_IC;
  parts.detector = c.detector;
  parts.filter = c.filter;
  parts.measurement_noise = c.measurement_noise;
  platform::SystemClock clock;
  std::string error;
  std::unique_ptr<Pipeline> p = Pipeline::create(std::move(parts), clock, error);
  EXPECT_TRUE(p) << error;
  Recovery r;
  if (!p || !p->start(error)) return r;
  for (std::uint64_t k = 0; k < hide_to + 10; ++k) {
    EXPECT_EQ(p->step(0), StepResult::kFrame);
    const TrackingState state = p->tracker().state();
    if (k + 1 == hide_from) {
      EXPECT_EQ(state, TrackingState::kTracked) << "frame " << k;
    }
    if (k >= hide_from && k < hide_to && state == TrackingState::kLost) r.lost_while_hidden = true;
    if (k >= hide_to && r.frames_to_tracked < 0 && state == TrackingState::kTracked)
      r.frames_to_tracked = static_cast<int>(k - hide_to) + 1;
  }
  r.reinitialisations = p->ekf().reinitialisationCount();
  return r;
}

TEST(TagTracker, TrackingIsBackWithinThreeFramesAfterTheTagsWereHiddenForOneSecond) {
  const Recovery r = hideAndReappear(90, 120);  // 30 frames at 30 fps
  std::printf("hidden 1 s: tracked again %d frame(s) after reappearing, %u re-initialisations\n",
              r.frames_to_tracked, r.reinitialisations);
  EXPECT_TRUE(r.lost_while_hidden);
  EXPECT_GE(r.frames_to_tracked, 1);
  EXPECT_LE(r.frames_to_tracked, 3);
}

TEST(TagTracker, TrackingIsBackWithinThreeFramesAfterTheFilterReinitialised) {
  const Recovery r = hideAndReappear(90, 180);  // 3 s: beyond reinit_gap_s (2 s)
  std::printf("hidden 3 s: tracked again %d frame(s) after reappearing, %u re-initialisations\n",
              r.frames_to_tracked, r.reinitialisations);
  EXPECT_GE(r.reinitialisations, 1u) << "the filter must have re-initialised for this test";
  EXPECT_GE(r.frames_to_tracked, 1);
  EXPECT_LE(r.frames_to_tracked, 3);
}

}  // namespace
}  // namespace tagtruth::firmware
