// Pose solver cost: solveTagPose per tag, and
// BodyPoseSolver::solve per frame for 1, 4 and 8 tags of 0.1 m at ~1.75 m seen by the
// DESIGN.md camera (1280x720, fx = fy = 920, C920-like distortion), 0.1 px corner noise.
// Frames are prepared beforehand; a benchmark iteration cycles through 64 of them.
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

using namespace tagtruth::core;

namespace {

constexpr int kFrames = 64;

CameraIntrinsics camera() {
  CameraIntrinsics K;
  K.distortion = {0.1, -0.2, 0.0, 0.0, 0.0};
  return K;
}

// Eight tags on the camera-facing side of a testbed (normal -x_B), spread over +-0.25 m
// and +-0.12 m in depth, tilted by up to 25 deg.
TagLayout layout(int tags) {
  const double pos[8][3] = {{0.00, -0.22, -0.10}, {0.12, 0.20, -0.12}, {-0.12, 0.02, 0.12},
                            {0.08, -0.15, 0.15},  {-0.10, 0.16, 0.10}, {0.10, 0.00, -0.18},
                            {-0.06, -0.25, 0.02}, {0.04, 0.25, 0.03}};
  const double tilt_deg[8][2] = {{20, -10}, {-15, 25}, {5, 0},   {-20, -20},
                                 {10, 15},  {0, -25},  {15, 10}, {-10, -15}};
  Mat3 face;
  face.col(0) = Vec3(0.0, 1.0, 0.0);
  face.col(1) = Vec3(0.0, 0.0, -1.0);
  face.col(2) = Vec3(-1.0, 0.0, 0.0);
  TagLayout l;
  for (int i = 0; i < tags; ++i) {
    TagPlacement t;
    t.id = 10 + i;
    t.size_m = 0.1;
    t.R_BT = face * rotX(deg2rad(tilt_deg[i][0])) * rotY(deg2rad(tilt_deg[i][1]));
    t.p_B = Vec3(pos[i][0], pos[i][1], pos[i][2]);
    (void)l.add(t);
  }
  return l;
}

struct Frame {
  DetectionSet detections;
  Mat3 R_CB;
};

std::vector<Frame> frames(const CameraIntrinsics& K, const TagLayout& l) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.1);
  Mat3 nominal;
  nominal << 0, 1, 0, 0, 0, 1, 1, 0, 0;
  std::vector<Frame> out;
  while (out.size() < kFrames) {
    Frame f;
    f.R_CB = nominal * rotationFromEuler321({deg2rad(10.0 * u(rng)), deg2rad(10.0 * u(rng)),
                                             deg2rad(35.0 * u(rng))});
    const Vec3 t_CB(0.1 * u(rng), 0.1 * u(rng), 1.75);
    bool visible = true;
    for (const TagPlacement& tag : l) {
      TagDetection d;
      d.id = tag.id;
      for (int i = 0; i < 4; ++i) {
        Vec2 px = Vec2::Zero();
        visible =
            visible &&
            projectPoint(K, f.R_CB * (tag.R_BT * tagCornerInTag(i, 0.1) + tag.p_B) + t_CB, px);
        d.corners_px[static_cast<std::size_t>(i)] = px + Vec2(noise(rng), noise(rng));
      }
      (void)f.detections.push(d);
    }
    if (visible) out.push_back(f);
  }
  return out;
}

void BM_SolveTagPose(benchmark::State& state) {
  const CameraIntrinsics K = camera();
  const std::vector<Frame> f = frames(K, layout(8));
  std::size_t i = 0;
  for (auto _ : state) {
    const Frame& frame = f[i % f.size()];
    TagPoseCandidates c;
    const bool ok = solveTagPose(K, frame.detections.items[i % 8].corners_px, 0.1, c);
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(c);
    ++i;
  }
  state.SetLabel("per tag");
}
BENCHMARK(BM_SolveTagPose);

void BM_BodyPose(benchmark::State& state) {
  const int tags = static_cast<int>(state.range(0));
  const bool predicted = state.range(1) != 0;
  const CameraIntrinsics K = camera();
  const TagLayout l = layout(tags);
  const std::vector<Frame> f = frames(K, l);
  BodyPoseSolver solver;
  std::size_t i = 0;
  int iterations = 0;
  for (auto _ : state) {
    const Frame& frame = f[i % f.size()];
    BodyPoseResult r;
    const bool ok = solver.solve(K, l, frame.detections, predicted ? &frame.R_CB : nullptr, r);
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(r);
    iterations += r.iterations;
    ++i;
  }
  state.counters["lm_solves"] =
      benchmark::Counter(static_cast<double>(iterations), benchmark::Counter::kAvgIterations);
  state.SetLabel("per frame");
}
BENCHMARK(BM_BodyPose)
    ->ArgNames({"tags", "prediction"})
    ->Args({1, 0})
    ->Args({1, 1})
    ->Args({4, 0})
    ->Args({4, 1})
    ->Args({8, 0})
    ->Args({8, 1});

}  // namespace

BENCHMARK_MAIN();
