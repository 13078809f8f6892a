#include "tagtruth/core/vision/corner_noise.hpp"

#include <algorithm>
#include <cmath>

namespace tagtruth::core {

namespace {

// Upper edges of the bins: the sine of the sharpest image angle, the mean edge in px.
constexpr std::array<double, CornerNoiseModel::kShapeBins - 1> kShapeEdges = {0.5, 0.75, 0.9};
constexpr std::array<double, CornerNoiseModel::kSizeBins - 1> kSizeEdges = {20.0, 40.0};

template <std::size_t N>
int binOf(const std::array<double, N>& edges, double x) {
  int b = 0;
  while (b < static_cast<int>(N) && !(x < edges[static_cast<std::size_t>(b)])) ++b;
  return b;
}

}  // namespace

CornerNoiseModel::CornerNoiseModel(const CornerNoiseOptions& options) : options_(options) {}

int CornerNoiseModel::classOf(const std::array<Vec2, 4>& corners_px) {
  double min_sine = 1.0;
  double perimeter = 0.0;
  for (std::size_t i = 0; i < 4; ++i) {
    const Vec2 a = corners_px[(i + 1) % 4] - corners_px[i];
    const Vec2 b = corners_px[(i + 3) % 4] - corners_px[i];
    const double la = a.norm();
    const double lb = b.norm();
    perimeter += la;
    const double sine = la > 0.0 && lb > 0.0 ? std::abs(a.x() * b.y() - a.y() * b.x()) / (la * lb)
                                             : 0.0;
    if (std::isfinite(sine)) min_sine = std::min(min_sine, sine);
  }
  const double edge = std::isfinite(perimeter) ? 0.25 * perimeter : 0.0;
  return binOf(kShapeEdges, min_sine) * kSizeBins + binOf(kSizeEdges, edge);
}

double CornerNoiseModel::relativeVariance(int noise_class) const {
  if (noise_class < 0 || noise_class >= kClasses) return 1.0;
  const auto c = static_cast<std::size_t>(noise_class);
  return (class_rss_[c] + options_.prior_dof) / (class_dof_[c] + options_.prior_dof);
}

double CornerNoiseModel::weight(int noise_class) const {
  const double w = 1.0 / relativeVariance(noise_class);
  if (!std::isfinite(w)) return 1.0;
  return std::clamp(w, options_.min_weight, 1.0 / options_.min_weight);
}

double CornerNoiseModel::reference() const { return ref_dof_ > 0.0 ? ref_rss_ / ref_dof_ : 0.0; }

void CornerNoiseModel::update(const TagResidual* tags, int count) {
  double rss = 0.0;
  double dof = 0.0;
  for (int k = 0; k < count; ++k) {
    const TagResidual& t = tags[k];
    if (!std::isfinite(t.rss_px2) || !(t.dof > 0.0) || !(t.weight > 0.0)) continue;
    rss += t.weight * t.rss_px2;
    dof += t.dof;
  }
  if (!(dof > 0.0)) return;
  ref_rss_ = options_.reference_forgetting * ref_rss_ + rss;
  ref_dof_ = options_.reference_forgetting * ref_dof_ + dof;
  const double reference = this->reference();
  if (!(reference > 0.0)) return;
  for (std::size_t c = 0; c < class_rss_.size(); ++c) {
    class_rss_[c] *= options_.class_forgetting;
    class_dof_[c] *= options_.class_forgetting;
  }
  for (int k = 0; k < count; ++k) {
    const TagResidual& t = tags[k];
    if (!std::isfinite(t.rss_px2) || !(t.dof > 0.0) || t.noise_class < 0 ||
        t.noise_class >= kClasses)
      continue;
    const auto c = static_cast<std::size_t>(t.noise_class);
    class_rss_[c] += t.rss_px2 / reference;
    class_dof_[c] += t.dof;
  }
}

void CornerNoiseModel::reset() {
  ref_rss_ = ref_dof_ = 0.0;
  class_rss_.fill(0.0);
  class_dof_.fill(0.0);
}

}  // namespace tagtruth::core
