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
    const double sine =
        la > 0.0 && lb > 0.0 ? std::abs(a.x() * b.y() - a.y() * b.x()) / (la * lb) : 0.0;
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

double CornerNoiseModel::reference() const {
  return ref_dof_ > 0.0 ? ref_rss_ / ref_dof_ : 0.0;
}

void CornerNoiseModel::update(const TagResidual* tags, int count) {
  double rss = 0.0;
  double dof = 0.0;
  for (int k = 0; k < count; ++k) {
    const TagResidual& t = tags[k];
    if (!std::isfinite(t.rss_px2) || !(t.dof > 0.0)) continue;
    rss += t.rss_px2;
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

bool tagGrowMode(const std::array<Vec2, 4>& corners_px, std::array<Vec2, 4>& grow) {
  for (Vec2& g : grow) g.setZero();
  Vec2 centre = Vec2::Zero();
  for (const Vec2& c : corners_px) centre += 0.25 * c;
  // Outward unit normals of the edges (edge l from corner l to l + 1).
  std::array<Vec2, 4> normal;
  for (std::size_t l = 0; l < 4; ++l) {
    const Vec2 edge = corners_px[(l + 1) % 4] - corners_px[l];
    const double length = edge.norm();
    if (!(length > 0.0) || !std::isfinite(length)) return false;
    normal[l] = Vec2(edge.y(), -edge.x()) / length;
    const Vec2 mid = 0.5 * (corners_px[l] + corners_px[(l + 1) % 4]);
    if (normal[l].dot(mid - centre) < 0.0) normal[l] = -normal[l];
  }
  // Corner i is where edges i - 1 and i meet: the offset lines meet at the miter
  // (n_a + n_b) / (1 + n_a . n_b).
  for (std::size_t i = 0; i < 4; ++i) {
    const Vec2& a = normal[(i + 3) % 4];
    const Vec2& b = normal[i];
    const double d = 1.0 + a.dot(b);
    // Neighbouring edges folded back on each other (an angle under ~10 degrees).
    if (!(d > 0.015)) {
      for (Vec2& g : grow) g.setZero();
      return false;
    }
    grow[i] = (a + b) / d;
  }
  return true;
}

double CornerNoiseModel::edgeBias() const {
  if (!options_.edge_bias || !(bias_den_ > 0.0)) return 0.0;
  const double b = bias_num_ / bias_den_;
  if (!std::isfinite(b)) return 0.0;
  return std::clamp(b, -options_.max_edge_bias_px, options_.max_edge_bias_px);
}

void CornerNoiseModel::updateEdgeBias(double applied_px, double projection, double information) {
  if (!options_.edge_bias || !std::isfinite(applied_px) || !std::isfinite(projection) ||
      !(information > 0.0) || !std::isfinite(information))
    return;
  // The frame says the bias is applied + projection / information, with that information.
  bias_num_ = options_.edge_bias_forgetting * bias_num_ + applied_px * information + projection;
  bias_den_ = options_.edge_bias_forgetting * bias_den_ + information;
}

void CornerNoiseModel::reset() {
  bias_num_ = bias_den_ = 0.0;
  ref_rss_ = ref_dof_ = 0.0;
  class_rss_.fill(0.0);
  class_dof_.fill(0.0);
}

}  // namespace tagtruth::core
