#include "tagtruth/core/vision/body_pose.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>

namespace tagtruth::core {

namespace {

// (Names here differ from tag_pose.cpp's: tests/alloc compiles both into one unit.)
constexpr double kNoCost = std::numeric_limits<double>::infinity();

bool idIsUnique(const DetectionSet& detections, int id) {
  int seen = 0;
  for (const TagDetection& d : detections)
    if (d.id == id) ++seen;
  return seen == 1;
}

}  // namespace

BodyPoseSolver::BodyPoseSolver(const BodyPoseOptions& options) : options_(options) {}

int BodyPoseSolver::packActiveCorners() {
  int n = 0;
  for (int k = 0; k < tag_count_; ++k) {
    const Tag& tag = tags_[static_cast<std::size_t>(k)];
    if (!tag.active) continue;
    for (std::size_t i = 0; i < 4; ++i) {
      points_[static_cast<std::size_t>(n)] = tag.corners_B[i];
      observed_[static_cast<std::size_t>(n)] = tag.corners_px[i];
      weights_[static_cast<std::size_t>(n)] = tag.weight;
      ++n;
    }
  }
  return n;
}

double BodyPoseSolver::tagRmsPx(const CameraIntrinsics& K, int tag, const Mat3& R_CB,
                                const Vec3& t_CB) const {
  const Tag& t = tags_[static_cast<std::size_t>(tag)];
  const double cost =
      reprojectionCost(K, t.corners_B.data(), t.corners_px.data(), 4, 0.0, R_CB, t_CB);
  return std::sqrt(cost / 4.0);
}

int BodyPoseSolver::scoreHypotheses(const CameraIntrinsics& K, int n) {
  // Consistency across tags: each hypothesis is judged by all active tags' corners.
  int best = -1;
  for (int h = 0; h < hypothesis_count_; ++h) {
    Hypothesis& hyp = hypotheses_[static_cast<std::size_t>(h)];
    hyp.cost = kNoCost;
    if (!tags_[static_cast<std::size_t>(hyp.tag)].active) continue;
    hyp.cost = reprojectionCost(K, points_.data(), observed_.data(), n, options_.huber_px, hyp.R_CB,
                                hyp.t_CB);
    if (std::isfinite(hyp.cost) &&
        (best < 0 || hyp.cost < hypotheses_[static_cast<std::size_t>(best)].cost))
      best = h;
  }
  return best;
}

int BodyPoseSolver::findCompetitor(double band_cost, const Mat3& R_CB) const {
  int competitor = -1;
  for (int h = 0; h < hypothesis_count_; ++h) {
    const Hypothesis& hyp = hypotheses_[static_cast<std::size_t>(h)];
    if (!(hyp.cost <= band_cost)) continue;
    if (competitor >= 0 && !(hyp.cost < hypotheses_[static_cast<std::size_t>(competitor)].cost))
      continue;
    if (rotationAngleBetween(R_CB, hyp.R_CB) > options_.distinct_attitude_rad) competitor = h;
  }
  return competitor;
}

bool BodyPoseSolver::solve(const CameraIntrinsics& K, const TagLayout& layout,
                           const DetectionSet& detections, const Mat3* predicted_R_CB,
                           BodyPoseResult& out) {
  return solve(K, layout, detections, predicted_R_CB, nullptr, out);
}

void BodyPoseSolver::applyPivot(const CameraIntrinsics& K, int n, const PivotPrior& pivot,
                                Mat3& R_CB, Vec3& t_CB, BodyPoseResult& out) {
  if (!out.has_pose_cov) return;
  // Corner noise: the prior's figure, or the fit's residual per degree of freedom when
  // there are enough corners to tell and it says worse (2n coordinates, 6 parameters).
  // Weighed (a noise model given), the residual is that of a corner of weight 1.
  const double* weights = out.weighted ? cornerWeights() : nullptr;
  double sigma_px = pivot.corner_sigma_px;
  if (n >= 8) {
    const double rms = std::sqrt(
        reprojectionCost(K, points_.data(), observed_.data(), n, 0.0, R_CB, t_CB, weights) / n);
    sigma_px = std::max(sigma_px, rms * std::sqrt(n / (2.0 * n - 6.0)));
  }
  out.corner_sigma_px = sigma_px;
  const PoseCovariance pose_cov = (sigma_px * sigma_px) * out.pose_cov_per_px2;
  double nis = 0.0;
  if (!pivotNis(pivot, R_CB, t_CB, pose_cov, nis)) return;
  out.pivot_checked = true;
  out.pivot_nis = nis;
  out.pivot_consistent = nis <= pivot.gate_nis;
  if (!out.pivot_consistent) return;
  const bool rotation_only = pivotPriorIsTight(pivot, R_CB, pose_cov);
  Mat3 R = R_CB;
  Vec3 t = t_CB;
  const int solves =
      refinePoseWithPivot(K, points_.data(), observed_.data(), n, options_.huber_px,
                          options_.max_iterations, pivot, sigma_px, rotation_only, R, t, weights);
  if (solves < 0) return;
  out.iterations += solves;
  R_CB = R;
  t_CB = t;
  out.pivot_used = true;
  out.pivot_rotation_only = rotation_only;
}

bool BodyPoseSolver::solve(const CameraIntrinsics& K, const TagLayout& layout,
                           const DetectionSet& detections, const Mat3* predicted_R_CB,
                           const PivotPrior* pivot, BodyPoseResult& out) {
  out = BodyPoseResult{};
  tag_count_ = 0;
  hypothesis_count_ = 0;

  // Hypotheses from every tag of the layout, each from its own corners alone.
  for (const TagDetection& d : detections) {
    const TagPlacement* placement = layout.find(d.id);
    if (placement == nullptr || !idIsUnique(detections, d.id)) continue;
    if (tag_count_ >= static_cast<int>(kMaxTags)) break;
    // The edge bias (a noise model given): every edge seen moved outward by b px, so the
    // corners by b times their miter vectors.
    std::array<Vec2, 4> corners = d.corners_px;
    std::array<Vec2, 4> grow{};
    (void)tagGrowMode(d.corners_px, grow);
    if (noise_model_ != nullptr) {
      const double b = noise_model_->edgeBias();
      for (std::size_t i = 0; i < 4; ++i) corners[i] -= b * grow[i];
      out.edge_bias_px = b;
    }
    TagPoseCandidates candidates;
    if (!solveTagPose(K, corners, placement->size_m, candidates) ||
        candidates.candidates[0].reprojection_rms_px > options_.max_tag_rms_px) {
      ++out.tags_dropped;  // not a square in front of the camera: misdetected or blurred
      continue;
    }
    Tag& tag = tags_[static_cast<std::size_t>(tag_count_)];
    tag.id = d.id;
    tag.active = true;
    tag.corners_px = corners;
    tag.grow = grow;
    tag.noise_class = CornerNoiseModel::classOf(d.corners_px);
    tag.weight = noise_model_ != nullptr ? noise_model_->weight(tag.noise_class) : 1.0;
    tag.centre_B = placement->p_B;
    tag.normal_B = placement->R_BT.col(2);
    for (std::size_t i = 0; i < 4; ++i) {
      tag.corners_B[i] = placement->p_B;
      tag.corners_B[i].noalias() +=
          placement->R_BT * tagCornerInTag(static_cast<int>(i), placement->size_m);
    }
    for (int c = 0; c < candidates.count; ++c) {
      const TagPoseCandidate& cand = candidates.candidates[static_cast<std::size_t>(c)];
      if (cand.reprojection_rms_px > options_.max_tag_rms_px) continue;
      Hypothesis& hyp = hypotheses_[static_cast<std::size_t>(hypothesis_count_++)];
      hyp.tag = tag_count_;
      // R_CB = R_CT R_TB, t_CB = t_CT - R_CB p_B (p_B: the tag centre in B).
      hyp.R_CB.noalias() = cand.R_CT * placement->R_BT.transpose();
      hyp.t_CB = cand.t_CT;
      hyp.t_CB.noalias() -= hyp.R_CB * placement->p_B;
    }
    ++tag_count_;
  }

  PoseRefineOptions refine;
  refine.max_iterations = options_.max_iterations;
  refine.huber_px = options_.huber_px;
  // Seed and joint fit (pose A).
  int active = tag_count_;
  int n = 0;
  Mat3 R_CB;
  Vec3 t_CB;
  bool fitted = false;
  while (active > 0 && !fitted) {
    n = packActiveCorners();
    const int seed = scoreHypotheses(K, n);
    if (seed < 0) break;
    R_CB = hypotheses_[static_cast<std::size_t>(seed)].R_CB;
    t_CB = hypotheses_[static_cast<std::size_t>(seed)].t_CB;
    const int solves = refinePose(K, points_.data(), observed_.data(), n, refine, R_CB, t_CB);
    if (solves < 0) break;
    out.iterations += solves;
    fitted = true;

    // Tags that disagree with the fit. Huber bounds an outlier's pull but does not ignore
    // it: a tag misplaced by ~10 px can drag the fit into a compromise where every tag is
    // off by a pixel or two, the worst of them possibly a good one. So with three tags or
    // more, each is left out in turn and the one that the best of those refits leaves
    // beyond max_tag_rms_px is the culprit. With fewer, the worst tag goes when it is
    // beyond max_tag_rms_px, and the seed is chosen again without it.
    while (true) {
      const int worst = worstTag(K, R_CB, t_CB);
      const double worst_rms = tagRmsPx(K, worst, R_CB, t_CB);
      if (!(worst_rms > options_.consistency_px)) break;
      if (active >= 3) {
        Mat3 R_best = R_CB;
        Vec3 t_best = t_CB;
        const int culprit = leaveOneOut(K, refine, R_best, t_best, out.iterations);
        if (culprit >= 0 && tagRmsPx(K, culprit, R_best, t_best) > options_.max_tag_rms_px) {
          tags_[static_cast<std::size_t>(culprit)].active = false;
          ++out.tags_dropped;
          --active;
          R_CB = R_best;
          t_CB = t_best;
          continue;
        }
      }
      if (worst_rms > options_.max_tag_rms_px) {
        tags_[static_cast<std::size_t>(worst)].active = false;
        ++out.tags_dropped;
        --active;
        fitted = false;  // seed again from the remaining tags
      }
      break;
    }
  }
  if (!fitted) return false;
  if (options_.max_view_rad > 0.0 || options_.min_width_px > 0.0)
    active -= dropOblique(K, refine, R_CB, t_CB, out);
  n = packActiveCorners();
  // The tag set may have changed: every hypothesis is re-scored on it.
  (void)scoreHypotheses(K, n);

  // Is there a second explanation of the image, as good as this one (pose A)?
  const double cost_A =
      reprojectionCost(K, points_.data(), observed_.data(), n, options_.huber_px, R_CB, t_CB);
  const double band_rms = std::sqrt(cost_A / n) + options_.ambiguity_margin_px;
  const double band_cost = band_rms * band_rms * n;
  const int competitor = findCompetitor(band_cost, R_CB);
  if (competitor >= 0) {
    const Hypothesis& alt = hypotheses_[static_cast<std::size_t>(competitor)];
    Mat3 R_B = alt.R_CB;
    Vec3 t_B = alt.t_CB;
    const int solves = refinePose(K, points_.data(), observed_.data(), n, refine, R_B, t_B);
    out.iterations += solves > 0 ? solves : 0;
    const double cost_B = solves < 0 ? kNoCost
                                     : reprojectionCost(K, points_.data(), observed_.data(), n,
                                                        options_.huber_px, R_B, t_B);
    const bool distinct_minimum =
        rotationAngleBetween(R_B, R_CB) > options_.distinct_attitude_rad && cost_B <= band_cost;
    bool take_B = false;
    if (distinct_minimum) {
      out.ambiguous = true;
      take_B = predicted_R_CB != nullptr ? rotationAngleBetween(*predicted_R_CB, R_B) <
                                               rotationAngleBetween(*predicted_R_CB, R_CB)
                                         : cost_B < cost_A;
    } else if (active == 1) {
      // A lone tag's mirrored candidate, no minimum under this noise: still a rival.
      out.ambiguous = true;
      R_B = alt.R_CB;
      t_B = alt.t_CB;
      take_B = predicted_R_CB != nullptr && rotationAngleBetween(*predicted_R_CB, R_B) <
                                                rotationAngleBetween(*predicted_R_CB, R_CB);
      out.unrefined = take_B;
    }
    out.used_prediction = out.ambiguous && predicted_R_CB != nullptr;
    // B must pass the same per-tag test as A did.
    if (take_B && tagRmsPx(K, worstTag(K, R_B, t_B), R_B, t_B) <= options_.max_tag_rms_px) {
      R_CB = R_B;
      t_CB = t_B;
    } else {
      out.unrefined = false;
    }
  }
  if (options_.seed_from_prediction && !out.ambiguous && predicted_R_CB != nullptr &&
      rotationAngleBetween(*predicted_R_CB, R_CB) > options_.distinct_attitude_rad) {
    // The prediction as one more seed: a minimum no tag's candidates hold.
    Mat3 R_P = *predicted_R_CB;
    Vec3 t_P = t_CB;
    const int solves = refinePose(K, points_.data(), observed_.data(), n, refine, R_P, t_P);
    if (solves >= 0) {
      out.iterations += solves;
      const double cost_P =
          reprojectionCost(K, points_.data(), observed_.data(), n, options_.huber_px, R_P, t_P);
      if (cost_P <= band_cost && rotationAngleBetween(R_P, R_CB) > options_.distinct_attitude_rad &&
          rotationAngleBetween(*predicted_R_CB, R_P) <
              rotationAngleBetween(*predicted_R_CB, R_CB) &&
          tagRmsPx(K, worstTag(K, R_P, t_P), R_P, t_P) <= options_.max_tag_rms_px) {
        out.ambiguous = true;
        out.used_prediction = true;
        R_CB = R_P;
        t_CB = t_P;
      }
    }
  }

  // The image-only pose the pivot is learnt and watched from: every corner alike, as the
  // choices above (their thresholds are in pixels).
  out.R_CB_image = R_CB;
  out.t_CB_image = t_CB;
  out.has_pose_cov = poseCovariance(K, points_.data(), n, R_CB, t_CB, out.pose_cov_per_px2);
  // The pose reported, weighed by the tags' noise (a noise model given).
  const double* weights = cornerWeights();
  PoseCovariance weighted_cov = out.pose_cov_per_px2;
  if (weights != nullptr && out.has_pose_cov) {
    PoseRefineOptions weighed = refine;
    weighed.weights = weights;
    Mat3 R = R_CB;
    Vec3 t = t_CB;
    const int solves = refinePose(K, points_.data(), observed_.data(), n, weighed, R, t);
    if (solves >= 0 && poseCovariance(K, points_.data(), n, R, t, weighted_cov, weights)) {
      out.iterations += solves;
      R_CB = R;
      t_CB = t;
      out.weighted = true;
    } else {
      weighted_cov = out.pose_cov_per_px2;
    }
  }
  const double* fit_weights = out.weighted ? weights : nullptr;
  if (out.has_pose_cov) noteTagResiduals(K, n, R_CB, t_CB, weighted_cov, out);
  if (pivot != nullptr) applyPivot(K, n, *pivot, R_CB, t_CB, out);

  const double cost = reprojectionCost(K, points_.data(), observed_.data(), n, 0.0, R_CB, t_CB);
  out.R_CB = R_CB;
  out.t_CB = t_CB;
  out.reprojection_rms_px = std::sqrt(cost / n);
  for (int k = 0; k < tag_count_; ++k) {
    const Tag& tag = tags_[static_cast<std::size_t>(k)];
    if (tag.active) out.used_ids[out.tags_used++] = tag.id;
  }
  out.corners_used = static_cast<std::uint16_t>(n);
  PoseCovariance fit_map;
  bool have_map = false;
  if (fit_weights == nullptr) {
    have_map = poseCovariance(K, points_.data(), n, R_CB, t_CB, fit_map);
    out.has_covariance = have_map;
    if (have_map) out.rotation_cov_per_px2 = fit_map.topLeftCorner<3, 3>();
  } else {
    out.has_covariance = poseRotationCovariance(K, points_.data(), n, R_CB, t_CB,
                                                out.rotation_cov_per_px2, fit_weights);
  }
  if (out.pivot_used) {
    out.has_covariance = pivotRotationCovariance(
        K, points_.data(), n, R_CB, t_CB, *pivot, out.corner_sigma_px, out.pivot_rotation_only,
        out.rotation_cov_per_px2, &out.systematic_rotation_cov, fit_weights, &fit_map);
    have_map = out.has_covariance && fit_weights == nullptr;
  }
  if (have_map) noteModes(K, n, R_CB, t_CB, fit_map, out);
  out.ok = std::isfinite(out.reprojection_rms_px);
  return out.ok;
}

void BodyPoseSolver::noteModes(const CameraIntrinsics& K, int n, const Mat3& R_CB, const Vec3& t_CB,
                               const PoseCovariance& fit_map, BodyPoseResult& out) const {
  // corner_modes.hpp: each tag's 8 coordinates as its shift (2 unit modes), its growth
  // orthogonal to the shift (1) and the rest (5); the tags' shifts then split into the
  // frame's common shift (their sum over sqrt(tags)) and the tags' own.
  using Vec8 = Eigen::Matrix<double, 8, 1>;
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  std::array<PoseCovariance, kCornerModes> M;
  for (PoseCovariance& m : M) m.setZero();
  std::array<double, kCornerModes> q{};
  std::array<double, kCornerModes> count{};
  Vec6 common_x = Vec6::Zero(), common_y = Vec6::Zero();
  double common_rx = 0.0, common_ry = 0.0;
  PoseCovariance all = PoseCovariance::Zero();
  double rss = 0.0;
  int tags = 0;
  int p = 0;
  for (int k = 0; k < tag_count_ && p + 4 <= n; ++k) {
    const Tag& tag = tags_[static_cast<std::size_t>(k)];
    if (!tag.active) continue;
    Eigen::Matrix<double, 8, 6> J;
    Vec8 r;
    Vec8 ux = Vec8::Zero(), uy = Vec8::Zero(), ug;
    for (int i = 0; i < 4; ++i, ++p) {
      Vec2 px;
      Mat26 Ji;
      if (!posePointJacobian(K, R_CB, t_CB, points_[static_cast<std::size_t>(p)], px, Ji)) return;
      J.middleRows<2>(2 * i) = Ji;
      r.segment<2>(2 * i) = observed_[static_cast<std::size_t>(p)] - px;
      ux(2 * i) = 0.5;
      uy(2 * i + 1) = 0.5;
      ug.segment<2>(2 * i) = tag.grow[static_cast<std::size_t>(i)];
    }
    ug -= ux.dot(ug) * ux + uy.dot(ug) * uy;
    const double grow_norm = ug.norm();
    const Vec6 ax = J.transpose() * ux, ay = J.transpose() * uy;
    M[kModeTagShift].noalias() += ax * ax.transpose() + ay * ay.transpose();
    q[kModeTagShift] += ux.dot(r) * ux.dot(r) + uy.dot(r) * uy.dot(r);
    count[kModeTagShift] += 2.0;
    common_x += ax;
    common_y += ay;
    common_rx += ux.dot(r);
    common_ry += uy.dot(r);
    if (grow_norm > 1e-9) {  // a degenerate quadrilateral's growth stays in the rest
      ug /= grow_norm;
      const Vec6 ag = J.transpose() * ug;
      M[kModeGrowth].noalias() += ag * ag.transpose();
      q[kModeGrowth] += ug.dot(r) * ug.dot(r);
      count[kModeGrowth] += 1.0;
    }
    all.noalias() += J.transpose() * J;
    rss += r.squaredNorm();
    ++tags;
  }
  if (tags == 0) return;
  const double inv_tags = 1.0 / tags;
  M[kModeCommonShift] =
      inv_tags * (common_x * common_x.transpose() + common_y * common_y.transpose());
  q[kModeCommonShift] = inv_tags * (common_rx * common_rx + common_ry * common_ry);
  count[kModeCommonShift] = 2.0;
  M[kModeTagShift] -= M[kModeCommonShift];
  q[kModeTagShift] -= q[kModeCommonShift];
  count[kModeTagShift] -= 2.0;
  M[kModeRest] = all - M[kModeCommonShift] - M[kModeTagShift] - M[kModeGrowth];
  q[kModeRest] = rss - q[kModeCommonShift] - q[kModeTagShift] - q[kModeGrowth];
  count[kModeRest] =
      8.0 * tags - count[kModeCommonShift] - count[kModeTagShift] - count[kModeGrowth];
  // E[q_m] = sum_m' A_mm' v_m', A_mm' = [m = m'] (N_m - 2 tr(X M_m)) + tr(X M_m X M_m').
  std::array<PoseCovariance, kCornerModes> XM;
  for (std::size_t m = 0; m < static_cast<std::size_t>(kCornerModes); ++m) {
    XM[m].noalias() = fit_map * M[m];
    out.modes.rss_px2[m] = std::max(0.0, q[m]);
    const Mat3 c = (XM[m] * fit_map).topLeftCorner<3, 3>();
    out.modes.rotation_cov_per_px2[m] = 0.5 * (c + c.transpose());
  }
  for (int m = 0; m < kCornerModes; ++m) {
    const auto um = static_cast<std::size_t>(m);
    for (int j = 0; j < kCornerModes; ++j)
      out.modes.coupling(m, j) = (XM[um] * XM[static_cast<std::size_t>(j)]).trace();
    out.modes.coupling(m, m) += count[um] - 2.0 * XM[um].trace();
  }
  out.modes.valid = true;
}

void BodyPoseSolver::noteTagResiduals(const CameraIntrinsics& K, int n, const Mat3& R_CB,
                                      const Vec3& t_CB, const PoseCovariance& cov,
                                      BodyPoseResult& out) const {
  out.tag_residual_count = 0;
  out.edge_bias_projection = 0.0;
  out.edge_bias_information = 0.0;
  // The residual along the tags' grow modes G, less what the pose absorbs of them:
  // projection G^T W r, information G^T W G - (J^T W G)^T cov (J^T W G).
  Eigen::Matrix<double, 6, 1> JWG = Eigen::Matrix<double, 6, 1>::Zero();
  double GWG = 0.0;
  double GWr = 0.0;
  int p = 0;
  for (int k = 0; k < tag_count_ && p + 4 <= n; ++k) {
    const Tag& tag = tags_[static_cast<std::size_t>(k)];
    if (!tag.active) continue;
    // Leverage: the tag's share of the fit, w tr(J_k cov J_k^T); over all tags it sums to 6.
    double rss = 0.0;
    double leverage = 0.0;
    bool ok = true;
    for (int i = 0; i < 4; ++i, ++p) {
      Vec2 px;
      Mat26 J;
      if (!posePointJacobian(K, R_CB, t_CB, points_[static_cast<std::size_t>(p)], px, J)) {
        ok = false;
        continue;
      }
      const Vec2 r = observed_[static_cast<std::size_t>(p)] - px;
      rss += r.squaredNorm();
      leverage += (J * cov * J.transpose()).trace();
      const Vec2& g = tag.grow[static_cast<std::size_t>(i)];
      const double w = out.weighted ? tag.weight : 1.0;
      JWG.noalias() += w * (J.transpose() * g);
      GWG += w * g.squaredNorm();
      GWr += w * g.dot(r);
    }
    const double weight = out.weighted ? tag.weight : 1.0;
    if (!ok) continue;
    TagResidual& r = out.tag_residuals[out.tag_residual_count++];
    r.noise_class = tag.noise_class;
    r.rss_px2 = rss;
    r.dof = std::max(0.0, 8.0 - weight * leverage);
    r.weight = weight;
  }
  const double information = GWG - JWG.dot(cov * JWG);
  // A lone tag's grow mode is its depth: no information (rounding aside).
  if (information > 1e-6 * GWG && std::isfinite(information)) {
    out.edge_bias_projection = GWr;
    out.edge_bias_information = information;
  }
}

double quadWidthPx(const std::array<Vec2, 4>& c) {
  double area2 = 0.0, longest = 0.0;
  for (int i = 0; i < 4; ++i) {
    const Vec2& a = c[static_cast<std::size_t>(i)];
    const Vec2& b = c[static_cast<std::size_t>((i + 1) % 4)];
    area2 += a.x() * b.y() - b.x() * a.y();
    longest = std::max(longest, (b - a).norm());
  }
  return longest > 0.0 ? 0.5 * std::abs(area2) / longest : 0.0;
}

int BodyPoseSolver::dropOblique(const CameraIntrinsics& K, const PoseRefineOptions& refine,
                                Mat3& R_CB, Vec3& t_CB, BodyPoseResult& out) {
  // A tag faces the camera at angle a when -n_C . c_C / |c_C| = cos(a) (as projectTag).
  const double min_facing = options_.max_view_rad > 0.0 ? std::cos(options_.max_view_rad) : -1.0;
  std::uint32_t oblique = 0;
  int within = 0;
  for (int k = 0; k < tag_count_; ++k) {
    const Tag& tag = tags_[static_cast<std::size_t>(k)];
    if (!tag.active) continue;
    const Vec3 centre_C = R_CB * tag.centre_B + t_CB;
    const double distance = centre_C.norm();
    const double facing = distance > 0.0 ? -(R_CB * tag.normal_B).dot(centre_C) / distance : 0.0;
    if (facing < min_facing || quadWidthPx(tag.corners_px) < options_.min_width_px)
      oblique |= 1u << static_cast<unsigned>(k);
    else
      ++within;
  }
  if (oblique == 0 || within == 0) return 0;
  for (int k = 0; k < tag_count_; ++k)
    if ((oblique >> static_cast<unsigned>(k)) & 1u)
      tags_[static_cast<std::size_t>(k)].active = false;
  const int n = packActiveCorners();
  Mat3 R = R_CB;
  Vec3 t = t_CB;
  const int solves = refinePose(K, points_.data(), observed_.data(), n, refine, R, t);
  if (solves < 0) {  // keep the fit with every tag
    for (int k = 0; k < tag_count_; ++k)
      if ((oblique >> static_cast<unsigned>(k)) & 1u)
        tags_[static_cast<std::size_t>(k)].active = true;
    return 0;
  }
  out.iterations += solves;
  out.tags_oblique = static_cast<std::uint16_t>(std::popcount(oblique));
  R_CB = R;
  t_CB = t;
  return out.tags_oblique;
}

int BodyPoseSolver::leaveOneOut(const CameraIntrinsics& K, const PoseRefineOptions& refine,
                                Mat3& R_CB, Vec3& t_CB, int& iterations) {
  int culprit = -1;
  double best_score = kNoCost;
  const Mat3 R_start = R_CB;
  const Vec3 t_start = t_CB;
  for (int k = 0; k < tag_count_; ++k) {
    Tag& tag = tags_[static_cast<std::size_t>(k)];
    if (!tag.active) continue;
    tag.active = false;
    const int m = packActiveCorners();
    Mat3 R = R_start;
    Vec3 t = t_start;
    const int solves = refinePose(K, points_.data(), observed_.data(), m, refine, R, t);
    tag.active = true;
    if (solves < 0) continue;
    iterations += solves;
    const double score =
        reprojectionCost(K, points_.data(), observed_.data(), m, options_.huber_px, R, t) / m;
    if (score < best_score) {
      best_score = score;
      culprit = k;
      R_CB = R;
      t_CB = t;
    }
  }
  return culprit;
}

int BodyPoseSolver::worstTag(const CameraIntrinsics& K, const Mat3& R_CB, const Vec3& t_CB) const {
  int worst = -1;
  double worst_rms = 0.0;
  for (int k = 0; k < tag_count_; ++k) {
    if (!tags_[static_cast<std::size_t>(k)].active) continue;
    const double rms = tagRmsPx(K, k, R_CB, t_CB);
    if (worst < 0 || !(rms <= worst_rms)) {
      worst = k;
      worst_rms = rms;
    }
  }
  return worst;
}

Euler321 inertialAttitude(const Mat3& R_IC, const Mat3& R_CB) {
  const Mat3 R_IB = R_IC * R_CB;
  return euler321FromRotation(R_IB);
}

}  // namespace tagtruth::core
