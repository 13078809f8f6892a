// The corner noise by mode (core/vision/corner_modes.hpp): each fit's residual and
// attitude covariance split into the common shift, the tags' own shifts, their growth and
// the rest; the variances pooled from the residuals; and the attitude sigma that follows,
// on synthetic detections whose corner errors have the structure the detector's have
// (bench_corner_errors: little in the tags' positions, much in their size).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <random>

#include "../support/body_frames.hpp"
#include "tagtruth/core/estimation/pivot_prior.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/core/vision/corner_modes.hpp"
#include "tagtruth/core/vision/corner_noise.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

using namespace tagtruth::core;
using tagtruth::testing::nominalR_CB;
using tagtruth::testing::sideFaceR_BT;

namespace {

using Vec8 = Eigen::Matrix<double, 8, 1>;

// Six 0.1 m tags on the camera-facing side, at different depths, tilted up to 25 deg.
TagLayout cmLayout(int count) {
  const double pos[6][3] = {{0.00, -0.22, -0.10}, {0.12, 0.20, -0.12}, {-0.12, 0.02, 0.12},
                            {0.08, -0.15, 0.15},  {-0.10, 0.16, 0.10}, {0.10, 0.00, -0.18}};
  const double tilt_deg[6][2] = {{20, -10}, {-15, 25}, {5, 0}, {-20, -20}, {10, 15}, {0, -25}};
  TagLayout layout;
  for (int i = 0; i < count; ++i) {
    TagPlacement t;
    t.id = 40 + i;
    t.size_m = 0.1;
    t.R_BT = sideFaceR_BT() * rotX(deg2rad(tilt_deg[i][0])) * rotY(deg2rad(tilt_deg[i][1]));
    t.p_B = Vec3(pos[i][0], pos[i][1], pos[i][2]);
    EXPECT_TRUE(layout.add(t));
  }
  return layout;
}

// The pivot: B's origin, 1.8 m from the camera.
const Vec3 kCmPivotC(0.04, -0.02, 1.8);

void cmPose(std::mt19937& rng, Mat3& R_CB, Vec3& t_CB) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Euler321 e{deg2rad(10.0 * u(rng)), deg2rad(10.0 * u(rng)), deg2rad(35.0 * u(rng))};
  R_CB = nominalR_CB() * rotationFromEuler321(e);
  t_CB = kCmPivotC;
}

// Corner errors by mode: each tag's shift sigma_shift per axis, its growth (orthonormal
// mode, as BodyPoseSolver builds it) sigma_growth, and white noise sigma_rest in the other
// five modes.
struct CmNoise {
  double shift = 0.0, growth = 0.0, rest = 0.0;
};

bool cmRender(const CameraIntrinsics& K, const TagLayout& layout, const Mat3& R_CB,
              const Vec3& t_CB, const CmNoise& noise, std::mt19937& rng, DetectionSet& out) {
  std::normal_distribution<double> unit(0.0, 1.0);
  out.clear();
  for (const TagPlacement& tag : layout) {
    TagDetection d;
    d.id = tag.id;
    for (int i = 0; i < 4; ++i) {
      Vec2 px;
      if (!projectPoint(K, R_CB * (tag.p_B + tag.R_BT * tagCornerInTag(i, tag.size_m)) + t_CB, px))
        return false;
      d.corners_px[static_cast<std::size_t>(i)] = px;
    }
    std::array<Vec2, 4> grow;
    if (!tagGrowMode(d.corners_px, grow)) return false;
    Vec8 ux = Vec8::Zero(), uy = Vec8::Zero(), ug, rest;
    for (int i = 0; i < 4; ++i) {
      ux(2 * i) = 0.5;
      uy(2 * i + 1) = 0.5;
      ug.segment<2>(2 * i) = grow[static_cast<std::size_t>(i)];
    }
    ug -= ux.dot(ug) * ux + uy.dot(ug) * uy;
    ug.normalize();
    for (int k = 0; k < 8; ++k) rest(k) = unit(rng);
    rest -= ux.dot(rest) * ux + uy.dot(rest) * uy + ug.dot(rest) * ug;
    const Vec8 e = noise.shift * (unit(rng) * ux + unit(rng) * uy) + noise.growth * unit(rng) * ug +
                   noise.rest * rest;
    for (int i = 0; i < 4; ++i) d.corners_px[static_cast<std::size_t>(i)] += e.segment<2>(2 * i);
    if (!out.push(d)) return false;
  }
  return true;
}

// One frame: a pose drawn, its corners rendered with that noise, the joint fit. False if
// a corner left the image or the fit failed.
bool cmFit(const CameraIntrinsics& K, const TagLayout& layout, const CmNoise& noise,
           std::mt19937& rng, BodyPoseSolver& solver, const PivotPrior* pivot, Mat3& R_CB,
           BodyPoseResult& r) {
  Vec3 t_CB;
  cmPose(rng, R_CB, t_CB);
  DetectionSet det;
  return cmRender(K, layout, R_CB, t_CB, noise, rng, det) &&
         solver.solve(K, layout, det, &R_CB, pivot, r);
}

Mat3 cmModeSum(const CornerModeFit& f) {
  Mat3 s = Mat3::Zero();
  for (const Mat3& m : f.rotation_cov_per_px2) s += m;
  return s;
}

double cmSum(const std::array<double, kCornerModes>& a) {
  double s = 0.0;
  for (double v : a) s += v;
  return s;
}

}  // namespace

// The split is exact: the classes' covariances add up to the fit's own, their degrees of
// freedom to the residual's (2n less the fit's parameters), their energies to its sum of
// squares. For the plain fit, the pivot's rotation-only fit and the fit that weighs the
// pivot as information.
TEST(CornerModes, TheClassesAddUpToTheFitsCovarianceDofAndResidual) {
  const CameraIntrinsics K;
  BodyPoseSolver solver;
  std::mt19937 rng(31);
  PivotPrior tight, soft;
  tight.p_C = soft.p_C = kCmPivotC;
  tight.cov = 1e-14 * PoseCovariance::Identity();
  soft.cov = 1e-4 * PoseCovariance::Identity();  // 10 mm: weighed, not rotation-only
  for (int tags : {1, 2, 5}) {
    const TagLayout layout = cmLayout(tags);
    const std::array<const PivotPrior*, 3> pivots = {nullptr, &tight, &soft};
    for (const PivotPrior* pivot : pivots) {
      Mat3 R_CB;
      BodyPoseResult r;
      ASSERT_TRUE(cmFit(K, layout, {0.1, 0.1, 0.1}, rng, solver, pivot, R_CB, r));
      ASSERT_TRUE(r.has_covariance);
      ASSERT_TRUE(r.modes.valid);
      const char* what = pivot == nullptr ? "plain" : (pivot == &tight ? "rotation-only" : "soft");
      if (pivot == &tight) {
        ASSERT_TRUE(r.pivot_rotation_only) << tags;
      }
      if (pivot == &soft) {
        ASSERT_TRUE(r.pivot_used && !r.pivot_rotation_only) << tags;
      }
      const Mat3 sum = cmModeSum(r.modes);
      EXPECT_LT((sum - r.rotation_cov_per_px2).norm(), 1e-9 * r.rotation_cov_per_px2.norm())
          << tags << " tags, " << what;
      const double n = r.corners_used;
      const double parameters = pivot == &tight ? 3.0 : 6.0;
      if (pivot != &soft) {  // the soft prior's information takes a fraction of a dof
        EXPECT_NEAR(r.modes.coupling.sum(), 2.0 * n - parameters, 1e-6)
            << tags << " tags, " << what;
      }
      EXPECT_NEAR(cmSum(r.modes.rss_px2), r.reprojection_rms_px * r.reprojection_rms_px * n, 1e-9)
          << tags << " tags, " << what;
      // A lone tag has no shift of its own and gives the pose its growth as depth.
      if (tags == 1) {
        EXPECT_NEAR(r.modes.coupling.row(kModeTagShift).sum(), 0.0, 1e-9);
        EXPECT_NEAR(r.modes.rotation_cov_per_px2[kModeTagShift].norm(), 0.0, 1e-15);
      }
    }
  }
}

// From the residuals alone, the pool finds each class's variance as it was drawn, and
// gives the common shift the tags' own shift's (they are read as one). The small shift
// variance comes out 6-12 % low (seeds 32, 33; 600 or 3000 frames), growth and rest within
// 2 %: the coupling is linearised at the fitted pose.
TEST(CornerModes, ThePoolLearnsEachClassVarianceFromTheResiduals) {
  const CameraIntrinsics K;
  BodyPoseSolver solver;
  const TagLayout layout = cmLayout(6);
  const CmNoise noise{0.03, 0.25, 0.10};
  std::mt19937 rng(32);
  CornerModePool pool(1.0);
  double rss = 0.0, dof = 0.0;
  for (int frame = 0; frame < 600; ++frame) {
    Mat3 R_CB;
    BodyPoseResult r;
    ASSERT_TRUE(cmFit(K, layout, noise, rng, solver, nullptr, R_CB, r));
    ASSERT_TRUE(r.modes.valid);
    pool.update(r.modes);
    rss += r.reprojection_rms_px * r.reprojection_rms_px * r.corners_used;
    dof += 2.0 * r.corners_used - 6.0;
  }
  std::printf(
      "[ corner modes ] drawn sigma shift %.3f growth %.3f rest %.3f px; learnt %.4f %.4f "
      "%.4f px, common shift %.4f px (white %.4f px)\n",
      noise.shift, noise.growth, noise.rest, std::sqrt(pool.variance(kModeTagShift)),
      std::sqrt(pool.variance(kModeGrowth)), std::sqrt(pool.variance(kModeRest)),
      std::sqrt(pool.variance(kModeCommonShift)), std::sqrt(pool.whiteVariance()));
  EXPECT_NEAR(pool.variance(kModeTagShift) / (noise.shift * noise.shift), 1.0, 0.15);
  EXPECT_NEAR(pool.variance(kModeGrowth) / (noise.growth * noise.growth), 1.0, 0.05);
  EXPECT_NEAR(pool.variance(kModeRest) / (noise.rest * noise.rest), 1.0, 0.05);
  EXPECT_DOUBLE_EQ(pool.variance(kModeCommonShift), pool.variance(kModeTagShift));
  EXPECT_NEAR(pool.whiteVariance(), rss / dof, 1e-9 * rss / dof);
}

// The point of it: with the detector's kind of corner error, one variance for every
// coordinate overstates the attitude's error, and the classes' variances do not. Rotation
// NEES (3 for an honest sigma) over 1500 fits of 6 and of 3 tags, plain and rotation-only
// about the pivot. The rotation-only fit turns the frame's common shift into attitude, so
// there the common shift's variance matters; at the white figure it overstates the error
// here a little (NEES 2.67 and 2.85), on the simulator's detections more (docs/filter.md).
TEST(CornerModes, WithStructuredCornerErrorsTheAttitudeSigmaIsHonest) {
  const CameraIntrinsics K;
  BodyPoseSolver solver;
  const CmNoise noise{0.03, 0.25, 0.10};
  PivotPrior tight;
  tight.p_C = kCmPivotC;
  tight.cov = 1e-14 * PoseCovariance::Identity();
  const std::array<const PivotPrior*, 2> pivots = {nullptr, &tight};
  for (const PivotPrior* pivot : pivots) {
    for (int tags : {6, 3}) {
      const TagLayout layout = cmLayout(tags);
      std::mt19937 rng(static_cast<unsigned>(33 + tags));
      CornerModePool pool(0.97);  // as the pipeline pools
      double nees_modes = 0.0, nees_white = 0.0, nees_white_common = 0.0;
      int n = 0;
      for (int frame = 0; frame < 1600; ++frame) {
        Mat3 R_CB;
        BodyPoseResult r;
        ASSERT_TRUE(cmFit(K, layout, noise, rng, solver, pivot, R_CB, r));
        ASSERT_EQ(r.pivot_rotation_only, pivot != nullptr);
        pool.update(r.modes);
        if (frame < 100) continue;  // the pools fill
        Mat3 P;
        ASSERT_TRUE(pool.rotationCovariance(r.modes, P));
        const Mat3 P_white = pool.whiteVariance() * r.rotation_cov_per_px2;
        const Mat3 P_white_common = P + (pool.whiteVariance() - pool.variance(kModeCommonShift)) *
                                            r.modes.rotation_cov_per_px2[kModeCommonShift];
        const Vec3 w = logSO3(R_CB.transpose() * r.R_CB);
        nees_modes += w.dot(P.ldlt().solve(w));
        nees_white += w.dot(P_white.ldlt().solve(w));
        nees_white_common += w.dot(P_white_common.ldlt().solve(w));
        ++n;
      }
      nees_modes /= n;
      nees_white /= n;
      nees_white_common /= n;
      const char* what = pivot == nullptr ? "plain" : "rotation-only";
      std::printf(
          "[ corner modes ] %d tags, %s: rotation NEES by mode %.2f, one variance %.2f, by mode "
          "with the common shift at the white figure %.2f\n",
          tags, what, nees_modes, nees_white, nees_white_common);
      EXPECT_GT(nees_modes, 2.4) << tags << " tags, " << what;
      EXPECT_LT(nees_modes, 3.6) << tags << " tags, " << what;
      EXPECT_LT(nees_white, 0.8 * nees_modes) << tags << " tags, " << what;
    }
  }
}

// The pool's edges: nothing learnt, nothing claimed; a non-finite fit is not pooled.
TEST(CornerModes, AnEmptyPoolGivesNoCovarianceAndBadFitsAreNotPooled) {
  CornerModePool pool;
  CornerModeFit fit;
  fit.valid = true;
  for (Mat3& m : fit.rotation_cov_per_px2) m = Mat3::Identity();
  Mat3 cov = Mat3::Constant(7.0);
  EXPECT_FALSE(pool.rotationCovariance(fit, cov));
  EXPECT_EQ(cov(0, 0), 7.0);  // untouched
  fit.rss_px2 = {0.0, 0.5, 1.0, std::nan("")};
  fit.coupling.diagonal() << 0.0, 1.0, 1.0, 4.0;  // uncoupled classes
  pool.update(fit);
  EXPECT_EQ(pool.whiteVariance(), 0.0);
  fit.rss_px2[kModeRest] = 2.0;
  pool.update(fit);
  EXPECT_NEAR(pool.whiteVariance(), 3.5 / 6.0, 1e-12);
  EXPECT_NEAR(pool.variance(kModeTagShift), 0.5, 1e-12);
  EXPECT_NEAR(pool.variance(kModeCommonShift), 0.5, 1e-12);  // the tags' shift's
  fit.valid = false;
  pool.update(fit);
  EXPECT_NEAR(pool.whiteVariance(), 3.5 / 6.0, 1e-12);
  ASSERT_TRUE(pool.rotationCovariance(
      [] {
        CornerModeFit f;
        f.valid = true;
        for (Mat3& m : f.rotation_cov_per_px2) m = Mat3::Identity();
        return f;
      }(),
      cov));
  EXPECT_NEAR(cov(0, 0), 0.5 + 0.5 + 1.0 + 0.5, 1e-12);
  pool.reset();
  EXPECT_EQ(pool.whiteVariance(), 0.0);
}
