// What the tracked corners' errors are made of, per simulator preset, against the
// simulator's true corners. It asks whether the corner noise is white, as the pose fit's R
// assumes (docs/filter.md "Error budget").
//
// Per tag, the error of its four corners (8 numbers) is split by least squares into:
// - a shift of the whole tag (2 modes; white noise puts 25 % of its variance there);
// - a scale about the tag's centre (1 mode; 12.5 % for white noise): the tag looks larger
//   or smaller, as a blurred border makes it;
// - four line offsets, each edge moved along its normal (4 modes; they hold the shift and
//   the scale, so 25 % beyond the shift for white noise).
// The white-noise shares are measured too, with Gaussian errors on the same tags.
// A scale error moves the pose in depth, hardly in rotation. So where the scale mode holds
// more than white noise's share, a white-noise R overstates the attitude's error.
//
// Beside the split, the bench prints:
// - the true corner sigma against the pose fit's residual sigma (2n - 6 dof);
// - the rotation NEES of each frame's own pose against its own R (the residual sigma
//   times poseRotationCovariance, pivot off): 3 for an honest R.
// - the true corner error by CornerNoiseModel class (the sharpest image angle's sine, the
//   mean edge length): how far from white, tag to tag, the noise is;
// - the attitude error and NEES of the fit that weighs every corner alike against the
//   fit that weighs each tag by its class's learnt noise ([filter] corner_noise).
// A figure harness, not a test: it asserts nothing.
//
//   bench_corner_errors [--edge-bias] [--upsample-below=PX] [FRAMES [PRESET...]]
//                                   defaults: 120 frames, default fast hard
#include <Eigen/QR>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "app/system.hpp"
#include "config/config.hpp"
#include "detection/tag_tracker.hpp"
#include "tagtruth/core/geometry/tag_projection.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/core/vision/corner_noise.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"
#include "tracked_truth_frame.hpp"

namespace {

using namespace tagtruth;
using Vec8 = Eigen::Matrix<double, 8, 1>;

struct Split {
  double total = 0.0, shift = 0.0, scale = 0.0, lines = 0.0;  // squared error by mode
};

struct Figures {
  int tags = 0, frames = 0;
  double corner_sq = 0.0, coordinates = 0.0;  // true corner error
  double residual_rss = 0.0, residual_dof = 0.0;
  double rotation_nees = 0.0;
  double uniform_sq = 0.0;  // squared rotation error of the fit weighing corners alike
  // Weighed by class: its rotation error and NEES against the model's reference.
  double weighted_sq = 0.0, weighted_nees = 0.0;
  int weighted_frames = 0;
  std::array<double, core::CornerNoiseModel::kClasses> class_sq{};  // true corner error
  std::array<int, core::CornerNoiseModel::kClasses> class_tags{};
  double grow_sum = 0.0;  // the true error's outward edge offset (grow mode), px
  int grow_tags = 0;
  double learnt_bias = 0.0;
  bool edge_bias = false;  // --edge-bias: the weighted fit learns and corrects it
  Split measured, white;   // the true corner errors; Gaussian ones on the same tags
  std::mt19937 rng{5};
};

// The part of e that the columns of M explain (least squares, rank-revealing), squared.
template <int N>
double explained(const Eigen::Matrix<double, 8, N>& M, const Vec8& e) {
  const Eigen::Matrix<double, N, 1> x = M.colPivHouseholderQr().solve(e);
  return (M * x).squaredNorm();
}

// The modes of one tag's corner error e (8 numbers) at its true corners.
void splitInto(const core::ProjectedTag& truth, const Vec8& e, Split& out) {
  core::Vec2 centre = core::Vec2::Zero();
  for (std::size_t i = 0; i < 4; ++i) centre += 0.25 * truth.corners_px[i];
  Eigen::Matrix<double, 8, 2> shift = Eigen::Matrix<double, 8, 2>::Zero();
  Eigen::Matrix<double, 8, 3> scaled;
  Eigen::Matrix<double, 8, 4> lined = Eigen::Matrix<double, 8, 4>::Zero();
  for (int i = 0; i < 4; ++i) {
    shift(2 * i, 0) = 1.0;
    shift(2 * i + 1, 1) = 1.0;
    scaled.block<2, 1>(2 * i, 2) = truth.corners_px[static_cast<std::size_t>(i)] - centre;
  }
  scaled.leftCols<2>() = shift;
  // Edge l runs from corner l to corner l + 1. Moved by 1 px along its normal, it moves
  // its two corners along the neighbouring edges (each corner is where two edges meet).
  core::Vec2 dir[4];
  for (int l = 0; l < 4; ++l)
    dir[l] = (truth.corners_px[static_cast<std::size_t>((l + 1) % 4)] -
              truth.corners_px[static_cast<std::size_t>(l)])
                 .normalized();
  for (int l = 0; l < 4; ++l) {
    const int m = (l + 1) % 4;
    const core::Vec2 normal(-dir[l].y(), dir[l].x());
    const core::Vec2& before = dir[(l + 3) % 4];  // the edge that ends at corner l
    const core::Vec2& after = dir[m];             // the edge that starts at corner m
    lined.block<2, 1>(2 * l, l) = before / normal.dot(before);
    lined.block<2, 1>(2 * m, l) = after / normal.dot(after);
  }
  const double by_shift = explained(shift, e);
  out.total += e.squaredNorm();
  out.shift += by_shift;
  out.scale += explained(scaled, e) - by_shift;
  out.lines += explained(lined, e) - by_shift;
}

void splitTag(const core::TagDetection& d, const core::ProjectedTag& truth, Figures& f) {
  Vec8 e, white;
  std::normal_distribution<double> unit(0.0, 1.0);
  for (std::size_t i = 0; i < 4; ++i) {
    e.segment<2>(2 * static_cast<Eigen::Index>(i)) = d.corners_px[i] - truth.corners_px[i];
    white.segment<2>(2 * static_cast<Eigen::Index>(i)) = core::Vec2(unit(f.rng), unit(f.rng));
  }
  splitInto(truth, e, f.measured);
  splitInto(truth, white, f.white);
  f.corner_sq += e.squaredNorm();
  const auto c = static_cast<std::size_t>(core::CornerNoiseModel::classOf(d.corners_px));
  f.class_sq[c] += e.squaredNorm();
  ++f.class_tags[c];
  std::array<core::Vec2, 4> grow;
  if (core::tagGrowMode(truth.corners_px, grow)) {
    double ge = 0.0, gg = 0.0;
    for (std::size_t i = 0; i < 4; ++i) {
      ge += grow[i].dot(e.segment<2>(2 * static_cast<Eigen::Index>(i)));
      gg += grow[i].squaredNorm();
    }
    f.grow_sum += ge / gg;
    ++f.grow_tags;
  }
  f.coordinates += 8.0;
  ++f.tags;
}

double g_upsample_below_px = -1.0;  // --upsample-below; < 0: the default

bool runPreset(const std::string& preset, int frames, Figures& f) {
  firmware::Config config = firmware::defaultConfig();
  config.camera.preset = preset;
  const platform::sim::TestbedScenario s = firmware::simScenario(config);
  platform::sim::SimCamera cam(s, {});
  firmware::DetectorConfig detector;  // defaults: tracking, decimate auto
  detector.full_search_period = 1000;
  if (g_upsample_below_px >= 0.0) detector.upsample_below_px = g_upsample_below_px;
  std::string error;
  std::unique_ptr<firmware::TagTracker> tracker =
      firmware::TagTracker::create(detector, s.intrinsics, s.layout, error);
  if (!tracker) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return false;
  }
  core::BodyPoseSolver solver;
  core::BodyPoseSolver weighted_solver;
  core::CornerNoiseOptions noise;
  noise.edge_bias = f.edge_bias;
  core::CornerNoiseModel model(noise);
  weighted_solver.setNoiseModel(&model);
  core::DetectionSet out;
  std::vector<std::uint8_t> pixels(static_cast<std::size_t>(s.intrinsics.width) *
                                   static_cast<std::size_t>(s.intrinsics.height));
  for (int k = 0; k < frames; ++k) {
    const auto seq = static_cast<std::uint64_t>(k * 13);
    const bench::TrackedTruthFrame tf = bench::trackFromTruth(cam, s, *tracker, seq, pixels, out);
    const core::Mat3& R_CB = tf.R_CB;
    const core::Vec3& t_CB = tf.t_CB;
    if (tracker->lastFrame().full_search) continue;  // the first frame: no t_CB yet
    for (const core::TagDetection& d : out) {
      const core::TagPlacement* placement = s.layout.find(d.id);
      core::ProjectedTag truth;
      if (placement != nullptr && core::projectTag(s.intrinsics, *placement, R_CB, t_CB, truth))
        splitTag(d, truth, f);
    }
    core::BodyPoseResult pose;
    if (!solver.solve(s.intrinsics, s.layout, out, &R_CB, pose) || pose.corners_used < 8 ||
        !pose.has_covariance)
      continue;
    const double n = pose.corners_used;
    const double rss = pose.reprojection_rms_px * pose.reprojection_rms_px * n;
    f.residual_rss += rss;
    f.residual_dof += 2.0 * n - 6.0;
    const core::Mat3 P = rss / (2.0 * n - 6.0) * pose.rotation_cov_per_px2;
    const core::Vec3 w = core::logSO3(R_CB.transpose() * pose.R_CB);
    f.rotation_nees += w.dot(P.ldlt().solve(w));
    ++f.frames;
    core::BodyPoseResult weighted;
    if (!weighted_solver.solve(s.intrinsics, s.layout, out, &R_CB, weighted) ||
        !weighted.has_covariance)
      continue;
    model.update(weighted.tag_residuals.data(), weighted.tag_residual_count);
    model.updateEdgeBias(weighted.edge_bias_px, weighted.edge_bias_projection,
                         weighted.edge_bias_information);
    f.learnt_bias = model.edgeBias();
    const double reference = model.reference();
    if (k < frames / 4 || !weighted.weighted || !(reference > 0.0)) continue;  // learning
    const core::Vec3 ww = core::logSO3(R_CB.transpose() * weighted.R_CB);
    const core::Mat3 Pw = reference * weighted.rotation_cov_per_px2;
    f.weighted_nees += ww.dot(Pw.ldlt().solve(ww));
    f.weighted_sq += ww.squaredNorm();
    f.uniform_sq += w.squaredNorm();  // the same frames
    ++f.weighted_frames;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  bool edge_bias = false;
  std::vector<std::string> args;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--edge-bias")
      edge_bias = true;
    else if (std::string(argv[i]).rfind("--upsample-below=", 0) == 0)
      g_upsample_below_px = std::atof(argv[i] + 17);
    else
      args.emplace_back(argv[i]);
  }
  const int frames = !args.empty() ? std::atoi(args[0].c_str()) : 120;
  std::vector<std::string> presets;
  for (std::size_t i = 1; i < args.size(); ++i) presets.push_back(args[i]);
  if (presets.empty()) presets = {"default", "fast", "hard"};
  for (const std::string& preset : presets) {
    Figures f;
    f.edge_bias = edge_bias;
    if (!runPreset(preset, frames, f)) return 1;
    const Split& m = f.measured;
    const Split& w = f.white;
    std::printf(
        "preset %s: %d tracked tags in %d frames (every 13th)\n"
        "  corner error variance: shift %.0f %%, scale %.0f %%, the four line offsets beyond the "
        "shift %.0f %% (white noise on the same tags: %.0f, %.0f, %.0f %%)\n"
        "  true corner sigma %.4f px per coordinate; the fit's residual sigma %.4f px\n"
        "  rotation NEES against each frame's own R (pivot off): %.2f (3 honest)\n",
        preset.c_str(), f.tags, f.frames, 100.0 * m.shift / m.total, 100.0 * m.scale / m.total,
        100.0 * m.lines / m.total, 100.0 * w.shift / w.total, 100.0 * w.scale / w.total,
        100.0 * w.lines / w.total, std::sqrt(f.corner_sq / f.coordinates),
        std::sqrt(f.residual_rss / f.residual_dof), f.rotation_nees / f.frames);
    std::printf("  true corner error by class (sharpest angle's sine; mean edge):\n");
    static const char* const kShape[] = {"< 0.5", "0.5-0.75", "0.75-0.9", ">= 0.9"};
    static const char* const kSize[] = {"< 20 px", "20-40 px", ">= 40 px"};
    for (int c = 0; c < core::CornerNoiseModel::kClasses; ++c) {
      const auto cu = static_cast<std::size_t>(c);
      if (f.class_tags[cu] == 0) continue;
      std::printf("    sine %-8s edge %-8s %4d tags  %.3f px RMS per coordinate\n",
                  kShape[c / core::CornerNoiseModel::kSizeBins],
                  kSize[c % core::CornerNoiseModel::kSizeBins], f.class_tags[cu],
                  std::sqrt(f.class_sq[cu] / (8.0 * f.class_tags[cu])));
    }
    if (f.edge_bias)
      std::printf("  edge bias (every edge outward): true mean %+.4f px, learnt %+.4f px\n",
                  f.grow_sum / std::max(1, f.grow_tags), f.learnt_bias);
    else
      std::printf(
          "  edge bias (every edge outward): true mean %+.4f px (learnt with --edge-bias)\n",
          f.grow_sum / std::max(1, f.grow_tags));
    std::printf(
        "  attitude error RMS (all axes): corners alike %.4f deg, weighed by class%s %.4f deg; "
        "rotation NEES weighed by class %.2f (frames after the first quarter)\n",
        core::rad2deg(std::sqrt(f.uniform_sq / (3.0 * std::max(1, f.weighted_frames)))),
        f.edge_bias ? " and the edge bias corrected" : "",
        core::rad2deg(std::sqrt(f.weighted_sq / (3.0 * std::max(1, f.weighted_frames)))),
        f.weighted_nees / std::max(1, f.weighted_frames));
    std::fflush(stdout);
  }
  return 0;
}
