#include "tagtruth/core/estimation/outlier_gate.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>

namespace tagtruth::core {

const char* outlierReasonName(OutlierReason reason) {
  switch (reason) {
    case OutlierReason::kNone:
      return "none";
    case OutlierReason::kInnovation:
      return "innovation";
    case OutlierReason::kTowerLimit:
      return "tower_limit";
    case OutlierReason::kYawRange:
      return "yaw_range";
    case OutlierReason::kNotFinite:
      return "not_finite";
  }
  return "unknown";
}

OutlierReason checkMeasurementRange(const Euler321& y, const OutlierGateConfig& config) {
  if (!std::isfinite(y.roll) || !std::isfinite(y.pitch) || !std::isfinite(y.yaw)) {
    return OutlierReason::kNotFinite;
  }
  if (std::abs(y.roll) >= config.tower_limit_rad || std::abs(y.pitch) >= config.tower_limit_rad) {
    return OutlierReason::kTowerLimit;
  }
  if (std::abs(y.yaw) > kPi) return OutlierReason::kYawRange;
  return OutlierReason::kNone;
}

double normalisedInnovationSquared(const Vec3& residual, const Mat3& S) {
  const Eigen::LLT<Mat3> llt(S);
  if (llt.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
  const Vec3 w = llt.matrixL().solve(residual);
  return w.squaredNorm();
}

OutlierReason checkMeasurement(const Euler321& y, const Vec3& residual,
                               const Mat3& innovation_covariance, double nis,
                               const OutlierGateConfig& config) {
  const OutlierReason range = checkMeasurementRange(y, config);
  if (range != OutlierReason::kNone) return range;
  if (config.kind == GateKind::kChiSquare) {
    // Written so that a NaN NIS rejects too.
    return nis <= config.nis_threshold ? OutlierReason::kNone : OutlierReason::kInnovation;
  }
  for (int i = 0; i < 3; ++i) {
    const double spread = std::sqrt(std::max(innovation_covariance(i, i), 0.0));
    if (!(std::abs(residual(i)) <= config.gate_sigma * spread)) return OutlierReason::kInnovation;
  }
  return OutlierReason::kNone;
}

OutlierReason checkMeasurement(const Euler321& y, const Vec3& residual,
                               const Mat3& innovation_covariance, const OutlierGateConfig& config) {
  return checkMeasurement(y, residual, innovation_covariance,
                          normalisedInnovationSquared(residual, innovation_covariance), config);
}

namespace {

// Regularised lower incomplete gamma P(a, x): its power series below a + 1, the continued
// fraction of Q = 1 - P above (Lentz's method), both to double precision.
double lowerGammaP(double a, double x) {
  if (!(x > 0.0)) return 0.0;
  if (!std::isfinite(x)) return 1.0;
  const double log_prefix = a * std::log(x) - x - std::lgamma(a);
  if (x < a + 1.0) {
    double term = 1.0 / a, sum = term;
    for (int n = 1; n < 1000; ++n) {
      term *= x / (a + n);
      sum += term;
      if (std::abs(term) < std::abs(sum) * 1e-16) break;
    }
    return std::min(1.0, sum * std::exp(log_prefix));
  }
  constexpr double kTiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / kTiny, d = 1.0 / b, h = d;
  for (int n = 1; n < 1000; ++n) {
    const double an = -n * (n - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < kTiny) d = kTiny;
    c = b + an / c;
    if (std::abs(c) < kTiny) c = kTiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1.0) < 1e-16) break;
  }
  return std::max(0.0, 1.0 - std::exp(log_prefix) * h);
}

}  // namespace

double chiSquareCdf(double x, int dof) {
  if (dof <= 0) return std::numeric_limits<double>::quiet_NaN();
  return lowerGammaP(0.5 * dof, 0.5 * x);
}

double chiSquareQuantile(double probability, int dof) {
  if (dof <= 0 || !(probability > 0.0 && probability < 1.0))
    return std::numeric_limits<double>::quiet_NaN();
  // Bracket, then bisect: the CDF is monotonic, and this runs at start-up only.
  double lo = 0.0, hi = dof + 10.0;
  while (chiSquareCdf(hi, dof) < probability) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-12 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (chiSquareCdf(mid, dof) < probability ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace tagtruth::core
