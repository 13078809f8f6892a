// Pose of the testbed body B in the camera frame C from every corner of every visible tag
// of the layout, jointly (docs/frames-and-pose.md), and the inertial attitude R_IB = R_IC * R_CB.
//
// 1. Hypotheses. Each detected tag of the layout gives up to two poses (solveTagPose),
//    and each of those a body pose: R_CB = R_CT * R_BT^T, t_CB = t_CT - R_CB * p_B.
// 2. Seed. Every hypothesis is scored by the robust (Huber) reprojection cost of ALL
//    candidate tags' corners under that body pose: a wrong (mirrored) candidate of one
//    tag moves every other tag's corners and loses. The best one seeds the joint fit.
// 3. Joint fit. Levenberg-Marquardt on SO(3) x R^3 over all corners (refinePose), Huber
//    loss, giving pose A.
//    Tags that disagree with A are dropped and A refitted, so a misdetected tag does not
//    drag the pose. Huber bounds an outlier's pull but a misplaced tag can still drag the
//    fit into a compromise where every tag is off by a pixel or two: whenever some tag is
//    off by more than consistency_px, each tag is left out in turn (three tags or more)
//    and the one the best of those refits leaves beyond max_tag_rms_px is dropped; with
//    fewer tags the worst one goes when it is beyond max_tag_rms_px.
// 4. Ambiguity. The best-scoring hypothesis more than distinct_attitude_rad from A whose
//    robust RMS is within ambiguity_margin_px of A's is refined too, giving B. If B is a
//    distinct minimum as good as A (a lone tag, or coplanar tags, near a frontal view),
//    the image cannot decide: the predicted attitude, when given, picks the closer of A
//    and B; without one the lower cost wins. For a lone tag whose mirrored candidate is
//    no minimum under noise (B slides back into A), the unrefined candidate still stands
//    as the alternative (BodyPoseResult::unrefined when chosen). With several tags an
//    alternative that is no minimum is just noise and A stands. The image outranks the
//    prediction: a hypothesis outside the band is never chosen.
//    When no hypothesis rivals A and the predicted attitude is more than
//    distinct_attitude_rad from it, the fit is also started from the prediction: small
//    coplanar tags seen obliquely can all flip alike, and then no tag's own candidates hold
//    the other minimum (bench_filter_mc --vary-motion, hard preset: two-tag poses 25-31
//    deg off at 0.26 px). A distinct minimum so found within the band is a rival like B.
// 5. Pivot prior (optional, core/pivot_prior.hpp; DESIGN.md "Use what the facility
//    fixes"). The chosen image-only pose is tested against the pivot (NIS of
//    R_CB p_B + t_CB - p_C with the pose's own covariance); when it agrees, the pose is
//    refitted with the prior on the translation, rotation only when the prior is tight.
//    A pose that disagrees is kept as the image gave it, and says so.
// Unknown ids (not in the layout) and ids detected more than once in a frame are ignored.
// Fixed-size throughout: no heap allocation per call.
#pragma once

#include <array>
#include <cstdint>

#include "tagtruth/core/estimation/pivot_prior.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/corner_modes.hpp"
#include "tagtruth/core/vision/corner_noise.hpp"
#include "tagtruth/core/vision/tag_detection.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

namespace tagtruth::core {

struct BodyPoseOptions {
  int max_iterations = 20;      // LM linear solves per joint fit
  double huber_px = 2.0;        // Huber threshold on a corner's residual norm
  double max_tag_rms_px = 3.0;  // a tag's RMS above this (per-tag or joint) drops it
  // When a tag's RMS under the joint pose exceeds this, look for one tag that the others
  // disagree with (leave-one-out refits); it is dropped if it is off by max_tag_rms_px.
  double consistency_px = 1.0;
  double ambiguity_margin_px = 0.5;  // robust-RMS band of indistinguishable hypotheses
  // A hypothesis within the band that is more than this from the best-scoring one counts
  // as a genuine alternative (the mirrored pose, 2x the tag's tilt from the line of sight
  // away), not noise: it sets BodyPoseResult::ambiguous and lets the prediction choose.
  double distinct_attitude_rad = 3.0 * kRadPerDeg;
  // Tags seen more obliquely than this under the joint pose (the angle between the tag's
  // normal and its line of sight) are left out and the pose refitted, as long as at least
  // one tag within it remains; 0 keeps every tag. Corners of a tag seen edge-on fix the
  // attitude badly and carry the detector's largest errors (foreshortened cells, blur along
  // the short side); docs/detector.md gives the figures behind the firmware's 75 degrees.
  double max_view_rad = 0.0;
  // Tags narrower than this in the image (px: the quad's area over its longest edge, so a
  // tag seen obliquely counts by its foreshortened side) are left out the same way. The
  // library's edge fit needs about a pixel per cell across the tag; below that the corners
  // carry a bias the residuals do not show (docs/detector.md "Oblique tags"). 0: none.
  double min_width_px = 0.0;
  // Start the fit from the predicted attitude too when the pose found is far from it and
  // nothing rivals it (step 4 above); false: the tags' own candidates only.
  bool seed_from_prediction = true;
};

struct BodyPoseResult {
  bool ok = false;
  Mat3 R_CB = Mat3::Identity();
  Vec3 t_CB = Vec3::Zero();        // body origin in C, metres
  double reprojection_rms_px = 0;  // over all corners of the used tags, after the fit
  std::uint16_t tags_used = 0;
  std::array<int, kMaxTags> used_ids{};  // first tags_used entries are valid
  int iterations = 0;                    // LM linear solves, all fits together
  bool used_prediction = false;          // ambiguous, and the prediction made the choice
  bool ambiguous = false;                // distinct hypotheses fitted the image equally well
  // The chosen pose of a lone tag is its mirrored candidate, which is no minimum of the
  // reprojection error (the fit slides from it to the other): it is reported unrefined.
  bool unrefined = false;
  std::uint16_t tags_dropped = 0;  // tags of the layout seen but left out of the fit
  std::uint16_t tags_oblique = 0;  // of those, left out for max_view_rad or min_width_px
  // How well the corners fix the attitude: the covariance of the error w of R_CB
  // (true = R_CB exp([w]x), w in B, rad^2) per 1 px^2 of corner noise, from
  // poseRotationCovariance over the used tags' corners. Multiply by sigma_px^2.
  // has_covariance false: the fit's geometry gave none (then only the fixed noise applies).
  Mat3 rotation_cov_per_px2 = Mat3::Zero();
  // With the pivot prior used: the attitude covariance (rad^2, w as above) that the
  // pivot's own uncertainty leaves in this fit (pivotRotationCovariance). The same error
  // in every frame while the pivot holds, so a bias, not noise: not in the corner-noise
  // part above. Zero without the prior.
  Mat3 systematic_rotation_cov = Mat3::Zero();
  bool has_covariance = false;
  std::uint16_t corners_used = 0;  // 4 x tags_used
  // The pose the image alone gives (before any pivot prior, every corner weighed alike)
  // and its whole covariance per 1 px^2 of corner noise (poseCovariance: [w; dt], w in
  // B): what PivotEstimator learns the pivot from and watches it with.
  Mat3 R_CB_image = Mat3::Identity();
  Vec3 t_CB_image = Vec3::Zero();
  PoseCovariance pose_cov_per_px2 = PoseCovariance::Zero();
  bool has_pose_cov = false;
  double corner_sigma_px = 0.0;  // the noise the pivot test assumed (prior given)
  // With a CornerNoiseModel (BodyPoseSolver::setNoiseModel): the fit weighed each tag by
  // its class's weight, and rotation_cov_per_px2 is per 1 px^2 of the model's reference
  // noise. tag_residuals: each used tag's share of the weighted image-only fit's residual,
  // what the model learns from (CornerNoiseModel::update).
  bool weighted = false;
  std::array<TagResidual, kMaxTags> tag_residuals{};
  std::uint16_t tag_residual_count = 0;
  // The edge bias subtracted from every tag's corners (CornerNoiseModel::edgeBias, px), and
  // this frame's evidence of what is left of it (CornerNoiseModel::updateEdgeBias).
  double edge_bias_px = 0.0;
  double edge_bias_projection = 0.0;
  double edge_bias_information = 0.0;
  // Without a noise model: the final fit's residual and attitude covariance by corner
  // mode (corner_modes.hpp), for a noise figure per kind of corner error.
  CornerModeFit modes;
  // With a pivot prior: the image-only pose's NIS against it (pivot_checked), whether it
  // agreed (pivot_consistent), and whether the prior was then used (pivot_used; rotation
  // only when it was tight).
  bool pivot_checked = false;
  bool pivot_consistent = false;
  bool pivot_used = false;
  bool pivot_rotation_only = false;
  double pivot_nis = 0.0;
};

// The narrowest width of a quad in the image (px): its area over its longest edge. A tag
// seen obliquely is as wide as its foreshortened side (BodyPoseOptions::min_width_px).
[[nodiscard]] double quadWidthPx(const std::array<Vec2, 4>& corners_px);

class BodyPoseSolver {
 public:
  explicit BodyPoseSolver(const BodyPoseOptions& options = {});

  // Joint pose of the body from all corners of all detected tags that are in the layout.
  // predicted_R_CB (may be null): the attitude the filter expects, used to choose between
  // ambiguous candidates. Returns out.ok.
  [[nodiscard]] bool solve(const CameraIntrinsics& K, const TagLayout& layout,
                           const DetectionSet& detections, const Mat3* predicted_R_CB,
                           BodyPoseResult& out);
  // The same with the pivot prior (may be null: as above).
  [[nodiscard]] bool solve(const CameraIntrinsics& K, const TagLayout& layout,
                           const DetectionSet& detections, const Mat3* predicted_R_CB,
                           const PivotPrior* pivot, BodyPoseResult& out);

  [[nodiscard]] const BodyPoseOptions& options() const { return options_; }

  // Weighs each tag's corners by the model's weight for its class (null: all alike, as
  // before). The model is read, never changed, by solve.
  void setNoiseModel(const CornerNoiseModel* model) { noise_model_ = model; }

 private:
  static constexpr int kMaxHypotheses = 2 * static_cast<int>(kMaxTags);
  static constexpr int kMaxCorners = 4 * static_cast<int>(kMaxTags);

  // Packs the corners of the active tags into points_/observed_; returns their count.
  int packActiveCorners();
  // Scores every hypothesis of an active tag on the n packed corners; returns the index
  // of the lowest cost, -1 when none is finite.
  int scoreHypotheses(const CameraIntrinsics& K, int n);
  // The lowest-cost hypothesis within the band of band_cost that is more than
  // distinct_attitude_rad from R_CB; -1 when there is none.
  [[nodiscard]] int findCompetitor(double band_cost, const Mat3& R_CB) const;
  // Refits without each active tag in turn, starting from (R_CB, t_CB); returns the tag
  // whose removal leaves the lowest robust cost and sets (R_CB, t_CB) to that refit.
  // Leaves every tag active; packed corners are stale afterwards. -1 if no refit worked.
  // Step 5 on the n packed corners: tests (R_CB, t_CB) against the pivot and refits with
  // the prior when it agrees.
  void applyPivot(const CameraIntrinsics& K, int n, const PivotPrior& pivot, Mat3& R_CB, Vec3& t_CB,
                  BodyPoseResult& out);
  // Step 3's view-angle cut on the fitted pose: leaves out the tags beyond max_view_rad and
  // refits (R_CB, t_CB) without them when at least one tag within it remains. Returns the
  // number of tags left out.
  int dropOblique(const CameraIntrinsics& K, const PoseRefineOptions& refine, Mat3& R_CB,
                  Vec3& t_CB, BodyPoseResult& out);
  int leaveOneOut(const CameraIntrinsics& K, const PoseRefineOptions& refine, Mat3& R_CB,
                  Vec3& t_CB, int& iterations);
  // Index of the active tag with the largest RMS under the pose (there is at least one).
  [[nodiscard]] int worstTag(const CameraIntrinsics& K, const Mat3& R_CB, const Vec3& t_CB) const;
  [[nodiscard]] double tagRmsPx(const CameraIntrinsics& K, int tag, const Mat3& R_CB,
                                const Vec3& t_CB) const;

  struct Tag {
    int id = -1;
    std::array<Vec3, 4> corners_B{};  // corner positions in the body frame
    Vec3 centre_B = Vec3::Zero();
    Vec3 normal_B = Vec3::UnitZ();  // the tag's z axis (out of its printed face) in B
    std::array<Vec2, 4> corners_px{};
    bool active = false;
    int noise_class = 0;  // CornerNoiseModel::classOf
    double weight = 1.0;
    std::array<Vec2, 4> grow{};  // tagGrowMode of its corners (zero: none)
  };
  struct Hypothesis {
    int tag = -1;  // index into tags_ of the tag it came from
    Mat3 R_CB = Mat3::Identity();
    Vec3 t_CB = Vec3::Zero();
    double cost = 0.0;
  };

  BodyPoseOptions options_;
  std::array<Tag, kMaxTags> tags_{};
  int tag_count_ = 0;
  std::array<Hypothesis, kMaxHypotheses> hypotheses_{};
  int hypothesis_count_ = 0;
  std::array<Vec3, kMaxCorners> points_{};
  std::array<Vec2, kMaxCorners> observed_{};
  std::array<double, kMaxCorners> weights_{};  // per packed corner, its tag's weight
  const CornerNoiseModel* noise_model_ = nullptr;

  // The packed corners' weights for the fits: null without a noise model.
  [[nodiscard]] const double* cornerWeights() const {
    return noise_model_ != nullptr ? weights_.data() : nullptr;
  }
  // The final fit's residual and covariance by corner mode (out.modes); fit_map is the
  // map X from J^T e to the fit's pose error (its covariance per 1 px^2 when plain).
  void noteModes(const CameraIntrinsics& K, int n, const Mat3& R_CB, const Vec3& t_CB,
                 const PoseCovariance& fit_map, BodyPoseResult& out) const;
  // Each active tag's residual and leverage under the pose whose covariance per 1 px^2
  // is cov (the n packed corners), into out.tag_residuals.
  void noteTagResiduals(const CameraIntrinsics& K, int n, const Mat3& R_CB, const Vec3& t_CB,
                        const PoseCovariance& cov, BodyPoseResult& out) const;
};

// R_IB = R_IC * R_CB, as 3-2-1 Euler angles.
[[nodiscard]] Euler321 inertialAttitude(const Mat3& R_IC, const Mat3& R_CB);

}  // namespace tagtruth::core
