// The loop's corners on a rendered scene from another renderer, against the true corners
// its scene.json and truth.csv give (../shared/testdata/independent-scenes: the body turns
// about I's origin; the camera sits at scene.json's camera_position_m). It asks what the
// corners' errors are made of there, as bench_corner_errors does for the simulator's own
// renders: the frames are replayed as `tagtruth replay` does (tracking from the loop's own
// prediction), and each detected tag's four corners are compared with the layout projected
// at the true attitude. The rolling shutter is followed: each corner's row is exposed
// readout_s * (y / h - 0.5) after the frame's time, and the truth is turned by the true body
// rates over that time.
//
// Per tag, the 8-number error is split into its shift (2 modes), its growth about the
// centre (1 mode: every corner out along its diagonal alike) and the rest (5 modes), as
// core/vision/corner_modes.hpp splits the residual. Printed: each class's variance per mode
// against white noise's (a white error puts the same variance in every mode); the frame's
// common shift and common growth (the tags' mean, two or more tags) against what
// independent tags would give; and each class's lag-one correlation from frame to frame.
// With --csv, one row per detected tag: frame, id, mean edge (px), the 8 errors (px).
// A figure harness, not a test: it asserts nothing.
//
//   bench_scene_corners SCENE_DIR [--csv]
#include <Eigen/Core>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "app/system.hpp"
#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "tagtruth/core/geometry/tag_projection.hpp"
#include "tagtruth/core/vision/corner_modes.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"

namespace {

using namespace tagtruth;
using Vec8 = Eigen::Matrix<double, 8, 1>;

struct Truth {
  core::Euler321 attitude;
  core::Vec3 body_rates = core::Vec3::Zero();  // rad/s
};

std::map<std::string, Truth> readTruth(const std::string& path) {
  std::map<std::string, Truth> out;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // frame,t_s,roll_deg,pitch_deg,yaw_deg,p_dps,q_dps,r_dps
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string cell[8];
    for (std::string& c : cell) std::getline(ss, c, ',');
    Truth t;
    t.attitude =
        core::Euler321{core::deg2rad(std::stod(cell[2])), core::deg2rad(std::stod(cell[3])),
                       core::deg2rad(std::stod(cell[4]))};
    t.body_rates = core::Vec3(std::stod(cell[5]), std::stod(cell[6]), std::stod(cell[7])) *
                   (core::kPi / 180.0);
    out[cell[0]] = t;
  }
  return out;
}

struct Detected {
  std::string frame;
  core::TagDetection tag;
};

class Collect final : public firmware::FrameObserver {
 public:
  void onFrame(const hal::Frame& frame, const core::DetectionSet& detections,
               const core::BodyPoseResult& /*pose*/,
               const core::AttitudeSample& /*sample*/) override {
    ++frames;
    for (const core::TagDetection& d : detections)
      seen.push_back({frame.name != nullptr ? frame.name : "", d});
  }
  std::vector<Detected> seen;
  int frames = 0;
};

// The unit modes of one tag's corner error at its true corners: columns 0-1 the shift,
// 2 the growth, 3-7 the rest (orthonormal, spanning the 8 numbers).
Eigen::Matrix<double, 8, 8> modes(const std::array<core::Vec2, 4>& c) {
  core::Vec2 centre = core::Vec2::Zero();
  for (const core::Vec2& p : c) centre += 0.25 * p;
  Eigen::Matrix<double, 8, 3> A = Eigen::Matrix<double, 8, 3>::Zero();
  for (int i = 0; i < 4; ++i) {
    A(2 * i, 0) = 1.0;
    A(2 * i + 1, 1) = 1.0;
    A.block<2, 1>(2 * i, 2) = c[static_cast<std::size_t>(i)] - centre;
  }
  Eigen::Matrix<double, 8, 8> Q = Eigen::Matrix<double, 8, 8>::Zero();
  // Gram-Schmidt over A then the unit vectors, keeping 8 independent columns.
  int k = 0;
  for (int j = 0; j < 3 + 8 && k < 8; ++j) {
    Vec8 v = j < 3 ? Vec8(A.col(j)) : Vec8(Vec8::Unit(j - 3));
    for (int i = 0; i < k; ++i) v -= Q.col(i).dot(v) * Q.col(i);
    if (v.norm() < 1e-6) continue;
    Q.col(k++) = v.normalized();
  }
  return Q;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: bench_scene_corners SCENE_DIR [--csv]\n");
    return 2;
  }
  const std::string dir = argv[1];
  const bool csv = argc > 2 && std::strcmp(argv[2], "--csv") == 0;
  std::string error;
  firmware::Config config;
  if (!firmware::loadConfig(dir + "/config.toml", config, error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 1;
  }
  std::ifstream scene_file(dir + "/scene.json");
  if (!scene_file) {
    std::fprintf(stderr, "%s/scene.json: cannot read it (the scene's truth geometry)\n",
                 dir.c_str());
    return 1;
  }
  const nlohmann::json scene = nlohmann::json::parse(scene_file);
  core::Mat3 R_IC;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R_IC(r, c) = scene.at("R_inertial_camera")[r][c].get<double>();
  core::Vec3 p_I_camera;
  for (int r = 0; r < 3; ++r) p_I_camera(r) = scene.at("camera_position_m")[r].get<double>();
  const double readout_s = scene.value("readout_s", 0.0);
  const std::map<std::string, Truth> truth = readTruth(dir + "/truth.csv");

  firmware::RunSetup setup;
  setup.realtime = false;
  setup.replay_directory = dir;
  firmware::PipelineParts parts;
  std::string banner;
  if (!firmware::makePipelineParts(config, setup, parts, banner, error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 1;
  }
  const core::CameraIntrinsics K = parts.intrinsics;
  const core::TagLayout layout = parts.layout;
  platform::SystemClock clock;
  std::unique_ptr<firmware::Pipeline> p =
      firmware::Pipeline::create(std::move(parts), clock, error);
  if (!p || !p->start(error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 1;
  }
  p->setLog(nullptr);
  Collect collect;
  p->addObserver(&collect);
  // What the loop's pool of corner residuals says of each class (px^2), averaged over the
  // frames after the first second.
  double pooled[core::kCornerModes] = {0, 0, 0, 0};
  double pooled_white = 0.0;
  double class_dof[core::kCornerModes] = {0, 0, 0, 0}, class_rss[core::kCornerModes] = {0, 0, 0, 0};
  int pooled_frames = 0;
  for (int frame = 0;; ++frame) {
    const firmware::StepResult r = p->step(1000);
    if (r == firmware::StepResult::kEndOfStream || r == firmware::StepResult::kError) break;
    if (r != firmware::StepResult::kFrame || frame < 30 || p->cornerModes().whiteVariance() <= 0.0)
      continue;
    for (int m = 0; m < core::kCornerModes; ++m) pooled[m] += p->cornerModes().variance(m);
    pooled_white += p->cornerModes().whiteVariance();
    if (const core::CornerModeFit& fit = p->lastPose().modes; fit.valid)
      for (int m = 0; m < core::kCornerModes; ++m) {
        class_dof[m] += fit.coupling.row(m).sum();
        class_rss[m] += fit.rss_px2[static_cast<std::size_t>(m)];
      }
    ++pooled_frames;
  }
  p->stop();

  // Each class's energy (sum of squared mode coefficients) and mode count; per frame the
  // tags' shift and growth coefficients, for the common parts and the lag-one products.
  double energy[3] = {0, 0, 0}, count[3] = {0, 0, 0};
  const core::Vec3 t_CB = -(R_IC.transpose() * p_I_camera);
  std::map<std::string, std::vector<std::pair<int, Vec8>>> by_frame;  // frame -> (id, coeffs)
  if (csv) std::printf("frame,id,edge_px,e0x,e0y,e1x,e1y,e2x,e2y,e3x,e3y\n");
  for (const Detected& d : collect.seen) {
    const auto t = truth.find(d.frame);
    const core::TagPlacement* tag = layout.find(d.tag.id);
    if (t == truth.end() || tag == nullptr) continue;
    const core::Mat3 R_CB0 = R_IC.transpose() * core::rotationFromEuler321(t->second.attitude);
    core::ProjectedTag at;
    if (!core::projectTag(K, *tag, R_CB0, t_CB, at)) continue;
    std::array<core::Vec2, 4> true_px = at.corners_px;
    if (readout_s > 0.0) {
      for (std::size_t i = 0; i < 4; ++i) {
        const double dt = readout_s * (at.corners_px[i].y() / K.height - 0.5);
        const core::Mat3 R_CB = R_CB0 * core::expSO3(t->second.body_rates * dt);
        core::ProjectedTag row;
        if (core::projectTag(K, *tag, R_CB, t_CB, row)) true_px[i] = row.corners_px[i];
      }
    }
    Vec8 e;
    double edge = 0.0;
    for (std::size_t i = 0; i < 4; ++i) {
      e.segment<2>(static_cast<Eigen::Index>(2 * i)) = d.tag.corners_px[i] - true_px[i];
      edge += 0.25 * (true_px[(i + 1) % 4] - true_px[i]).norm();
    }
    if (e.norm() > 5.0) continue;  // a wrong match, not a corner error
    const Vec8 c = modes(true_px).transpose() * e;
    energy[0] += c.head<2>().squaredNorm();
    energy[1] += c(2) * c(2);
    energy[2] += c.tail<5>().squaredNorm();
    count[0] += 2;
    count[1] += 1;
    count[2] += 5;
    by_frame[d.frame].push_back({d.tag.id, c});
    if (csv)
      std::printf("%s,%d,%.3f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f\n", d.frame.c_str(), d.tag.id,
                  edge, e(0), e(1), e(2), e(3), e(4), e(5), e(6), e(7));
  }
  if (csv) return 0;
  const double white = (energy[0] + energy[1] + energy[2]) / (count[0] + count[1] + count[2]);
  std::printf("%s: %d frames, %zu tags detected\n", dir.c_str(), collect.frames,
              collect.seen.size());
  std::printf("corner error RMS %.3f px per coordinate\n", std::sqrt(white));
  const char* names[3] = {"shift", "growth", "rest"};
  for (int m = 0; m < 3; ++m)
    std::printf("  %-6s variance per mode %.5f px^2 (%.2f x white's)\n", names[m],
                energy[m] / count[m], energy[m] / count[m] / white);
  if (pooled_frames > 0)
    std::printf(
        "  the loop's pooled residual variances (px^2): common shift %.5f, tag shift %.5f, "
        "growth %.5f, rest %.5f (white %.5f)\n",
        pooled[core::kModeCommonShift] / pooled_frames, pooled[core::kModeTagShift] / pooled_frames,
        pooled[core::kModeGrowth] / pooled_frames, pooled[core::kModeRest] / pooled_frames,
        pooled_white / pooled_frames);
  if (pooled_frames > 0)
    std::printf(
        "  per frame, each class's residual degrees of freedom and energy (px^2): common shift "
        "%.2f %.4f, tag shift %.2f %.4f, growth %.2f %.4f, rest %.2f %.4f\n",
        class_dof[0] / pooled_frames, class_rss[0] / pooled_frames, class_dof[1] / pooled_frames,
        class_rss[1] / pooled_frames, class_dof[2] / pooled_frames, class_rss[2] / pooled_frames,
        class_dof[3] / pooled_frames, class_rss[3] / pooled_frames);
  // The frame's common shift and growth over its tags against the tags' own: independent
  // tags give a common variance of own / n.
  double common_sq[3] = {0, 0, 0}, own_sq[3] = {0, 0, 0}, expect[3] = {0, 0, 0};
  int frames_multi = 0;
  for (const auto& [name, tags] : by_frame) {
    if (tags.size() < 2) continue;
    ++frames_multi;
    const double n = static_cast<double>(tags.size());
    Eigen::Vector3d mean = Eigen::Vector3d::Zero(), sq = Eigen::Vector3d::Zero();
    for (const auto& [id, c] : tags) {
      const Eigen::Vector3d v(c(0), c(1), c(2));
      mean += v / n;
      sq += v.cwiseProduct(v) / n;
    }
    for (int k = 0; k < 3; ++k) {
      common_sq[k] += mean(k) * mean(k);
      own_sq[k] += sq(k);
      expect[k] += sq(k) / n;
    }
  }
  if (frames_multi > 0)
    std::printf(
        "  over %d frames with two or more tags, the tags' mean (common) against independent "
        "tags': shift x %.2f, shift y %.2f, growth %.2f (1: independent; n tags: all alike)\n",
        frames_multi, common_sq[0] / expect[0], common_sq[1] / expect[1], common_sq[2] / expect[2]);
  // Lag-one correlation of each tag's shift and growth between consecutive frames.
  std::map<int, Vec8> last;
  std::string last_frame;
  double lag_prod[3] = {0, 0, 0}, lag_sq[3] = {0, 0, 0};
  for (const auto& [name, tags] : by_frame) {
    std::map<int, Vec8> now;
    for (const auto& [id, c] : tags) now[id] = c;
    for (const auto& [id, c] : now) {
      const auto prev = last.find(id);
      if (prev == last.end()) continue;
      for (int k = 0; k < 3; ++k) {
        lag_prod[k] += c(k) * prev->second(k);
        lag_sq[k] += 0.5 * (c(k) * c(k) + prev->second(k) * prev->second(k));
      }
    }
    last = now;
  }
  std::printf("  lag-one correlation frame to frame: shift x %.2f, shift y %.2f, growth %.2f\n",
              lag_prod[0] / lag_sq[0], lag_prod[1] / lag_sq[1], lag_prod[2] / lag_sq[2]);
  return 0;
}
