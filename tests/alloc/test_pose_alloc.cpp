// No heap in the per-frame pose path (STYLE.md "Fixed allocation"): the allocation counter's
// positive control, then 10,000 pose solves (1..6 tags, with and without a prediction, with unknown
// ids, a misdetected tag and a lone near-frontal tag) with zero allocations, counted by
// the replaced operator new / malloc family (tests/support/alloc_counter.cpp).
//
// EIGEN_RUNTIME_NO_MALLOC variant: the macro only acts on Eigen code compiled with it, and
// its check is an eigen_assert, which NDEBUG (release builds) turns off. So this unit
// compiles the pose sources itself with the macro and an eigen_assert that counts
// failures instead of aborting; the archive's copies of those objects are then not linked
// (every symbol they define is already defined here).
#define EIGEN_RUNTIME_NO_MALLOC
#include <cstdint>

namespace pose_alloc_test {
inline std::uint64_t eigen_assert_failures = 0;
}  // namespace pose_alloc_test
#define eigen_assert(x)                                   \
  do {                                                    \
    if (!(x)) ++::pose_alloc_test::eigen_assert_failures; \
  } while (false)

#include <Eigen/Core>

// The core sources under test, compiled in this unit (see above).
// clang-format off
#include "../../core/src/vision/body_pose.cpp"
#include "../../core/src/vision/corner_noise.cpp"
#include "../../core/src/geometry/camera_model.cpp"
#include "../../core/src/estimation/pivot_estimator.cpp"
#include "../../core/src/estimation/pivot_prior.cpp"
#include "../../core/src/geometry/rolling_shutter.cpp"
#include "../../core/src/geometry/rotation.cpp"
#include "../../core/src/vision/tag_pose.cpp"
// clang-format on

#include <gtest/gtest.h>

#include <memory>
#include <random>
#include <vector>

#include "../support/body_frames.hpp"
#include "alloc_counter.hpp"

using namespace tagtruth::core;
using pose_alloc_test::eigen_assert_failures;
using tagtruth::testing::AllocationScope;
using tagtruth::testing::nominalR_CB;
using tagtruth::testing::sideFaceR_BT;

namespace {

template <typename T>
void keep(T&& value) {
  asm volatile("" : : "g"(&value) : "memory");
}

TagLayout sixTagLayout() {
  const double pos[6][3] = {{0.00, -0.22, -0.10}, {0.12, 0.20, -0.12}, {-0.12, 0.02, 0.12},
                            {0.08, -0.15, 0.15},  {-0.10, 0.16, 0.10}, {0.10, 0.00, -0.18}};
  const double tilt_deg[6][2] = {{20, -10}, {-15, 25}, {5, 0}, {-20, -20}, {10, 15}, {0, -25}};
  TagLayout layout;
  for (int i = 0; i < 6; ++i) {
    TagPlacement t;
    t.id = 10 + i;
    t.size_m = 0.1;
    t.R_BT = sideFaceR_BT() * rotX(deg2rad(tilt_deg[i][0])) * rotY(deg2rad(tilt_deg[i][1]));
    t.p_B = Vec3(pos[i][0], pos[i][1], pos[i][2]);
    (void)layout.add(t);
  }
  return layout;
}

struct Frame {
  DetectionSet detections;
  Mat3 R_CB;
  Vec3 t_CB = Vec3::Zero();
  bool with_prediction = false;
};

// Frames prepared before counting starts: the first `tags` layout tags at a random pose,
// 0.1 px noise, sometimes a stranger id and a misdetected tag, sometimes a lone
// near-frontal tag (the ambiguous path).
std::vector<Frame> makeFrames(const CameraIntrinsics& K, const TagLayout& layout, int count) {
  std::mt19937 rng(123);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.1);
  std::vector<Frame> frames;
  frames.reserve(static_cast<std::size_t>(count));
  while (static_cast<int>(frames.size()) < count) {
    Frame f;
    const int kind = static_cast<int>(frames.size()) % 8;
    const int tags = 1 + static_cast<int>(frames.size()) % 6;
    f.with_prediction = (frames.size() / 6) % 2 == 0;
    f.R_CB = nominalR_CB() * rotationFromEuler321({deg2rad(10.0 * u(rng)), deg2rad(10.0 * u(rng)),
                                                   deg2rad(40.0 * u(rng))});
    if (kind == 7) f.R_CB = nominalR_CB() * rotY(deg2rad(9.0));  // lone, near-frontal
    const Vec3 t_CB(0.1 * u(rng), 0.1 * u(rng), 1.75);
    f.t_CB = t_CB;
    bool visible = true;
    for (int k = 0; k < (kind == 7 ? 1 : tags) && visible; ++k) {
      const TagPlacement& tag = layout[static_cast<std::size_t>(kind == 7 ? 2 : k)];
      TagDetection d;
      d.id = tag.id;
      for (int i = 0; i < 4; ++i) {
        Vec2 px = Vec2::Zero();
        visible =
            visible &&
            projectPoint(K, f.R_CB * (tag.R_BT * tagCornerInTag(i, 0.1) + tag.p_B) + t_CB, px);
        d.corners_px[static_cast<std::size_t>(i)] = px + Vec2(noise(rng), noise(rng));
      }
      if (kind == 3 && k == 1 && tags >= 4)
        for (Vec2& p : d.corners_px) p += Vec2(12.0, -5.0);  // misplaced tag
      (void)f.detections.push(d);
    }
    if (kind == 5) {
      TagDetection stranger;
      stranger.id = 77;
      stranger.corners_px = {Vec2(100, 600), Vec2(300, 610), Vec2(290, 400), Vec2(95, 410)};
      (void)f.detections.push(stranger);
    }
    if (visible) frames.push_back(f);
  }
  return frames;
}

struct Totals {
  int ok = 0;
  int tags = 0;
  double roll = 0.0;
  int pivot_used = 0;
  int corners_moved = 0;
  int weighted = 0;
};

// The per-frame work of the loop: body pose, inertial attitude, and the per-tag
// candidates that `tagtruth detect` prints.
void runFrames(const CameraIntrinsics& K, const TagLayout& layout, const std::vector<Frame>& frames,
               int solves, BodyPoseSolver& solver, PivotEstimator& pivot, Totals& totals,
               CornerNoiseModel* model = nullptr) {
  const Mat3 R_IC = rotY(deg2rad(-25.0));
  // The pivot's estimation and watch, and (every other solve) its prior, with a pivot the
  // frame's pose turns about; the rolling-shutter correction of the corners.
  static DetectionSet corrected;
  for (int i = 0; i < solves; ++i) {
    const Frame& f = frames[static_cast<std::size_t>(i) % frames.size()];
    PivotPrior prior;
    prior.p_B = Vec3(0.0, 0.0, 0.1);
    prior.p_C = f.R_CB * prior.p_B + f.t_CB;
    prior.cov = 1e-7 * PoseCovariance::Identity();
    corrected = f.detections;
    totals.corners_moved += correctRollingShutter(K, layout, 0.02, f.R_CB, f.t_CB, prior.p_B,
                                                  Vec3(0.1, -0.1, 0.5), corrected);
    BodyPoseResult result;
    if (solver.solve(K, layout, i % 2 == 0 ? f.detections : corrected,
                     f.with_prediction ? &f.R_CB : nullptr, i % 2 == 0 ? &prior : nullptr,
                     result)) {
      ++totals.ok;
      totals.tags += result.tags_used;
      totals.roll += inertialAttitude(R_IC, result.R_CB).roll;
      totals.pivot_used += result.pivot_used ? 1 : 0;
      totals.weighted += result.weighted ? 1 : 0;
    }
    if (model != nullptr) {  // what the loop does with the fit's residuals
      model->update(result.tag_residuals.data(), result.tag_residual_count);
      model->updateEdgeBias(result.edge_bias_px, result.edge_bias_projection,
                            result.edge_bias_information);
    }
    (void)pivot.addFrame(result);
    TagPoseCandidates candidates;
    if (solveTagPose(K, f.detections.items[0].corners_px, 0.1, candidates))
      totals.tags += candidates.count;
  }
}

constexpr int kSolves = 10000;

}  // namespace

TEST(PoseAlloc, CounterPositiveControl) {
  AllocationScope scope;
  auto p = std::make_unique<double>(1.0);
  keep(p);
  std::vector<int> v(3);
  keep(v);
  EXPECT_GE(scope.allocations(), 2u);
}

TEST(PoseAlloc, TenThousandSolvesAllocateNothing) {
  CameraIntrinsics K;
  K.distortion = {0.1, -0.2, 0.0, 0.0, 0.0};
  const TagLayout layout = sixTagLayout();
  const std::vector<Frame> frames = makeFrames(K, layout, 96);
  BodyPoseSolver solver;
  PivotEstimator pivot;  // its storage is made here, before counting
  Totals totals;
  std::uint64_t allocations = 0;
  {
    AllocationScope scope;
    runFrames(K, layout, frames, kSolves, solver, pivot, totals);
    allocations = scope.allocations();
  }
  std::printf("[ pose alloc ] %d solves (%d ok, %d tags used in all): %llu allocations\n", kSolves,
              totals.ok, totals.tags, static_cast<unsigned long long>(allocations));
  EXPECT_EQ(allocations, 0u);
  EXPECT_GT(totals.ok, kSolves * 9 / 10);  // the solves did real work
  EXPECT_GT(totals.tags, 2 * kSolves);
  EXPECT_GT(totals.pivot_used, kSolves / 4);  // the prior's path ran
  EXPECT_GT(totals.corners_moved, kSolves);
}

// The same with each tag weighed by its class's learnt noise and the edge bias learnt
// ([filter] corner_noise = "per_tag", edge_bias = true): still no heap.
TEST(PoseAlloc, WeightedSolvesWithTheNoiseModelAllocateNothing) {
  CameraIntrinsics K;
  K.distortion = {0.1, -0.2, 0.0, 0.0, 0.0};
  const TagLayout layout = sixTagLayout();
  const std::vector<Frame> frames = makeFrames(K, layout, 96);
  CornerNoiseOptions options;
  options.edge_bias = true;
  CornerNoiseModel model(options);
  BodyPoseSolver solver;
  solver.setNoiseModel(&model);
  PivotEstimator pivot;
  Totals totals;
  std::uint64_t allocations = 0;
  {
    AllocationScope scope;
    runFrames(K, layout, frames, kSolves, solver, pivot, totals, &model);
    allocations = scope.allocations();
  }
  std::printf("[ pose alloc ] %d weighted solves (%d weighted, %d ok): %llu allocations\n", kSolves,
              totals.weighted, totals.ok, static_cast<unsigned long long>(allocations));
  EXPECT_EQ(allocations, 0u);
  EXPECT_GT(totals.weighted, kSolves * 9 / 10);
}

// Positive control for the Eigen check: a dynamic matrix while malloc is forbidden trips
// the (counting) eigen_assert.
TEST(PoseAlloc, EigenNoMallocPositiveControl) {
  const std::uint64_t before = eigen_assert_failures;
  Eigen::internal::set_is_malloc_allowed(false);
  Eigen::MatrixXd m(8, 8);
  Eigen::internal::set_is_malloc_allowed(true);
  m.setOnes();
  keep(m);
  EXPECT_GT(eigen_assert_failures, before);
}

TEST(PoseAlloc, EigenRuntimeNoMallocDuringSolves) {
  CameraIntrinsics K;
  K.distortion = {0.1, -0.2, 0.0, 0.0, 0.0};
  const TagLayout layout = sixTagLayout();
  const std::vector<Frame> frames = makeFrames(K, layout, 96);
  BodyPoseSolver solver;
  PivotEstimator pivot;
  Totals totals;
  const std::uint64_t before = eigen_assert_failures;
  Eigen::internal::set_is_malloc_allowed(false);
  runFrames(K, layout, frames, kSolves, solver, pivot, totals);
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_EQ(eigen_assert_failures, before) << "Eigen allocated (or asserted) in the pose path";
  EXPECT_GT(totals.ok, kSolves * 9 / 10);
}
