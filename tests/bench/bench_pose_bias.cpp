// Whether the detected corners' errors bias the pose, per simulator preset: each frame's
// joint pose (image only, no pivot, no filter) fitted three times, to
// - the tracked corners the detector finds;
// - the simulator's true corners plus white Gaussian noise of the same RMS as the detected
//   corners' true error (their own figure, measured here);
// - the true corners (which must give zero: a check of the harness).
// If the first is off by more than the second, consistently, the corners' errors are not
// white: they share a pattern that the pose turns into attitude. Also printed:
// - each tag's mean corner error over a window of frames, where the sensor noise averages
//   out and what is left is the corners' bias at that view;
// - the corners' effective time: the mean detected-minus-true corner offset along each
//   moving corner's image velocity, over its speed, in ms after mid-exposure (0 when the
//   blur is centred on the frame's time and the detector finds a blurred edge in its
//   middle).
// This is how docs/simulator.md "Edges" and docs/filter.md "How well it does" were
// measured. A figure harness, not a test: it asserts nothing.
//
//   bench_pose_bias [--window=FIRST:LAST] [FRAMES [PRESET...]]
//                   defaults: window 6:24 (frames), 90 frames, hard
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "app/system.hpp"
#include "config/config.hpp"
#include "detection/tag_tracker.hpp"
#include "tagtruth/core/geometry/tag_projection.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"
#include "tracked_truth_frame.hpp"

namespace {

using namespace tagtruth;
using core::Vec2;
using core::Vec3;

// One way of fitting the pose: its attitude error per axis (deg) and its translation error
// in C (mm).
struct Pass {
  Vec3 sum = Vec3::Zero();
  Vec3 sum_sq = Vec3::Zero();
  Vec3 t_sum = Vec3::Zero();
  Vec3 t_sum_sq = Vec3::Zero();
  int frames = 0;
  void add(const Vec3& e, const Vec3& t) {
    sum += e;
    sum_sq += e.cwiseProduct(e);
    t_sum += t;
    t_sum_sq += t.cwiseProduct(t);
    ++frames;
  }
};

// The attitude error (roll, pitch, yaw of R_IB, deg) and the translation error (t_CB in C,
// mm) of the pose fitted to `set`.
bool poseError(const platform::sim::TestbedScenario& s, const core::DetectionSet& set,
               const core::Mat3& R_CB, const Vec3& t_CB, const core::Euler321& truth, Vec3& error,
               Vec3& t_error) {
  core::BodyPoseSolver solver;
  core::BodyPoseResult pose;
  if (!solver.solve(s.intrinsics, s.layout, set, &R_CB, pose) || pose.corners_used < 8)
    return false;
  const core::Euler321 e = core::euler321FromRotation(s.R_IC * pose.R_CB);
  error = Vec3(e.roll - truth.roll, e.pitch - truth.pitch,
               std::remainder(e.yaw - truth.yaw, 2.0 * core::kPi)) /
          core::kRadPerDeg;
  t_error = (pose.t_CB - t_CB) * 1e3;
  return true;
}

void printPass(const char* name, const Pass& p) {
  if (p.frames == 0) return;
  const Vec3 mean = p.sum / p.frames;
  const Vec3 rms = (p.sum_sq / p.frames).cwiseSqrt();
  const Vec3 t_mean = p.t_sum / p.frames;
  const Vec3 t_rms = (p.t_sum_sq / p.frames).cwiseSqrt();
  std::printf("  %-32s %4d frames: mean error %+.3f %+.3f %+.3f deg, RMS %.3f %.3f %.3f deg\n",
              name, p.frames, mean.x(), mean.y(), mean.z(), rms.x(), rms.y(), rms.z());
  std::printf("  %-32s translation in C: mean error %+.2f %+.2f %+.2f mm, RMS %.2f %.2f %.2f mm\n",
              "", t_mean.x(), t_mean.y(), t_mean.z(), t_rms.x(), t_rms.y(), t_rms.z());
}

bool runPreset(const std::string& preset, int frames, int first, int last) {
  firmware::Config config = firmware::defaultConfig();
  config.camera.preset = preset;
  const platform::sim::TestbedScenario s = firmware::simScenario(config);
  platform::sim::SimCamera cam(s, {});
  std::string error;
  std::unique_ptr<firmware::TagTracker> tracker =
      firmware::TagTracker::create(firmware::DetectorConfig{}, s.intrinsics, s.layout, error);
  if (!tracker) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return false;
  }
  std::vector<std::uint8_t> pixels(static_cast<std::size_t>(s.intrinsics.width) *
                                   static_cast<std::size_t>(s.intrinsics.height));
  // Pass 1: the detected corners, their true error and the poses fitted to them; pass 2
  // needs the error's RMS, so the detections are kept.
  struct Frame {
    core::DetectionSet detected, truth;
    core::Mat3 R_CB;
    core::Vec3 t_CB;
    core::Euler321 attitude;
  };
  std::vector<Frame> kept;
  std::vector<std::array<Vec2, 4>> tag_sum(core::kMaxDetections);
  std::vector<int> tag_frames(core::kMaxDetections, 0);
  std::vector<int> tag_ids(core::kMaxDetections, -1);
  double corner_sq = 0.0, along = 0.0, speed_sq = 0.0;
  long coordinates = 0, moving = 0;
  core::DetectionSet out;
  for (int k = 0; k < frames; ++k) {
    const auto seq = static_cast<std::uint64_t>(k);
    const bench::TrackedTruthFrame tf = bench::trackFromTruth(cam, s, *tracker, seq, pixels, out);
    const core::Mat3& R_CB = tf.R_CB;
    const core::Vec3& t_CB = tf.t_CB;
    const core::Euler321& attitude = tf.attitude;
    const double t = cam.timeOfSequence(seq);
    const auto R_CB_at = [&](double dt) {
      return core::Mat3(s.R_IC.transpose() *
                        core::rotationFromEuler321(cam.truthAt(t + dt).attitude));
    };
    Frame f;
    f.R_CB = R_CB;
    f.t_CB = t_CB;
    f.attitude = attitude;
    for (const core::TagDetection& d : out) {
      const core::TagPlacement* tag = s.layout.find(d.id);
      core::ProjectedTag truth, before, after;
      if (tag == nullptr || !core::projectTag(s.intrinsics, *tag, R_CB, t_CB, truth) ||
          !core::projectTag(s.intrinsics, *tag, R_CB_at(-0.001), t_CB, before) ||
          !core::projectTag(s.intrinsics, *tag, R_CB_at(0.001), t_CB, after))
        continue;
      core::TagDetection exact = d;
      std::size_t slot = 0;
      while (slot + 1 < tag_ids.size() && tag_ids[slot] != d.id && tag_ids[slot] >= 0) ++slot;
      tag_ids[slot] = d.id;
      const bool in_window = k >= first && k <= last;
      if (in_window) ++tag_frames[slot];
      for (std::size_t c = 0; c < 4; ++c) {
        const Vec2 e = d.corners_px[c] - truth.corners_px[c];
        exact.corners_px[c] = truth.corners_px[c];
        corner_sq += e.squaredNorm();
        coordinates += 2;
        if (in_window) tag_sum[slot][c] += e;
        const Vec2 v = (after.corners_px[c] - before.corners_px[c]) / 0.002;  // px/s
        if (v.norm() > 20.0) {
          along += e.dot(v);
          speed_sq += v.squaredNorm();
          ++moving;
        }
      }
      (void)f.detected.push(d);
      (void)f.truth.push(exact);
    }
    if (f.detected.count >= 2) kept.push_back(f);
  }
  const double sigma_px =
      coordinates > 0 ? std::sqrt(corner_sq / static_cast<double>(coordinates)) : 0.0;
  Pass detected, noisy, exact;
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, sigma_px);
  for (const Frame& f : kept) {
    core::DetectionSet with_noise = f.truth;
    for (std::size_t i = 0; i < with_noise.count; ++i)
      for (Vec2& c : with_noise.items[i].corners_px) c += Vec2(noise(rng), noise(rng));
    Vec3 e, t;
    if (poseError(s, f.detected, f.R_CB, f.t_CB, f.attitude, e, t)) detected.add(e, t);
    if (poseError(s, with_noise, f.R_CB, f.t_CB, f.attitude, e, t)) noisy.add(e, t);
    if (poseError(s, f.truth, f.R_CB, f.t_CB, f.attitude, e, t)) exact.add(e, t);
  }
  std::printf(
      "preset %s: %d frames of two tags or more in %d; the detected corners' true error "
      "%.3f px RMS per coordinate\n",
      preset.c_str(), static_cast<int>(kept.size()), frames, sigma_px);
  printPass("detected corners", detected);
  printPass("true corners + white noise", noisy);
  printPass("true corners", exact);
  std::printf("  each tag's mean corner error over frames %d-%d (px, corners 0-3 x y):\n", first,
              last);
  for (std::size_t i = 0; i < tag_ids.size() && tag_ids[i] >= 0; ++i) {
    if (tag_frames[i] == 0) continue;
    std::printf("    tag %2d (%3d frames)", tag_ids[i], tag_frames[i]);
    for (const Vec2& c : tag_sum[i])
      std::printf("  %+.3f %+.3f", c.x() / tag_frames[i], c.y() / tag_frames[i]);
    std::printf("\n");
  }
  if (moving > 0)
    std::printf(
        "  the corners' effective time: %+.3f ms after mid-exposure (%ld corners moving "
        "over 20 px/s)\n",
        1e3 * along / speed_sq, moving);
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  int first = 6, last = 24;
  std::vector<std::string> rest;
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--window=", 9) == 0) {
      if (std::sscanf(argv[i] + 9, "%d:%d", &first, &last) != 2 || first > last) {
        std::fprintf(stderr, "--window=FIRST:LAST, frames\n");
        return 2;
      }
    } else {
      rest.emplace_back(argv[i]);
    }
  }
  const int frames = rest.empty() ? 90 : std::max(1, std::atoi(rest[0].c_str()));
  std::vector<std::string> presets(rest.size() > 1 ? rest.begin() + 1 : rest.end(), rest.end());
  if (presets.empty()) presets = {"hard"};
  for (const std::string& p : presets)
    if (!runPreset(p, frames, first, last)) return 1;
  return 0;
}
