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
// The fit weighs each tag by the inverse of its class's relative variance, and its
// covariance is then (J^T W J)^-1 per 1 px^2 of the reference, which is itself the pooled
// weighted residual per degree of freedom (the variance of a corner of weight 1).
//
// A class with few residuals yet stays near the reference: its sums start from prior_dof
// degrees of freedom at relative variance 1. Fixed-size; no heap.
#pragma once

#include <array>

#include "tagtruth/core/geometry/camera_model.hpp"

namespace tagtruth::core {

struct CornerNoiseOptions {
  // Per frame: the reference follows changing blur and light within about a second at
  // 30 fps; the classes' relative variances change slowly (about 7 s).
  double reference_forgetting = 0.97;
  double class_forgetting = 0.995;
  double prior_dof = 8.0;        // each class's pull towards the reference
  double min_weight = 0.01;      // a class weighs at least this, and at most 1 / min_weight
};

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
  // The variance of a corner of weight 1, px^2 per coordinate; 0 before any residual.
  [[nodiscard]] double reference() const;
  [[nodiscard]] double relativeVariance(int noise_class) const;

  // One frame's tags. The reference pools their weighted residuals; each class its own
  // relative to the reference.
  void update(const TagResidual* tags, int count);
  void reset();

 private:
  CornerNoiseOptions options_;
  double ref_rss_ = 0.0;  // sum of w |r|^2, px^2
  double ref_dof_ = 0.0;
  std::array<double, kClasses> class_rss_{};  // sum of |r|^2 / reference
  std::array<double, kClasses> class_dof_{};
};

}  // namespace tagtruth::core
