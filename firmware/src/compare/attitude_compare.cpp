#include "compare/attitude_compare.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace tagtruth::firmware {

namespace {

using core::Mat3;
using core::Quat;
using core::Vec3;

// The coarse scan looks at no more samples than this (evenly picked): enough for the
// minimum, and the fine scan and the figures use them all.
constexpr std::size_t kCoarseScanSamples = 3000;
// Fine scan half-width, in coarse steps; the parabola is fitted within this many fine
// steps of the fine scan's best point.
constexpr double kFineHalfWidthSteps = 2.0;
constexpr int kParabolaHalfPoints = 6;

double medianInterval(const std::vector<TruthSample>& truth) {
  std::vector<double> d;
  d.reserve(truth.size());
  for (std::size_t i = 1; i < truth.size(); ++i) d.push_back(truth[i].t_s - truth[i - 1].t_s);
  if (d.empty()) return 0.0;
  std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
  return d[d.size() / 2];
}

// The error rotation E = R_truthᵀ R_estimate of every compared sample at one offset.
struct Evaluation {
  std::vector<std::size_t> index;  // into the estimate
  std::vector<Mat3> E;
  std::vector<Vec3> sigma;
  std::vector<SampleFlag> flags;  // per estimate sample (only when asked)
};

void evaluate(const std::vector<TruthSample>& truth, const std::vector<EstimateSample>& est,
              const std::vector<std::size_t>& subset, double offset, double gap_s, Evaluation& out,
              bool keep_flags) {
  out.index.clear();
  out.E.clear();
  out.sigma.clear();
  if (keep_flags) out.flags.assign(est.size(), SampleFlag::kOutside);
  for (const std::size_t j : subset) {
    Quat q;
    Vec3 sigma;
    const SampleFlag f = interpolateTruth(truth, est[j].t_s + offset, gap_s, q, sigma);
    if (keep_flags) out.flags[j] = f;
    if (f != SampleFlag::kCompared) continue;
    out.index.push_back(j);
    out.E.push_back(q.toRotationMatrix().transpose() * est[j].q_IB.toRotationMatrix());
    out.sigma.push_back(sigma);
  }
}

// J = mean |log(Mᵀ E_j)|² with M the mean rotation: the spread the offset minimises. For
// the scans M is the chordal mean (the rotation nearest to the mean matrix; Hartley et al.,
// "Rotation Averaging", IJCV 2013): one pass instead of the Karcher iteration. For spreads
// of a degree or so the two agree far below the noise (on the unit test's log the offset
// came out the same to the microsecond with either).
double spread(const std::vector<Mat3>& E) {
  if (E.empty()) return std::numeric_limits<double>::infinity();
  Mat3 sum = Mat3::Zero();
  for (const Mat3& e : E) sum += e;
  const Mat3 M = core::orthonormalize(sum / static_cast<double>(E.size()));
  double s = 0.0;
  for (const Mat3& e : E) s += core::logSO3(M.transpose() * e).squaredNorm();
  return s / static_cast<double>(E.size());
}

ErrorStats stats(std::vector<double> v) {
  ErrorStats s;
  if (v.empty()) return s;
  double sq = 0.0;
  for (const double x : v) {
    sq += x * x;
    s.max = std::max(s.max, x);
  }
  s.rms = std::sqrt(sq / static_cast<double>(v.size()));
  // The 95th percentile: the smallest value at or above 95 % of the samples.
  const auto k = static_cast<std::size_t>(std::ceil(0.95 * static_cast<double>(v.size()))) - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  s.p95 = v[k];
  return s;
}

struct Parabola {
  bool ok = false;
  double vertex = 0.0, curvature = 0.0, value = 0.0;  // J(vertex), J'' = 2a
};

// Least-squares J ≈ a (τ-c)² + b (τ-c) + d over the points (centred at c for conditioning).
Parabola fitParabola(const std::vector<double>& x, const std::vector<double>& y, double c) {
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d r = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double u = x[i] - c;
    const Eigen::Vector3d phi(u * u, u, 1.0);
    A.noalias() += phi * phi.transpose();
    r.noalias() += phi * y[i];
  }
  Parabola p;
  if (x.size() < 3) return p;
  const Eigen::Vector3d k = A.ldlt().solve(r);
  if (!(k[0] > 0.0) || !k.allFinite()) return p;
  p.ok = true;
  p.vertex = c - k[1] / (2.0 * k[0]);
  p.curvature = 2.0 * k[0];
  const double u = p.vertex - c;
  p.value = k[0] * u * u + k[1] * u + k[2];
  return p;
}

// Coarse scan, fine scan, parabola: the offset and its 1-sigma (see the header).
void estimateOffset(const std::vector<TruthSample>& truth, const std::vector<EstimateSample>& est,
                    const CompareOptions& o, double gap_s, CompareResult& result) {
  std::vector<std::size_t> all(est.size()), coarse;
  for (std::size_t j = 0; j < est.size(); ++j) all[j] = j;
  const std::size_t stride = std::max<std::size_t>(1, est.size() / kCoarseScanSamples);
  for (std::size_t j = 0; j < est.size(); j += stride) coarse.push_back(j);

  Evaluation ev;
  // A candidate must compare at least half the samples the best-covered offset does, so
  // that an offset seeing only a sliver of the run cannot win by its small spread.
  std::vector<double> taus, costs;
  std::vector<std::size_t> counts;
  const int n_coarse = static_cast<int>(std::ceil(o.offset_search_s / o.coarse_step_s));
  std::size_t most = 0;
  for (int k = -n_coarse; k <= n_coarse; ++k) {
    const double tau = o.offset_s + k * o.coarse_step_s;
    evaluate(truth, est, coarse, tau, gap_s, ev, false);
    taus.push_back(tau);
    costs.push_back(spread(ev.E));
    counts.push_back(ev.E.size());
    most = std::max(most, ev.E.size());
  }
  double best_tau = o.offset_s, best_cost = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < taus.size(); ++k) {
    if (2 * counts[k] < most || !(costs[k] < best_cost)) continue;
    best_cost = costs[k];
    best_tau = taus[k];
  }
  result.scan_offset_s = taus;
  result.scan_cost = costs;

  // The fine scan over every sample compared anywhere in its window, that set held fixed
  // (a set that changed with τ would put steps into J). A sample compared at both ends of
  // the window is compared throughout: a truth gap is longer than the window.
  const int n_fine =
      static_cast<int>(std::ceil(kFineHalfWidthSteps * o.coarse_step_s / o.fine_step_s));
  const double half_width = n_fine * o.fine_step_s;
  evaluate(truth, est, all, best_tau - half_width, gap_s, ev, true);
  const std::vector<SampleFlag> low = ev.flags;
  evaluate(truth, est, all, best_tau + half_width, gap_s, ev, true);
  std::vector<std::size_t> fixed;
  for (std::size_t j = 0; j < est.size(); ++j)
    if (low[j] == SampleFlag::kCompared && ev.flags[j] == SampleFlag::kCompared) fixed.push_back(j);
  std::vector<double> fx, fy;
  for (int k = -n_fine; k <= n_fine; ++k) {
    const double tau = best_tau + k * o.fine_step_s;
    evaluate(truth, est, fixed, tau, gap_s, ev, false);
    fx.push_back(tau);
    // A sample that leaves the coverage at this τ counts as a large spread.
    fy.push_back(ev.E.size() == fixed.size() ? spread(ev.E)
                                             : std::numeric_limits<double>::infinity());
  }
  const auto fine_best =
      static_cast<std::size_t>(std::min_element(fy.begin(), fy.end()) - fy.begin());
  std::vector<double> px, py;
  for (std::size_t k = 0; k < fx.size(); ++k) {
    const long d = static_cast<long>(k) - static_cast<long>(fine_best);
    if (std::labs(d) <= kParabolaHalfPoints && std::isfinite(fy[k])) {
      px.push_back(fx[k]);
      py.push_back(fy[k]);
    }
  }
  result.fine_offset_s = fx;
  result.fine_cost = fy;
  const Parabola p = fitParabola(px, py, fx[fine_best]);
  result.offset_estimated = true;
  const double lo = px.empty() ? fx[fine_best] : px.front();
  const double hi = px.empty() ? fx[fine_best] : px.back();
  if (p.ok && p.vertex >= lo && p.vertex <= hi) {
    result.offset_s = p.vertex;
    const double n = static_cast<double>(fixed.size());
    // σ² per component of the residual: J is the mean over 3 components; 4 parameters
    // (the bias rotation and the offset) were fitted.
    const double sigma2 = std::max(p.value, 0.0) * n / std::max(1.0, 3.0 * n - 4.0);
    result.offset_sigma_s = std::sqrt(2.0 * sigma2 / (n * p.curvature));
  } else {
    // No curvature (no motion that informs the offset): the best point, σ unknown.
    result.offset_s = fx[fine_best];
    result.offset_sigma_s = std::numeric_limits<double>::infinity();
  }
}

}  // namespace

const char* sampleFlagName(SampleFlag flag) {
  switch (flag) {
    case SampleFlag::kCompared:
      return "compared";
    case SampleFlag::kOutside:
      return "outside";
    case SampleFlag::kGap:
      return "gap";
  }
  return "?";
}

Vec3 meanRotation(const std::vector<Mat3>& rotations) {
  Mat3 M = Mat3::Identity();
  if (rotations.empty()) return Vec3::Zero();
  // Start from the first sample so that a large common rotation converges at once.
  M = rotations.front();
  for (int iteration = 0; iteration < 20; ++iteration) {
    Vec3 d = Vec3::Zero();
    for (const Mat3& R : rotations) d += core::logSO3(M.transpose() * R);
    d /= static_cast<double>(rotations.size());
    M = core::orthonormalize(M * core::expSO3(d));
    if (d.norm() < 1e-13) break;
  }
  return core::logSO3(M);
}

SampleFlag interpolateTruth(const std::vector<TruthSample>& truth, double t, double gap_threshold_s,
                            Quat& q, Vec3& sigma_rad) {
  if (truth.empty() || t < truth.front().t_s || t > truth.back().t_s) return SampleFlag::kOutside;
  auto hi = std::upper_bound(truth.begin(), truth.end(), t,
                             [](double v, const TruthSample& s) { return v < s.t_s; });
  if (hi == truth.end()) {  // t is the last row's time
    q = truth.back().q_IB;
    sigma_rad = truth.back().sigma_rad;
    return SampleFlag::kCompared;
  }
  const TruthSample& b = *hi;
  const TruthSample& a = *(hi - 1);
  if (b.t_s - a.t_s > gap_threshold_s) return SampleFlag::kGap;
  const double u = (t - a.t_s) / (b.t_s - a.t_s);
  q = a.q_IB.slerp(u, b.q_IB);  // Eigen's slerp takes the shorter arc
  sigma_rad = (1.0 - u) * a.sigma_rad + u * b.sigma_rad;
  return SampleFlag::kCompared;
}

bool validEulerSequence(const std::string& s) {
  if (s.size() != 3) return false;
  for (const char c : s)
    if (c < '1' || c > '3') return false;
  return s[0] != s[1] && s[1] != s[2];
}

Mat3 rotationFromEulerSequence(const std::string& sequence, const Vec3& angles_rad) {
  auto axis = [](char c, double a) {
    return c == '1' ? core::rotX(a) : c == '2' ? core::rotY(a) : core::rotZ(a);
  };
  return axis(sequence[0], angles_rad[2]) * axis(sequence[1], angles_rad[1]) *
         axis(sequence[2], angles_rad[0]);
}

bool compareAttitude(const std::vector<TruthSample>& truth_in,
                     const std::vector<EstimateSample>& est, const CompareOptions& o,
                     CompareResult& result, std::string& error) {
  result = CompareResult{};
  std::vector<TruthSample> truth;
  truth.reserve(truth_in.size());
  for (const TruthSample& s : truth_in)
    if (truth.empty() || s.t_s > truth.back().t_s) truth.push_back(s);
  if (truth.size() < 2) {
    error = "the truth has fewer than two rows with an attitude";
    return false;
  }
  result.truth_interval_s = medianInterval(truth);
  result.gap_threshold_s = o.gap_intervals * result.truth_interval_s;
  result.offset_s = o.offset_s;
  if (o.estimate_offset) estimateOffset(truth, est, o, result.gap_threshold_s, result);

  std::vector<std::size_t> all(est.size());
  for (std::size_t j = 0; j < est.size(); ++j) all[j] = j;
  Evaluation ev;
  evaluate(truth, est, all, result.offset_s, result.gap_threshold_s, ev, true);
  if (ev.E.empty()) {
    char text[256];
    std::snprintf(text, sizeof text,
                  "no sample overlaps the truth: the truth covers %.6f .. %.6f s, the estimate's "
                  "times + offset %.6f s cover %.6f .. %.6f s",
                  truth.front().t_s, truth.back().t_s, result.offset_s,
                  est.empty() ? 0.0 : est.front().t_s + result.offset_s,
                  est.empty() ? 0.0 : est.back().t_s + result.offset_s);
    error = text;
    return false;
  }
  result.bias_rad = meanRotation(ev.E);
  result.bias_angle = result.bias_rad.norm();
  if (result.bias_angle > 0.0) result.bias_axis = result.bias_rad / result.bias_angle;
  const Mat3 M = core::expSO3(result.bias_rad);

  result.samples.resize(est.size());
  for (std::size_t j = 0; j < est.size(); ++j) {
    SampleError& s = result.samples[j];
    s.t_s = est[j].t_s;
    s.truth_t_s = est[j].t_s + result.offset_s;
    s.line = est[j].line;
    s.flag = ev.flags[j];
    result.outside += s.flag == SampleFlag::kOutside ? 1 : 0;
    result.gap += s.flag == SampleFlag::kGap ? 1 : 0;
  }
  std::vector<double> angle, axis[3];
  double noise2 = 0.0, sigma2 = 0.0;
  Vec3 noise2_axis = Vec3::Zero(), sigma2_axis = Vec3::Zero();
  for (std::size_t k = 0; k < ev.E.size(); ++k) {
    SampleError& s = result.samples[ev.index[k]];
    s.error_rad = core::logSO3(ev.E[k]);
    s.noise_rad = core::logSO3(M.transpose() * ev.E[k]);
    s.truth_sigma_rad = ev.sigma[k];
    angle.push_back(s.error_rad.norm());
    for (int a = 0; a < 3; ++a) axis[a].push_back(std::abs(s.error_rad[a]));
    noise2 += s.noise_rad.squaredNorm();
    noise2_axis += s.noise_rad.cwiseAbs2();
    sigma2 += s.truth_sigma_rad.squaredNorm();
    sigma2_axis += s.truth_sigma_rad.cwiseAbs2();
  }
  const double n = static_cast<double>(ev.E.size());
  result.compared = ev.E.size();
  result.angle = stats(angle);
  for (int a = 0; a < 3; ++a) result.axis[a] = stats(axis[a]);
  result.noise_rms = std::sqrt(noise2 / n);
  result.noise_rms_axis = (noise2_axis / n).cwiseSqrt();
  result.truth_sigma_rms = std::sqrt(sigma2 / n);
  result.truth_sigma_rms_axis = (sigma2_axis / n).cwiseSqrt();
  return true;
}

}  // namespace tagtruth::firmware
