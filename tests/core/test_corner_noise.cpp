// CornerNoiseModel (core/vision/corner_noise.hpp): tags classed by their image, each class's
// corner variance learnt relative to a pooled reference from the fits' residuals, and the
// body pose fit that weighs each tag by its class (BodyPoseSolver::setNoiseModel), on
// synthetic residuals and on synthetic detections projected through the DESIGN.md camera.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <random>

#include "../support/body_frames.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/geometry/tag_projection.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/core/vision/corner_noise.hpp"

using namespace tagtruth::core;
using tagtruth::testing::nominalR_CB;
using tagtruth::testing::sideFaceR_BT;

namespace {

constexpr double kCnTagSize = 0.1;

// A square of `edge` px with its top-left corner at (x, y), turned by `turn_rad` in the
// image about that corner.
std::array<Vec2, 4> cnSquare(double x, double y, double edge, double turn_rad = 0.0) {
  const double c = std::cos(turn_rad);
  const double s = std::sin(turn_rad);
  const std::array<Vec2, 4> unit = {Vec2(0.0, 0.0), Vec2(1.0, 0.0), Vec2(1.0, 1.0), Vec2(0.0, 1.0)};
  std::array<Vec2, 4> out{};
  for (std::size_t i = 0; i < 4; ++i)
    out[i] = Vec2(x, y) +
             edge * Vec2(c * unit[i].x() - s * unit[i].y(), s * unit[i].x() + c * unit[i].y());
  return out;
}

// The sine of the sharpest corner angle of a quadrilateral (as the model classes it).
double cnMinSine(const std::array<Vec2, 4>& q) {
  double m = 1.0;
  for (std::size_t i = 0; i < 4; ++i) {
    const Vec2 a = q[(i + 1) % 4] - q[i];
    const Vec2 b = q[(i + 3) % 4] - q[i];
    m = std::min(m, std::abs(a.x() * b.y() - a.y() * b.x()) / (a.norm() * b.norm()));
  }
  return m;
}

// The mean edge of a quadrilateral, px (as the model classes it).
double cnMeanEdge(const std::array<Vec2, 4>& q) {
  double sum = 0.0;
  for (std::size_t i = 0; i < 4; ++i) sum += (q[(i + 1) % 4] - q[i]).norm();
  return 0.25 * sum;
}

// Two frontal tags (seen nearly face on) and two turned by 76 degrees about a diagonal of
// the tag (seen at 65-70 degrees from the test poses), so that their images are narrow
// with sharp corners, as a detector's worst.
struct CnScene {
  TagLayout layout;
  std::array<double, 4> sigma_px{};  // corner noise per coordinate, by layout index
  std::array<bool, 4> oblique{};
};

CnScene cnObliqueScene(double frontal_sigma_px, double oblique_sigma_px) {
  CnScene scene;
  const double pos[4][3] = {
      {0.00, -0.20, -0.12}, {0.05, 0.20, 0.12}, {-0.05, 0.18, -0.14}, {0.02, -0.18, 0.14}};
  const bool oblique[4] = {false, false, true, true};
  const Vec3 diagonal = Vec3(1.0, 1.0, 0.0).normalized();  // in T
  for (std::size_t i = 0; i < 4; ++i) {
    TagPlacement t;
    t.id = 60 + static_cast<int>(i);
    t.size_m = kCnTagSize;
    const double turn = oblique[i] ? 76.0 : (i == 0 ? 8.0 : -6.0);
    t.R_BT = sideFaceR_BT() * expSO3(diagonal * deg2rad(turn));
    t.p_B = Vec3(pos[i][0], pos[i][1], pos[i][2]);
    EXPECT_TRUE(scene.layout.add(t));
    scene.sigma_px[i] = oblique[i] ? oblique_sigma_px : frontal_sigma_px;
    scene.oblique[i] = oblique[i];
  }
  return scene;
}

// Detections of every tag of the scene at (R_CB, t_CB), each tag's corners with its own
// Gaussian noise per coordinate. False when a tag is off the image or shows its back.
bool cnRender(const CameraIntrinsics& K, const CnScene& scene, const Mat3& R_CB, const Vec3& t_CB,
              std::mt19937& rng, DetectionSet& out, std::array<ProjectedTag, 4>* truth = nullptr) {
  std::normal_distribution<double> unit(0.0, 1.0);
  out.clear();
  std::size_t i = 0;
  for (const TagPlacement& tag : scene.layout) {
    ProjectedTag p;
    if (!projectTag(K, tag, R_CB, t_CB, p) || !(p.facing_cos > 0.0)) return false;
    if (p.min_px.x() < 0.0 || p.min_px.y() < 0.0 || p.max_px.x() > K.width - 1 ||
        p.max_px.y() > K.height - 1)
      return false;
    if (truth != nullptr) (*truth)[i] = p;
    TagDetection d;
    d.id = tag.id;
    for (std::size_t c = 0; c < 4; ++c)
      d.corners_px[c] = p.corners_px[c] + scene.sigma_px[i] * Vec2(unit(rng), unit(rng));
    if (!out.push(d)) return false;
    ++i;
  }
  return true;
}

// A residual of `dof` coordinates of true variance `variance_px2`: chi-square times it.
double cnDrawRss(std::mt19937& rng, int dof, double variance_px2) {
  std::normal_distribution<double> unit(0.0, 1.0);
  double rss = 0.0;
  for (int k = 0; k < dof; ++k) {
    const double e = unit(rng);
    rss += e * e;
  }
  return variance_px2 * rss;
}

}  // namespace

// A frontal 50 px square, a frontal 15 px one and a strongly sheared quadrilateral are
// three different kinds of tag (shape and size); moving or turning a square in the image
// changes neither, so it keeps its class.
TEST(CornerNoise, ObliqueSmallAndLargeFrontalTagsAreClassedApart) {
  const std::array<Vec2, 4> large = cnSquare(300.0, 200.0, 50.0);
  const std::array<Vec2, 4> small = cnSquare(300.0, 200.0, 15.0);
  // A parallelogram whose sharp corners are 26.6 deg (sine 0.45), edges 50 and 44.7 px.
  const std::array<Vec2, 4> sheared = {Vec2(300.0, 200.0), Vec2(350.0, 200.0), Vec2(390.0, 220.0),
                                       Vec2(340.0, 220.0)};
  ASSERT_LT(cnMinSine(sheared), 0.5);
  const int c_large = CornerNoiseModel::classOf(large);
  const int c_small = CornerNoiseModel::classOf(small);
  const int c_sheared = CornerNoiseModel::classOf(sheared);
  std::printf(
      "[ corner noise ] classes: frontal 50 px %d, frontal 15 px %d, sheared (sine %.2f) %d of "
      "%d\n",
      c_large, c_small, cnMinSine(sheared), c_sheared, CornerNoiseModel::kClasses);
  for (int c : {c_large, c_small, c_sheared}) {
    EXPECT_GE(c, 0);
    EXPECT_LT(c, CornerNoiseModel::kClasses);
  }
  EXPECT_NE(c_large, c_small);
  EXPECT_NE(c_large, c_sheared);
  EXPECT_NE(c_small, c_sheared);
  // Where a square is and how it is turned in the image says nothing about its noise.
  EXPECT_EQ(CornerNoiseModel::classOf(cnSquare(900.0, 500.0, 50.0, 0.6)), c_large);
  EXPECT_EQ(CornerNoiseModel::classOf(cnSquare(20.0, 600.0, 15.0, -1.1)), c_small);
}

// Residuals of two classes whose corners' true variances differ 16-fold, as a solver
// would report them (each tag weighed by the model's current weight for its class): the
// model's weights come to differ 16-fold, and the reference times a class's relative
// variance is that class's true variance. A class never seen stays at the reference.
TEST(CornerNoise, LearnsEachClassVarianceRelativeToTheReference) {
  CornerNoiseModel model;
  constexpr int kGood = 11;
  constexpr int kPoor = 1;
  constexpr int kUnseen = 5;
  constexpr double kGoodVar = 0.05 * 0.05;
  constexpr double kPoorVar = 0.2 * 0.2;
  // Before any residual: every tag weighs alike and the reference is unknown.
  for (int c = 0; c < CornerNoiseModel::kClasses; ++c) {
    EXPECT_EQ(model.weight(c), 1.0) << c;
    EXPECT_DOUBLE_EQ(model.relativeVariance(c), 1.0) << c;
  }
  EXPECT_EQ(model.reference(), 0.0);

  std::mt19937 rng(4242);
  constexpr int kFrames = 400;
  for (int frame = 0; frame < kFrames; ++frame) {
    // Three good tags and two poor ones a frame, their dof as a fit would leave them.
    std::array<TagResidual, 5> tags{};
    const int dofs[5] = {6, 6, 2, 6, 6};
    for (std::size_t k = 0; k < tags.size(); ++k) {
      TagResidual& t = tags[k];
      t.noise_class = k < 3 ? kGood : kPoor;
      t.dof = dofs[k];
      t.rss_px2 = cnDrawRss(rng, dofs[k], k < 3 ? kGoodVar : kPoorVar);
      t.weight = model.weight(t.noise_class);
    }
    model.update(tags.data(), static_cast<int>(tags.size()));
  }
  const double ratio = model.weight(kGood) / model.weight(kPoor);
  const double good_var = model.reference() * model.relativeVariance(kGood);
  const double poor_var = model.reference() * model.relativeVariance(kPoor);
  std::printf(
      "[ corner noise ] after %d frames: reference %.5f px^2, weights good %.3f poor %.3f "
      "(ratio %.2f, true 16), variances good %.5f (true %.5f) poor %.5f (true %.5f) px^2, "
      "unseen class relative variance %.4f\n",
      kFrames, model.reference(), model.weight(kGood), model.weight(kPoor), ratio, good_var,
      kGoodVar, poor_var, kPoorVar, model.relativeVariance(kUnseen));
  EXPECT_NEAR(ratio, 16.0, 0.2 * 16.0);
  EXPECT_NEAR(good_var, kGoodVar, 0.2 * kGoodVar);
  EXPECT_NEAR(poor_var, kPoorVar, 0.2 * kPoorVar);
  EXPECT_NEAR(model.relativeVariance(kUnseen), 1.0, 1e-9);
  EXPECT_NEAR(model.weight(kUnseen), 1.0, 1e-9);

  // reset() forgets it all.
  model.reset();
  EXPECT_EQ(model.reference(), 0.0);
  EXPECT_EQ(model.weight(kGood), 1.0);
  EXPECT_EQ(model.weight(kPoor), 1.0);
}

// Two frontal tags with 0.05 px corners and two seen at ~67 deg with 0.4 px ones (64 times
// the variance). After the model has learnt from the fits' residuals, the weighted fit's
// attitude is markedly better than the fit that weighs every corner alike, and its
// covariance times the model's reference says how far it really is off: the rotation
// NEES averages about 3 over the three axes.
TEST(CornerNoise, WeightedPoseIsBetterAndItsSigmaIsHonest) {
  CameraIntrinsics K;  // DESIGN.md: 1280x720, fx = fy = 920
  K.distortion = {0.1, -0.2, 0.0, 0.0, 0.0};
  constexpr double kFrontalSigma = 0.05;
  constexpr double kObliqueSigma = 0.4;
  const CnScene scene = cnObliqueScene(kFrontalSigma, kObliqueSigma);
  const Mat3 R_CB =
      nominalR_CB() * rotationFromEuler321({deg2rad(3.0), deg2rad(-4.0), deg2rad(10.0)});
  const Vec3 t_CB(0.03, -0.02, 1.6);

  // The scene's tags: the oblique ones are classed apart from the frontal ones.
  std::mt19937 rng(977);
  DetectionSet det;
  std::array<ProjectedTag, 4> truth{};
  ASSERT_TRUE(cnRender(K, scene, R_CB, t_CB, rng, det, &truth));
  ASSERT_EQ(det.count, 4u);
  std::array<int, 4> classes{};
  for (std::size_t i = 0; i < 4; ++i) {
    classes[i] = CornerNoiseModel::classOf(truth[i].corners_px);
    std::printf(
        "[ corner noise ] tag %zu: %s, seen at %.1f deg, sharpest-angle sine %.2f, mean "
        "edge %.1f px, class %d\n",
        i, scene.oblique[i] ? "oblique" : "frontal", rad2deg(std::acos(truth[i].facing_cos)),
        cnMinSine(truth[i].corners_px), cnMeanEdge(truth[i].corners_px), classes[i]);
  }
  for (std::size_t i = 0; i < 4; ++i)
    for (std::size_t j = 0; j < 4; ++j)
      if (scene.oblique[i] != scene.oblique[j]) {
        ASSERT_NE(classes[i], classes[j]);
      }

  CornerNoiseModel model;
  BodyPoseSolver weighted_solver;
  weighted_solver.setNoiseModel(&model);
  BodyPoseSolver uniform_solver;

  // Warm-up: the model learns from the weighted fits' residuals, frame by frame.
  constexpr int kWarmup = 200;
  for (int frame = 0; frame < kWarmup; ++frame) {
    ASSERT_TRUE(cnRender(K, scene, R_CB, t_CB, rng, det));
    BodyPoseResult r;
    ASSERT_TRUE(weighted_solver.solve(K, scene.layout, det, nullptr, r));
    ASSERT_EQ(r.tags_used, 4);
    ASSERT_EQ(r.tag_residual_count, 4);
    model.update(r.tag_residuals.data(), r.tag_residual_count);
  }
  const int frontal_class = classes[0];
  const int oblique_class = classes[2];
  std::printf(
      "[ corner noise ] learnt: reference %.5f px^2, frontal sigma %.3f px (true %.3f), "
      "oblique sigma %.3f px (true %.3f), weight ratio %.1f (true %.0f)\n",
      model.reference(), std::sqrt(model.reference() * model.relativeVariance(frontal_class)),
      kFrontalSigma, std::sqrt(model.reference() * model.relativeVariance(oblique_class)),
      kObliqueSigma, model.weight(frontal_class) / model.weight(oblique_class),
      (kObliqueSigma * kObliqueSigma) / (kFrontalSigma * kFrontalSigma));

  // Fresh trials, the same detections to both solvers. The model goes on learning, as the
  // pipeline's does; each frame's covariance is scaled by the reference after its update.
  // The uniform solver's sigma is its own residual per dof, pooled as the pipeline's
  // uniform mode pools it (forgetting 0.97 a frame).
  constexpr int kTrials = 300;
  double err_weighted = 0.0, err_uniform = 0.0;
  double nees_weighted = 0.0, nees_uniform = 0.0;
  double pool_rss = 0.0, pool_dof = 0.0;
  int trials = 0;
  for (int trial = 0; trial < kTrials; ++trial) {
    ASSERT_TRUE(cnRender(K, scene, R_CB, t_CB, rng, det));
    BodyPoseResult rw, ru;
    ASSERT_TRUE(weighted_solver.solve(K, scene.layout, det, nullptr, rw));
    ASSERT_TRUE(uniform_solver.solve(K, scene.layout, det, nullptr, ru));
    ASSERT_TRUE(rw.weighted);
    ASSERT_FALSE(ru.weighted);
    ASSERT_TRUE(rw.has_covariance);
    ASSERT_TRUE(ru.has_covariance);
    ASSERT_EQ(rw.tags_used, 4);
    ASSERT_EQ(ru.tags_used, 4);

    model.update(rw.tag_residuals.data(), rw.tag_residual_count);
    const double reference = model.reference();
    ASSERT_GT(reference, 0.0);
    const Vec3 ww = logSO3(R_CB.transpose() * rw.R_CB);
    const Mat3 Pw = reference * rw.rotation_cov_per_px2;
    nees_weighted += ww.dot(Pw.ldlt().solve(ww));
    err_weighted += rotationAngleBetween(R_CB, rw.R_CB);

    const double n = ru.corners_used;
    pool_rss = 0.97 * pool_rss + ru.reprojection_rms_px * ru.reprojection_rms_px * n;
    pool_dof = 0.97 * pool_dof + (2.0 * n - 6.0);
    const Vec3 wu = logSO3(R_CB.transpose() * ru.R_CB);
    const Mat3 Pu = (pool_rss / pool_dof) * ru.rotation_cov_per_px2;
    nees_uniform += wu.dot(Pu.ldlt().solve(wu));
    err_uniform += rotationAngleBetween(R_CB, ru.R_CB);
    ++trials;
  }
  err_weighted /= trials;
  err_uniform /= trials;
  nees_weighted /= trials;
  nees_uniform /= trials;
  std::printf(
      "[ corner noise ] 2 frontal tags at %.2f px, 2 oblique ones at %.2f px, %d trials: mean "
      "attitude error weighted %.4f deg, uniform %.4f deg (%.0f %% less); rotation NEES "
      "weighted %.2f, uniform under its pooled sigma %.2f (3 is honest)\n",
      kFrontalSigma, kObliqueSigma, trials, rad2deg(err_weighted), rad2deg(err_uniform),
      100.0 * (1.0 - err_weighted / err_uniform), nees_weighted, nees_uniform);
  EXPECT_LT(err_weighted, 0.8 * err_uniform);
  EXPECT_GT(nees_weighted, 2.4);
  EXPECT_LT(nees_weighted, 3.6);
}

// Each tag's dof is 8 less its leverage, its share of the 6 pose parameters of the
// weighted fit: over the tags they sum to 2 x corners - 6, every one strictly between 0
// and 8. Checked with a model whose classes weigh very differently (the leverage of a
// heavy tag is large), and without one.
TEST(CornerNoise, TagResidualDofsSumToTwiceTheCornersLessSix) {
  CameraIntrinsics K;
  K.distortion = {0.1, -0.2, 0.0, 0.0, 0.0};
  const CnScene scene = cnObliqueScene(0.05, 0.4);
  const Mat3 R_CB =
      nominalR_CB() * rotationFromEuler321({deg2rad(-2.0), deg2rad(5.0), deg2rad(6.0)});
  const Vec3 t_CB(-0.04, 0.03, 1.7);
  std::mt19937 rng(31);

  CornerNoiseModel model;
  BodyPoseSolver solver;
  solver.setNoiseModel(&model);
  DetectionSet det;
  for (int frame = 0; frame < 100; ++frame) {  // unequal weights, learnt
    ASSERT_TRUE(cnRender(K, scene, R_CB, t_CB, rng, det));
    BodyPoseResult r;
    ASSERT_TRUE(solver.solve(K, scene.layout, det, nullptr, r));
    model.update(r.tag_residuals.data(), r.tag_residual_count);
  }
  ASSERT_TRUE(cnRender(K, scene, R_CB, t_CB, rng, det));
  BodyPoseSolver uniform;
  for (BodyPoseSolver* s : {&solver, &uniform}) {
    const bool with_model = s == &solver;
    BodyPoseResult r;
    ASSERT_TRUE(s->solve(K, scene.layout, det, nullptr, r));
    EXPECT_EQ(r.weighted, with_model);
    ASSERT_EQ(r.tags_used, 4);
    ASSERT_EQ(r.tag_residual_count, r.tags_used);
    double sum = 0.0, min_w = 1e300, max_w = 0.0;
    for (int k = 0; k < r.tag_residual_count; ++k) {
      const TagResidual& t = r.tag_residuals[static_cast<std::size_t>(k)];
      EXPECT_GT(t.dof, 0.0) << k;
      EXPECT_LT(t.dof, 8.0) << k;
      EXPECT_GT(t.rss_px2, 0.0) << k;
      EXPECT_DOUBLE_EQ(t.weight, with_model ? model.weight(t.noise_class) : 1.0) << k;
      sum += t.dof;
      min_w = std::min(min_w, t.weight);
      max_w = std::max(max_w, t.weight);
    }
    std::printf(
        "[ corner noise ] %s: %d corners, dof sum %.9f (2n - 6 = %d), tag weights %.3f..%.3f\n",
        with_model ? "weighted" : "uniform", r.corners_used, sum, 2 * r.corners_used - 6, min_w,
        max_w);
    EXPECT_NEAR(sum, 2.0 * r.corners_used - 6.0, 1e-6);
    if (with_model) {
      EXPECT_GT(max_w / min_w, 10.0);  // the weights do differ
    }
  }
}

// The grow mode of an axis-aligned square: every edge 1 px outward moves each corner by
// one pixel along both axes, away from the centre.
TEST(CornerNoise, GrowModeOfASquareIsItsCornersMovedDiagonallyOutward) {
  const std::array<Vec2, 4> square = cnSquare(100.0, 100.0, 40.0);
  std::array<Vec2, 4> grow{};
  ASSERT_TRUE(tagGrowMode(square, grow));
  const Vec2 centre(120.0, 120.0);
  for (std::size_t i = 0; i < 4; ++i) {
    const Vec2 away = square[i] - centre;
    EXPECT_NEAR(grow[i].x(), away.x() > 0 ? 1.0 : -1.0, 1e-12) << i;
    EXPECT_NEAR(grow[i].y(), away.y() > 0 ? 1.0 : -1.0, 1e-12) << i;
  }
  // Collapsed edges have no grow mode.
  const std::array<Vec2, 4> line = {Vec2(0, 0), Vec2(10, 0), Vec2(10, 0), Vec2(0, 0)};
  EXPECT_FALSE(tagGrowMode(line, grow));
}

// Every tag's edges seen 0.1 px further out than they are (a blurred dark border). With
// edge_bias on, the model learns the bias from the multi-tag fits' residuals and the
// solver corrects the corners: the learnt bias is near 0.1 px and the depth error it caused
// is gone. A lone tag cannot tell the bias from its depth, and says nothing of it.
TEST(CornerNoise, TheEdgeBiasIsLearntFromSeveralTagsAndCorrected) {
  CameraIntrinsics K;
  K.distortion = {0.1, -0.2, 0.0, 0.0, 0.0};
  constexpr double kBiasPx = 0.1;
  const CnScene scene = cnObliqueScene(0.05, 0.05);
  const Mat3 R_CB =
      nominalR_CB() * rotationFromEuler321({deg2rad(2.0), deg2rad(3.0), deg2rad(-5.0)});
  const Vec3 t_CB(0.02, 0.01, 1.6);
  std::mt19937 rng(58);
  auto biased = [&](DetectionSet& det) {
    if (!cnRender(K, scene, R_CB, t_CB, rng, det)) return false;
    for (std::size_t k = 0; k < det.count; ++k) {
      std::array<Vec2, 4> grow{};
      if (!tagGrowMode(det.items[k].corners_px, grow)) return false;
      for (std::size_t i = 0; i < 4; ++i) det.items[k].corners_px[i] += kBiasPx * grow[i];
    }
    return true;
  };
  CornerNoiseOptions options;
  options.edge_bias = true;
  CornerNoiseModel model(options);
  BodyPoseSolver solver;
  solver.setNoiseModel(&model);
  BodyPoseSolver plain;
  DetectionSet det;
  double depth_plain = 0.0, depth_corrected = 0.0, information = 0.0;
  int measured = 0;
  for (int frame = 0; frame < 400; ++frame) {
    ASSERT_TRUE(biased(det));
    BodyPoseResult r, p;
    ASSERT_TRUE(solver.solve(K, scene.layout, det, nullptr, r));
    ASSERT_TRUE(plain.solve(K, scene.layout, det, nullptr, p));
    model.update(r.tag_residuals.data(), r.tag_residual_count);
    model.updateEdgeBias(r.edge_bias_px, r.edge_bias_projection, r.edge_bias_information);
    information = r.edge_bias_information;
    if (frame >= 200) {
      depth_plain += p.t_CB.z() - t_CB.z();
      depth_corrected += r.t_CB.z() - t_CB.z();
      ++measured;
    }
  }
  depth_plain /= measured;
  depth_corrected /= measured;
  std::printf(
      "[ corner noise ] edges %.2f px outward: learnt %.4f px; mean depth error %.2f mm "
      "uncorrected, %.2f mm corrected\n",
      kBiasPx, model.edgeBias(), depth_plain * 1e3, depth_corrected * 1e3);
  EXPECT_NEAR(model.edgeBias(), kBiasPx, 0.02);
  EXPECT_LT(std::abs(depth_corrected), 0.25 * std::abs(depth_plain));

  // A lone tag: next to no information about the bias (perspective alone tells its size
  // from its depth).
  DetectionSet one;
  ASSERT_TRUE(biased(det));
  ASSERT_TRUE(one.push(det.items[0]));
  BodyPoseResult lone;
  ASSERT_TRUE(solver.solve(K, scene.layout, one, nullptr, lone));
  std::printf("[ corner noise ] edge bias information: four tags %.4f, one tag %.6f\n", information,
              lone.edge_bias_information);
  EXPECT_GT(information, 0.0);
  EXPECT_LT(lone.edge_bias_information, 0.01 * information);
  // Off (the default), nothing is learnt.
  CornerNoiseModel off;
  off.updateEdgeBias(0.0, 5.0, 10.0);
  EXPECT_EQ(off.edgeBias(), 0.0);
}
