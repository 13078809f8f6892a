// How noisy each tag's corners are: learnt per class of tag from the fits' residuals.
//
// AprilTag's corners are where the lines fitted to a tag's four edges meet. When the tag is
// seen obliquely its image is a narrow quadrilateral: two edges meet at an acute angle, and
// a small error of either line moves their corner far along the other. Small tags have
// short edges, fitted from fewer pixels. bench_corner_errors measures it against the
// simulator's truth: the corners of tags whose sharpest image angle has a sine below 0.5
// are off by 0.49 px RMS, those above 0.95 by 0.06 px, and the mean squared error grows
// about as that sine to the power -4.5. One noise figure for every corner of a frame is
// then too large for the good tags and too small for the poor ones, and a fit that weighs
// them all alike lets the poor ones pull the pose.
//
// So the tags are classed by their image (the sine of the sharpest corner angle, in four
// bins, and the mean edge length, in three), and each class keeps its variance relative to
// a reference from the residuals of the tags of that class: sum |r_k|^2 / reference over
// sum (8 - h_k), h_k the tag's leverage in the fit (its share of the 6 pose parameters).
// The reference is the pooled residual per degree of freedom of all tags alike (the mean
// corner variance, quick to follow blur and light). The fit weighs each tag by the
// inverse of its class's relative variance, and its covariance is then (J^T W J)^-1 per
// 1 px^2 of the reference.
//
// A class with few residuals yet stays near the reference: its sums start from prior_dof
// degrees of freedom at relative variance 1.
//
// The model also learns the edge bias: how far every tag's edges appear moved outward, in
// pixels. Blur and the detector's threshold make a dark tag on a light ground look larger
// or smaller by a fraction of a pixel, the same for every tag of a frame: bench_corner_errors
// measures +0.01 px (default preset) to +0.03 px (hard, 20 px tags). On a small tag that is
// a scale error of 0.2 %, which the fit turns into depth (5 mm at 2.8 m) and, through the
// pivot learnt from those depths, into attitude. One tag alone cannot tell it from depth;
// two or more can (their spacing in the image says the depth, their size the bias). Each
// frame's residual along the tags' grow modes (every edge 1 px outward: the corner's miter
// vector) less what the pose absorbs says how much bias is left; pooled over frames with
// the weight of its information, it corrects every tag's corners before the fit.
// Fixed-size; no heap.
#pragma once

#include <array>

#include "tagtruth/core/geometry/camera_model.hpp"

namespace tagtruth::core {

struct CornerNoiseOptions {
  // Per frame: the reference follows changing blur and light within about a second at
  // 30 fps; the classes' relative variances change slowly (about 7 s).
  double reference_forgetting = 0.97;
  double class_forgetting = 0.995;
  double prior_dof = 8.0;    // each class's pull towards the reference
  double min_weight = 0.01;  // a class weighs at least this, and at most 1 / min_weight
  bool edge_bias = false;    // learn and correct the edge bias (off: it stays 0)
  double edge_bias_forgetting = 0.995;
  double max_edge_bias_px = 0.5;  // a larger estimate is held at this
};

// Each corner's miter vector: where it goes when every edge of the quadrilateral moves
// 1 px outward (AprilTag order). False (zero vectors) for a degenerate quadrilateral.
[[nodiscard]] bool tagGrowMode(const std::array<Vec2, 4>& corners_px, std::array<Vec2, 4>& grow);

// One tag's share of a fit's residual: its class, its squared residual (px^2, before
// weighting) and its degrees of freedom (8 less its leverage).
struct TagResidual {
  int noise_class = 0;
  double rss_px2 = 0.0;
  double dof = 0.0;
  double weight = 1.0;  // the weight the fit gave it
};

class CornerNoiseModel {
 public:
  static constexpr int kShapeBins = 4;
  static constexpr int kSizeBins = 3;
  static constexpr int kClasses = kShapeBins * kSizeBins;

  explicit CornerNoiseModel(const CornerNoiseOptions& options = {});

  // The class of a tag from its four image corners (AprilTag order).
  [[nodiscard]] static int classOf(const std::array<Vec2, 4>& corners_px);
  // The fit's weight for a tag of that class: 1 / its relative variance.
  [[nodiscard]] double weight(int noise_class) const;
  // The mean corner variance, px^2 per coordinate; 0 before any residual. A corner of
  // weight w has variance reference / w.
  [[nodiscard]] double reference() const;
  [[nodiscard]] double relativeVariance(int noise_class) const;

  // One frame's tags. The reference pools their residuals; each class its own relative to
  // the reference.
  void update(const TagResidual* tags, int count);

  // The edge bias the solver subtracts from every tag's corners (px, outward); 0 until
  // frames of two or more tags have told it.
  [[nodiscard]] double edgeBias() const;
  // One frame's evidence, from corners already corrected by applied_px: the residual's
  // projection on the grow modes (px, weighted) and its information (px^0, weighted).
  void updateEdgeBias(double applied_px, double projection, double information);
  void reset();

 private:
  CornerNoiseOptions options_;
  double ref_rss_ = 0.0;  // sum of |r|^2, px^2
  double ref_dof_ = 0.0;
  std::array<double, kClasses> class_rss_{};  // sum of |r|^2 / reference
  std::array<double, kClasses> class_dof_{};
  double bias_num_ = 0.0;  // sum of (applied * information + projection)
  double bias_den_ = 0.0;  // sum of information
};

}  // namespace tagtruth::core
