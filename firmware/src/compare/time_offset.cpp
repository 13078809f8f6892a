#include "compare/time_offset.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "tagtruth/core/estimation/rigid_body_model.hpp"

namespace tagtruth::firmware {

namespace {

using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

// The golden-section search stops when its bracket is narrower than this (s).
constexpr double kBracketS = 1e-6;
// The lag-one correlation the bandwidth rule is given at most (it diverges at 1).
constexpr double kMaxCorrelation = 0.98;
// The NIS beyond which a frame's cost and weight grow only with its root (chi-square, 3
// dof, 0.99).
constexpr double kHuberNis = 11.34;
// The median of the chi-square distribution with 3 degrees of freedom.
constexpr double kChiSquare3Median = 2.366;
// A reference noise estimate is never taken below this (rad/s): a quantised log may give 0.
constexpr double kMinRateNoise = 1e-6;
// How much lower the log-likelihood must be at both ends of the search than at its best
// (a parabola drops by 4.5 at 3 sigma).
constexpr double kMinDrop = 4.5;

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  return v[mid];
}

struct Used {
  double t_s;
  core::Vec3 y;
  core::Mat3 R;
  bool restart;  // the filter starts (again) here
};

struct Noise {
  double rate_psd;   // (rad/s)^2 s: the angle random walk the rate noise leaves
  double bias_psd;   // (rad/s)^2 / s
  double bias_var0;  // (rad/s)^2
};

// One pass of the rate-driven filter at offset tau: each frame's log-likelihood (0 where
// the filter starts), the NIS and the bias at the end.
struct Pass {
  std::vector<double> l;
  double total = 0.0;
  double nis_sum = 0.0;
  std::vector<double> nis;  // of each frame updated, in order
  int nis_count = 0;
  core::Vec3 bias = core::Vec3::Zero();
};

// Eq. 1 at the Euler angles e: W(e) (the Euler rates of unit body rates, by column) and,
// for the body rates w, the derivatives of W(e) w by roll and by pitch (it does not depend
// on yaw): the propagation's Jacobian, in closed form.
struct Kinematics {
  core::Mat3 W;
  core::Vec3 d_roll, d_pitch;
};

Kinematics kinematics(const core::Vec3& e, const core::Vec3& w) {
  const double sphi = std::sin(e.x()), cphi = std::cos(e.x());
  const double ctheta = core::guardedCosPitch(e.y());
  const double stheta = std::sin(e.y());
  const double ttheta = stheta / ctheta;
  Kinematics k;
  k.W << 1.0, sphi * ttheta, cphi * ttheta,  //
      0.0, cphi, -sphi,                      //
      0.0, sphi / ctheta, cphi / ctheta;
  const double qr = sphi * w.y() + cphi * w.z();       // the rate about the rolled z
  const double qr_roll = cphi * w.y() - sphi * w.z();  // its derivative by roll
  k.d_roll = core::Vec3(ttheta * qr_roll, -qr, qr_roll / ctheta);
  const double sec2 = 1.0 / (ctheta * ctheta);
  k.d_pitch = core::Vec3(qr * sec2, 0.0, qr * stheta * sec2);
  return k;
}

class RateFilter {
 public:
  RateFilter(const std::vector<RateSample>& ref, const Noise& noise) : ref_(ref), noise_(noise) {}

  Pass run(const std::vector<Used>& used, double tau) {
    Pass out;
    out.l.assign(used.size(), 0.0);
    out.nis.reserve(used.size());
    std::size_t k = 0;  // the first reference sample after now
    double now = 0.0;
    bool started = false;
    for (std::size_t i = 0; i < used.size(); ++i) {
      const Used& u = used[i];
      const double m = u.t_s + tau;
      if (u.restart || !started) {
        start(u, started);
        started = true;
        now = m;
        while (k < ref_.size() && ref_[k].t_s <= now) ++k;
        continue;
      }
      while (now < m) {
        const double next = std::min(ref_[k].t_s, m);
        propagate(k, now, next);
        now = next;
        if (next == ref_[k].t_s) ++k;
      }
      update(u, out.l[i], out);
    }
    for (double v : out.l) out.total += v;
    out.bias = x_.tail<3>();
    return out;
  }

 private:
  void start(const Used& u, bool keep_bias) {
    x_.head<3>() = u.y;
    if (!keep_bias) {
      x_.tail<3>().setZero();
      P_.setZero();
      P_.bottomRightCorner<3, 3>() = noise_.bias_var0 * core::Mat3::Identity();
    }
    P_.topLeftCorner<3, 3>() = u.R;
    P_.topRightCorner<3, 3>().setZero();
    P_.bottomLeftCorner<3, 3>().setZero();
  }

  // From a to b, both inside the reference interval [k-1, k]. The state's covariance by
  // blocks: F = [A B; 0 I] with A = I + dt d(W w)/de and B = -dt W.
  void propagate(std::size_t k, double a, double b) {
    const double dt = b - a;
    if (!(dt > 0.0)) return;
    const RateSample& r0 = ref_[k - 1];
    const RateSample& r1 = ref_[k];
    const double u = (0.5 * (a + b) - r0.t_s) / (r1.t_s - r0.t_s);
    const core::Vec3 w = r0.rate + u * (r1.rate - r0.rate) - x_.tail<3>();
    const core::Vec3 e = x_.head<3>();
    const core::Vec3 e_mid = e + 0.5 * dt * kinematics(e, w).W * w;
    const Kinematics km = kinematics(e_mid, w);
    x_.head<3>() = e + dt * km.W * w;
    core::Mat3 A = core::Mat3::Identity();
    A.col(0) += dt * km.d_roll;
    A.col(1) += dt * km.d_pitch;
    const core::Mat3 B = -dt * km.W;
    const core::Mat3 Paa = P_.topLeftCorner<3, 3>();
    const core::Mat3 Pab = P_.topRightCorner<3, 3>();
    const core::Mat3 Pbb = P_.bottomRightCorner<3, 3>();
    const core::Mat3 Pab_new = A * Pab + B * Pbb;
    core::Mat3 Paa_new = A * Paa * A.transpose() + Pab_new * B.transpose() +
                         B * Pab.transpose() * A.transpose() +
                         noise_.rate_psd * dt * km.W * km.W.transpose();
    Paa_new = 0.5 * (Paa_new + Paa_new.transpose()).eval();
    P_.topLeftCorner<3, 3>() = Paa_new;
    P_.topRightCorner<3, 3>() = Pab_new;
    P_.bottomLeftCorner<3, 3>() = Pab_new.transpose();
    P_.bottomRightCorner<3, 3>() += noise_.bias_psd * dt * core::Mat3::Identity();
  }

  void update(const Used& u, double& l, Pass& out) {
    core::Vec3 z = u.y - x_.head<3>();
    for (int a = 0; a < 3; ++a) z[a] = core::wrapAngle(z[a]);
    const core::Mat3 S = P_.topLeftCorner<3, 3>() + u.R;
    const Eigen::LLT<core::Mat3> llt(S);
    if (llt.info() != Eigen::Success) return;
    const double nis = z.dot(llt.solve(z));
    const double log_det = 2.0 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
    // Huber: beyond kHuberNis the cost grows with the NIS's root, so that a few poses far
    // off (a wrong hypothesis that passed the loop's gate) cannot pull tau; such a frame's
    // update is weighed down the same way (R / w).
    const bool huber = nis > kHuberNis;
    const double cost = huber ? 2.0 * std::sqrt(kHuberNis * nis) - kHuberNis : nis;
    l = -0.5 * (cost + log_det + 3.0 * std::log(2.0 * core::kPi));
    out.nis_sum += nis;
    out.nis.push_back(nis);
    ++out.nis_count;
    const core::Mat3 R = huber ? (u.R / std::sqrt(kHuberNis / nis)).eval() : u.R;
    const Eigen::LLT<core::Mat3> weighed(P_.topLeftCorner<3, 3>() + R);
    if (weighed.info() != Eigen::Success) return;
    const Eigen::Matrix<double, 6, 3> K =
        weighed.solve(P_.leftCols<3>().transpose()).transpose();  // P H^T S^-1
    x_ += K * z;
    for (int a = 0; a < 3; ++a) x_[a] = core::wrapAngle(x_[a]);
    Mat6 IKH = Mat6::Identity();
    IKH.leftCols<3>() -= K;
    P_ = IKH * P_ * IKH.transpose() + K * R * K.transpose();
  }

  const std::vector<RateSample>& ref_;
  Noise noise_;
  Vec6 x_ = Vec6::Zero();
  Mat6 P_ = Mat6::Identity();
};

// The long-run variance of a series (the sum of all its autocovariances): Andrews and
// Monahan's prewhitened Newey-West estimate. An AR(1) fit takes out the lag-one
// correlation, the rest gets a Bartlett kernel with Andrews' AR(1) bandwidth, and the
// result is recoloured by 1 / (1 - rho)^2. Without the prewhitening the kernel misses much
// of a strongly correlated series' variance.
struct LongRunVariance {
  double variance = 0.0;
  int bandwidth = 0;
};

double lagOneCorrelation(const std::vector<double>& s) {
  double s00 = 0.0, s01 = 0.0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    s00 += s[i] * s[i];
    if (i + 1 < s.size()) s01 += s[i] * s[i + 1];
  }
  return s00 > 0.0 ? std::clamp(s01 / s00, -kMaxCorrelation, kMaxCorrelation) : 0.0;
}

LongRunVariance longRunVariance(const std::vector<double>& s) {
  LongRunVariance out;
  if (s.size() < 2) return out;
  const double rho = lagOneCorrelation(s);
  std::vector<double> v(s.size() - 1);
  for (std::size_t i = 1; i < s.size(); ++i) v[i - 1] = s[i] - rho * s[i - 1];
  const double r = lagOneCorrelation(v);
  const double n = static_cast<double>(v.size());
  const double alpha = 4.0 * r * r / ((1.0 - r) * (1.0 - r) * (1.0 + r) * (1.0 + r));
  const double bandwidth = std::min(1.1447 * std::cbrt(alpha * n), n / 2.0);
  out.bandwidth = static_cast<int>(std::floor(bandwidth));
  double m = 0.0;
  for (double x : v) m += x * x;
  for (int lag = 1; lag <= out.bandwidth; ++lag) {
    double gamma = 0.0;
    for (std::size_t i = 0; i + static_cast<std::size_t>(lag) < v.size(); ++i)
      gamma += v[i] * v[i + static_cast<std::size_t>(lag)];
    m += 2.0 * (1.0 - lag / bandwidth) * gamma;
  }
  // v has one term fewer than s: scale its sum back to s's length.
  out.variance = m * static_cast<double>(s.size()) / n / ((1.0 - rho) * (1.0 - rho));
  return out;
}

}  // namespace

double estimateRateNoise(const std::vector<RateSample>& reference) {
  std::vector<double> d;
  for (std::size_t k = 1; k + 1 < reference.size(); ++k) {
    const core::Vec3 s = reference[k + 1].rate - 2.0 * reference[k].rate + reference[k - 1].rate;
    for (int a = 0; a < 3; ++a) d.push_back(s[a]);
  }
  if (d.empty()) return kMinRateNoise;
  const double mid = median(d);
  for (double& v : d) v = std::abs(v - mid);
  return std::max(1.4826 * median(d) / std::sqrt(6.0), kMinRateNoise);
}

TimeOffsetResult estimateTimeOffset(const std::vector<FrameAttitude>& frames,
                                    const std::vector<RateSample>& reference,
                                    const TimeOffsetOptions& options) {
  TimeOffsetResult out;
  out.other_maximum_s = std::numeric_limits<double>::quiet_NaN();
  if (reference.size() < 3) {
    out.error = "the rate log has fewer than three rows";
    return out;
  }
  if (!(options.search_s > 0.0) || !(options.step_s > 0.0) || options.step_s > options.search_s) {
    out.error = "the search needs 0 < step <= range";
    return out;
  }
  std::vector<double> ref_dt;
  for (std::size_t i = 1; i < reference.size(); ++i)
    ref_dt.push_back(reference[i].t_s - reference[i - 1].t_s);
  const double ref_interval = median(ref_dt);
  if (!(ref_interval > 0.0)) {
    out.error = "the rate log's times do not advance";
    return out;
  }
  std::vector<std::pair<double, double>> gaps;
  for (std::size_t i = 1; i < reference.size(); ++i)
    if (reference[i].t_s - reference[i - 1].t_s > kGapIntervals * ref_interval)
      gaps.emplace_back(reference[i - 1].t_s, reference[i].t_s);
  auto crossesGap = [&](double lo, double hi) {
    for (const auto& g : gaps)
      if (g.first < hi && g.second > lo) return true;
    return false;
  };

  // The frames in the fit: each one's window t +- (search + an interval) inside the
  // reference and clear of its gaps.
  const double reach = options.search_s + ref_interval;
  std::vector<Used> used;
  bool skipped = false;
  double previous_t = -std::numeric_limits<double>::infinity();
  for (const FrameAttitude& f : frames) {
    if (!f.valid || !f.measured.asVector().allFinite() || !f.R.allFinite()) continue;
    const double lo = f.t_s - reach, hi = f.t_s + reach;
    if (lo < reference.front().t_s || hi > reference.back().t_s || crossesGap(lo, hi)) {
      skipped = true;
      continue;
    }
    const bool restart = used.empty() || skipped || crossesGap(previous_t - reach, hi);
    used.push_back({f.t_s, f.measured.asVector(), f.R, restart});
    skipped = false;
    previous_t = f.t_s;
  }
  out.frames = used.size();
  if (used.size() < kMinFrames) {
    out.error = "only " + std::to_string(used.size()) +
                " measured frames lie inside the rate log, " + std::to_string(kMinFrames) +
                " needed (each frame's time +- the search range of " +
                std::to_string(options.search_s) + " s must lie inside it, clear of gaps over " +
                std::to_string(static_cast<int>(kGapIntervals)) + " intervals)";
    return out;
  }

  out.rate_noise = options.rate_noise > 0.0 ? options.rate_noise : estimateRateNoise(reference);
  Noise noise;
  noise.rate_psd = out.rate_noise * out.rate_noise * ref_interval;
  noise.bias_psd = options.bias_walk * options.bias_walk;
  noise.bias_var0 = options.initial_bias * options.initial_bias;
  RateFilter filter(reference, noise);

  // The scan.
  const int half = static_cast<int>(std::floor(options.search_s / options.step_s + 1e-9));
  std::size_t best = 0;
  for (int k = -half; k <= half; ++k) {
    const double tau = k * options.step_s;
    out.scan_offset_s.push_back(tau);
    out.scan_log_likelihood.push_back(filter.run(used, tau).total);
    if (out.scan_log_likelihood.back() > out.scan_log_likelihood[best])
      best = out.scan_log_likelihood.size() - 1;
  }
  const std::size_t last = out.scan_log_likelihood.size() - 1;
  if (best == 0 || best == last) {
    out.error = "the best fit lies at the edge of the search (+- " +
                std::to_string(options.search_s) +
                " s): the offset is larger, or the motion does not inform it";
    return out;
  }

  // Golden-section search for the maximum in the scan's best bracket.
  double a = out.scan_offset_s[best - 1], b = out.scan_offset_s[best + 1];
  const double g = (std::sqrt(5.0) - 1.0) / 2.0;
  double c = b - g * (b - a), d = a + g * (b - a);
  double lc = filter.run(used, c).total, ld = filter.run(used, d).total;
  while (b - a > kBracketS) {
    if (lc > ld) {
      b = d;
      d = c;
      ld = lc;
      c = b - g * (b - a);
      lc = filter.run(used, c).total;
    } else {
      a = c;
      c = d;
      lc = ld;
      d = a + g * (b - a);
      ld = filter.run(used, d).total;
    }
  }
  const double tau = 0.5 * (a + b);
  const Pass centre = filter.run(used, tau);

  // The curvature and the per-frame scores, by central differences over h: first at a
  // quarter step, then at the model's own sigma (where L is a parabola to within it).
  double h = 0.25 * options.step_s;
  Pass plus, minus;
  double H = 0.0;
  for (int round = 0; round < 2; ++round) {
    plus = filter.run(used, tau + h);
    minus = filter.run(used, tau - h);
    H = -(plus.total - 2.0 * centre.total + minus.total) / (h * h);
    if (!(H > 0.0)) {
      out.error =
          "the log-likelihood is not curved at its best offset: the motion does not "
          "inform it";
      return out;
    }
    h = std::clamp(1.0 / std::sqrt(H), kBracketS, 0.25 * options.step_s);
  }
  std::vector<double> s(used.size());
  for (std::size_t i = 0; i < used.size(); ++i) s[i] = (plus.l[i] - minus.l[i]) / (2.0 * h);
  const LongRunVariance lr = longRunVariance(s);
  out.bandwidth = lr.bandwidth;
  out.offset_s = tau;
  out.model_sigma_s = 1.0 / std::sqrt(H);
  out.bias = centre.bias;
  out.mean_nis = centre.nis_count > 0 ? centre.nis_sum / centre.nis_count : 0.0;
  // The sandwich, but never below the model's sigma rescaled by the innovations' own size
  // (their median NIS against the chi-square median, 3 dof, which a few far off do not
  // move): the sandwich's estimate from one run's scores is itself noisy, and where the
  // likelihood is nearly flat the scores are all but zero.
  const double scale = median(centre.nis) / kChiSquare3Median;
  out.sigma_s =
      std::max(std::sqrt(std::max(lr.variance, 0.0)) / H, out.model_sigma_s * std::sqrt(scale));
  // The best offset must stand out of the scan: at both ends of the search the
  // log-likelihood lies lower by at least kMinDrop (a 3-sigma drop for a parabola).
  const double drop =
      centre.total - std::max(out.scan_log_likelihood.front(), out.scan_log_likelihood.back());
  if (!std::isfinite(out.sigma_s) || out.sigma_s > options.search_s / 3.0 || !(drop > kMinDrop)) {
    out.error =
        "the rates hardly change over the run, so a time offset cannot be told from a "
        "bias of the rate log (sigma " +
        std::to_string(out.sigma_s) + " s)";
    return out;
  }

  // The highest other local maximum of the scan, clear of the best.
  const double clear = std::max(3.0 * out.sigma_s, 3.0 * options.step_s);
  double other = -std::numeric_limits<double>::infinity();
  for (std::size_t i = 1; i < last; ++i) {
    const std::vector<double>& L = out.scan_log_likelihood;
    if (std::abs(out.scan_offset_s[i] - tau) <= clear) continue;
    if (L[i] > L[i - 1] && L[i] >= L[i + 1] && L[i] > other) {
      other = L[i];
      out.other_maximum_s = out.scan_offset_s[i];
    }
  }
  if (std::isfinite(other)) out.other_maximum_drop = centre.total - other;
  out.ok = true;
  return out;
}

TimeOffsetHalves estimateTimeOffsetHalves(const std::vector<FrameAttitude>& frames,
                                          const std::vector<RateSample>& reference,
                                          const TimeOffsetOptions& options) {
  TimeOffsetHalves out;
  std::vector<double> times;
  for (const FrameAttitude& f : frames)
    if (f.valid) times.push_back(f.t_s);
  if (times.size() < 2 * kMinFrames) {
    out.first.error = out.second.error =
        "fewer than " + std::to_string(2 * kMinFrames) + " measured frames: too few to halve";
    return out;
  }
  const double middle = median(times);
  std::vector<FrameAttitude> a, b;
  for (const FrameAttitude& f : frames) (f.t_s < middle ? a : b).push_back(f);
  out.first = estimateTimeOffset(a, reference, options);
  out.second = estimateTimeOffset(b, reference, options);
  out.ok = out.first.ok && out.second.ok;
  if (out.ok)
    out.difference_sigma =
        std::abs(out.first.offset_s - out.second.offset_s) /
        std::sqrt(out.first.sigma_s * out.first.sigma_s + out.second.sigma_s * out.second.sigma_s);
  return out;
}

}  // namespace tagtruth::firmware
