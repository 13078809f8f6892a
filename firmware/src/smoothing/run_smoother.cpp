#include "smoothing/run_smoother.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>

#include "tagtruth/core/estimation/carried_error.hpp"
#include "tagtruth/core/estimation/mm_euler_attitude.hpp"
#include "tagtruth/core/estimation/multi_model_ekf.hpp"
#include "tagtruth/core/estimation/outlier_gate.hpp"
#include "tagtruth/core/estimation/rigid_body_model.hpp"
#include "tagtruth/core/estimation/rts_smoother.hpp"

namespace tagtruth::firmware {

namespace {

using core::GateDecision;

// The twins' draws (twinDraws): fixed, so a replay repeats.
constexpr std::uint32_t kTwinSeed = 20261217u;

// One forward pass over the recorded measurements with the given decisions; fills the
// step records and whether each measurement went in.
// stale[i]: frame i's time did not advance, so the filter ignored it (its record is
// frame i-1's).
struct Pass {
  std::vector<core::EkfStepRecord> records;
  std::vector<bool> rejected;
  std::vector<bool> stale;
  std::vector<double> log_likelihood;  // MultiModelEkf::stepLogLikelihood per frame
};

void forwardPass(const std::vector<RecordedFrame>& frames, const core::EkfConfig& filter,
                 const std::vector<GateDecision>& decisions, Pass& pass) {
  core::AttitudeEkf ekf(filter);
  std::vector<core::EkfStepRecord>& records = pass.records;
  std::vector<bool>& rejected = pass.rejected;
  records.assign(frames.size(), core::EkfStepRecord{});
  rejected.assign(frames.size(), false);
  pass.stale.assign(frames.size(), false);
  pass.log_likelihood.assign(frames.size(), 0.0);
  const double nis_cap = core::chiSquareQuantile(filter.gate_probability, 3);
  // A revoked measurement is only known one step later: remember the previous index.
  std::size_t previous_used = frames.size();
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const core::AttitudeSample& s = frames[i].sample;
    core::AttitudeMeasurement m;
    if (s.has_measurement) {
      m.angles = s.measured;
      m.R = s.meas_covariance;
      m.strong = s.meas_strong;
    }
    const core::EkfStepResult r =
        ekf.step(frames[i].t_s, s.has_measurement ? &m : nullptr, decisions[i]);
    if (r.stale_timestamp) {
      pass.stale[i] = true;
      rejected[i] = s.has_measurement;
      continue;
    }
    records[i] = ekf.lastRecord();
    pass.log_likelihood[i] =
        r.reinitialised ? 0.0 : core::MultiModelEkf::stepLogLikelihood(r, nis_cap);
    if (r.previous_revoked && previous_used < frames.size()) rejected[previous_used] = true;
    rejected[i] = s.has_measurement && !r.measurement_used;
    if (r.measurement_used) previous_used = i;
  }
}

std::vector<core::SmoothedState> smooth(const Pass& pass) {
  // The filter's steps in order (stale frames left out), smoothed, then mapped back: a
  // stale frame takes the smoothed state of the step before it.
  std::vector<core::EkfStepRecord> steps;
  std::vector<std::size_t> index;
  steps.reserve(pass.records.size());
  index.reserve(pass.records.size());
  for (std::size_t i = 0; i < pass.records.size(); ++i) {
    if (pass.stale[i]) continue;
    steps.push_back(pass.records[i]);
    index.push_back(i);
  }
  std::vector<core::SmoothedState> smoothed_steps(steps.size());
  core::rtsSmooth(steps.data(), steps.size(), smoothed_steps.data());
  std::vector<core::SmoothedState> out(pass.records.size());
  for (std::size_t k = 0; k < steps.size(); ++k) out[index[k]] = smoothed_steps[k];
  for (std::size_t i = 1; i < out.size(); ++i)
    if (pass.stale[i]) out[i] = out[i - 1];
  return out;
}

// The models' smoothed states blended by their likelihoods over the whole run around each
// frame: the forward fading sum (as the live estimator has it) plus the backward one.
std::vector<core::SmoothedState> blend(
    const std::vector<Pass>& passes, const std::vector<std::vector<core::SmoothedState>>& smoothed,
    double memory) {
  const std::size_t n = smoothed[0].size();
  const std::size_t models = passes.size();
  std::vector<std::vector<double>> total(models, std::vector<double>(n, 0.0));
  for (std::size_t j = 0; j < models; ++j) {
    const std::vector<double>& l = passes[j].log_likelihood;
    std::vector<double>& t = total[j];
    double forward = 0.0, backward = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      forward = memory * forward + l[i];
      t[i] = forward;
    }
    for (std::size_t i = n; i-- > 0;) {
      backward = memory * backward + l[i];
      t[i] += backward - l[i];
    }
  }
  std::vector<core::SmoothedState> out(n);
  std::vector<core::ModelMoments> m(models);
  for (std::size_t i = 0; i < n; ++i) {
    double best = -INFINITY;
    for (std::size_t j = 0; j < models; ++j)
      if (smoothed[j][i].valid) best = std::max(best, total[j][i]);
    if (!std::isfinite(best)) continue;
    for (std::size_t j = 0; j < models; ++j)
      m[j] = {&smoothed[j][i].x, &smoothed[j][i].P,
              smoothed[j][i].valid ? std::exp(total[j][i] - best) : 0.0};
    core::SmoothedState& o = out[i];
    o.valid = core::mixModelStates(m.data(), static_cast<int>(models), o.x, o.P);
  }
  return out;
}

// Forward passes of every model with the decisions, smoothed and blended.
std::vector<core::SmoothedState> smoothModels(const std::vector<RecordedFrame>& frames,
                                              const core::EkfConfig& filter,
                                              const std::vector<GateDecision>& decisions,
                                              std::vector<Pass>& passes) {
  const int models = filter.model_mixture ? core::MultiModelEkf::kModels : 1;
  passes.assign(static_cast<std::size_t>(models), Pass{});
  std::vector<std::vector<core::SmoothedState>> smoothed;
  for (int j = 0; j < models; ++j) {
    forwardPass(frames, core::MultiModelEkf::modelConfig(filter, j), decisions,
                passes[static_cast<std::size_t>(j)]);
    smoothed.push_back(smooth(passes[static_cast<std::size_t>(j)]));
  }
  return blend(passes, smoothed, filter.model_memory);
}

// Each measured frame's smoothed residual rho = y - x_s, normalised by its R.
struct Residuals {
  std::vector<double> nis;           // rho^T R^-1 rho (0 where none)
  std::vector<core::Vec3> whitened;  // L^-1 rho with R = L L^T (zero where none)
  std::vector<bool> used;

  // The mean of u_i . u_{i+1} over consecutive frames that both have one: what the
  // residuals still share from one frame to the next.
  [[nodiscard]] double lagOneProduct() const {
    double sum = 0.0, n = 0.0;
    for (std::size_t i = 1; i < used.size(); ++i) {
      if (!used[i] || !used[i - 1]) continue;
      sum += whitened[i].dot(whitened[i - 1]);
      n += 1.0;
    }
    return n > 0.0 ? sum / n : 0.0;
  }
  [[nodiscard]] double meanNis() const {
    double sum = 0.0, n = 0.0;
    for (std::size_t i = 0; i < used.size(); ++i) {
      if (!used[i]) continue;
      sum += nis[i];
      n += 1.0;
    }
    return n > 0.0 ? sum / n : 0.0;
  }
};

Residuals smoothedResiduals(const std::vector<RecordedFrame>& frames,
                            const std::vector<core::SmoothedState>& smoothed,
                            const std::vector<bool>& rejected) {
  Residuals out;
  out.nis.assign(frames.size(), 0.0);
  out.whitened.assign(frames.size(), core::Vec3::Zero());
  out.used.assign(frames.size(), false);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const core::AttitudeSample& s = frames[i].sample;
    if (!s.has_measurement || rejected[i] || !smoothed[i].valid) continue;
    const Eigen::LLT<core::Mat3> R(s.meas_covariance);
    if (R.info() != Eigen::Success) continue;
    const core::Vec3 rho =
        core::EulerAttitudeMeasurementModel::residual(s.measured.asVector(), smoothed[i].x);
    const core::Vec3 u = R.matrixL().solve(rho);
    if (!u.allFinite()) continue;
    out.nis[i] = u.squaredNorm();
    out.whitened[i] = u;
    out.used[i] = true;
  }
  return out;
}

// A twin of the run: every accepted measurement replaced by the smoothed attitude plus an
// error of its own R, AR(1) in time with lag-one correlation phi (0: white), smoothed again
// with the same decisions. draws: one standard normal vector per frame, the same for every
// twin, so that twins of different phi differ in their correlation only.
struct Twin {
  std::vector<RecordedFrame> frames;
  std::vector<core::SmoothedState> smoothed;
  Residuals residuals;
};

Twin smoothedTwin(const std::vector<RecordedFrame>& frames, const core::EkfConfig& filter,
                  const std::vector<GateDecision>& decisions,
                  const std::vector<core::SmoothedState>& smoothed,
                  const std::vector<bool>& rejected, const std::vector<core::Vec3>& draws,
                  double phi) {
  Twin twin;
  twin.frames = frames;
  const double innovation = std::sqrt(1.0 - phi * phi);
  std::vector<core::Vec3> z(frames.size());
  std::vector<bool> used(frames.size(), false);
  double power = 0.0, n = 0.0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    z[i] = i == 0 ? draws[i] : (phi * z[i - 1] + innovation * draws[i]).eval();
    const core::AttitudeSample& s = frames[i].sample;
    used[i] = s.has_measurement && !rejected[i] && smoothed[i].valid;
    if (!used[i]) continue;
    power += z[i].squaredNorm();
    n += 1.0;
  }
  // The draws' power over the run scaled to its expectation (3 per frame): a strongly
  // correlated twin holds only a few independent draws, and their chance size would
  // otherwise pass whole into its excess.
  const double scale = power > 0.0 ? std::sqrt(3.0 * n / power) : 1.0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (!used[i]) continue;
    core::AttitudeSample& s = twin.frames[i].sample;
    const Eigen::LLT<core::Mat3> R(s.meas_covariance);
    if (R.info() != Eigen::Success) continue;
    const core::Vec3 e = R.matrixL() * z[i];
    core::Vec3 y = smoothed[i].x.segment<3>(core::ekf::kAngleIndex) + scale * e;
    for (int k = 0; k < 3; ++k) y[k] = core::wrapAngle(y[k]);
    s.measured = core::Euler321::fromVector(y);
  }
  std::vector<Pass> passes;
  twin.smoothed = smoothModels(twin.frames, filter, decisions, passes);
  twin.residuals = smoothedResiduals(twin.frames, twin.smoothed, rejected);
  return twin;
}

// The fraction of each measurement's R that the smoothed estimate around frame i shares
// with it (docs/filter.md "Error carried from frame to frame"), learnt from the smoothed
// residuals as the filter learns its own from its innovations. The smoothed estimate is
// a weighted average of the measurements around it; a part shared over that span passes
// into it whole and so drops out of the residual rho = y - x_s: its rho^T R^-1 rho is
// then (1 - c) times what white errors of the same R would leave. That white figure is
// not the single-model 3 - tr(R^-1 P_s): the smoother blends models (one follows the
// measurements more closely than its P says for the blend), and the gate's decisions
// shape it too. So it is measured on the run's white twin (whiteTwinResiduals). The
// smoother averages over more frames than the filter, over which less of the error is
// shared, so its c is its own, not the filter's. Both sums fade by the filter's
// forgetting per frame, forwards and backwards, from its prior (c = 0).
std::vector<double> smoothedCarriedFractions(const std::vector<double>& seen,
                                             const std::vector<double>& white) {
  const std::size_t n = seen.size();
  const core::CarriedErrorConfig config;
  std::vector<double> seen_sum(n, 0.0), white_sum(n, 0.0);
  double fs = 0.0, fw = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    fs = config.forgetting * fs + seen[i];
    fw = config.forgetting * fw + white[i];
    seen_sum[i] = fs;
    white_sum[i] = fw;
  }
  double bs = 0.0, bw = 0.0;
  std::vector<double> out(n, 0.0);
  const double prior = 3.0 * config.prior_count;
  for (std::size_t i = n; i-- > 0;) {
    bs = config.forgetting * bs + seen[i];
    bw = config.forgetting * bw + white[i];
    const double t = seen_sum[i] + bs - seen[i] + prior;
    const double w = white_sum[i] + bw - white[i] + prior;
    out[i] = std::clamp(1.0 - t / w, 0.0, config.max_fraction);
  }
  return out;
}

// The run's standard normal draws for its twins (kTwinSeed): one vector per frame.
std::vector<core::Vec3> twinDraws(std::size_t frames) {
  std::mt19937 rng(kTwinSeed);
  std::normal_distribution<double> unit(0.0, 1.0);
  std::vector<core::Vec3> out(frames);
  for (core::Vec3& d : out) d = core::Vec3(unit(rng), unit(rng), unit(rng));
  return out;
}

// In R's metric (tr R^-1 X, summed over a twin's frames): what the carried term of the
// twin's own fractions adds to its smoothed P, and the excess its errors really have over
// that P. Their ratio is what the seen term should be scaled by when the run's errors are
// correlated as the twin's are.
struct TwinExcess {
  double added = 0.0;
  double excess = 0.0;
};

TwinExcess twinExcess(const Twin& twin, const std::vector<core::SmoothedState>& base,
                      const std::vector<double>& white_nis) {
  const std::vector<double> c = smoothedCarriedFractions(twin.residuals.nis, white_nis);
  TwinExcess out;
  for (std::size_t i = 0; i < twin.frames.size(); ++i) {
    if (!twin.residuals.used[i] || !twin.smoothed[i].valid) continue;
    const core::AttitudeSample& s = twin.frames[i].sample;
    const Eigen::LDLT<core::Mat3> R(s.meas_covariance);
    const core::Mat3 P =
        twin.smoothed[i].P.block<3, 3>(core::ekf::kAngleIndex, core::ekf::kAngleIndex);
    const core::Vec3 e = core::EulerAttitudeMeasurementModel::residual(
        base[i].x.segment<3>(core::ekf::kAngleIndex), twin.smoothed[i].x);
    const double excess = e.dot(R.solve(e)) - R.solve(P).trace();
    const double added = R.solve(core::carriedCovariance(c[i], s.carried_reference, P)).trace();
    if (!std::isfinite(excess) || !std::isfinite(added)) continue;
    out.excess += excess;
    out.added += added;
  }
  return out;
}

// The lag-one correlations of the twins the carried term's scale is read from.
constexpr double kTwinCorrelations[] = {0.3, 0.5, 0.7, 0.85, 0.93, 0.97, 0.99};

// The scale of the smoothed carried term, and the lag-one correlation of the twin whose
// residuals look like the run's (docs/filter.md "Smoothed truth").
struct CarriedScale {
  double scale = 1.0;
  double correlation = std::numeric_limits<double>::quiet_NaN();
};

// The seen fractions c count the residuals' deficit against the white twin. That deficit
// is the shared excess only when the error lasts longer than the smoother's span; a shorter
// one loses more from the residuals than it adds to the estimate. Twins with AR(1) errors
// tell them apart: a twin of lag-one correlation phi shows a deficit dt(phi) and a
// lag-one product of its residuals above the white twin's, dL(phi), and their ratio
// g(phi) = dL / dt rises with phi (from about -1.4 at 0.3 to -0.2 at 0.99 on the unit
// test's runs). The run's own ratio picks phi; the twin's true excess over its added term
// there is the scale, at most 1. Above 1 (1.1 at phi 0.99: the deficit a little short of
// the excess) would be right for an error lasting the whole run, but the residuals cannot
// tell that from an R larger than the errors, which leaves the same deficit with the white
// residuals' own correlation and wants less sigma, not more; there the term stays whole.
CarriedScale carriedScale(const std::vector<RecordedFrame>& frames, const core::EkfConfig& filter,
                          const std::vector<GateDecision>& decisions,
                          const std::vector<core::SmoothedState>& smoothed,
                          const std::vector<bool>& rejected, const std::vector<core::Vec3>& draws,
                          const Residuals& seen, const Twin& white) {
  CarriedScale out;
  const double white_t = white.residuals.meanNis();
  const double white_l = white.residuals.lagOneProduct();
  const double dt = seen.meanNis() - white_t;
  if (!(dt < 0.0)) return out;  // no deficit: no carried term to scale
  const double g_seen = (seen.lagOneProduct() - white_l) / dt;
  if (!std::isfinite(g_seen)) return out;
  constexpr std::size_t kTwins = std::size(kTwinCorrelations);
  double g[kTwins], k[kTwins];
  for (std::size_t j = 0; j < kTwins; ++j) {
    const Twin t =
        smoothedTwin(frames, filter, decisions, smoothed, rejected, draws, kTwinCorrelations[j]);
    const TwinExcess x = twinExcess(t, smoothed, white.residuals.nis);
    const double twin_dt = t.residuals.meanNis() - white_t;
    g[j] = twin_dt < 0.0 ? (t.residuals.lagOneProduct() - white_l) / twin_dt : 0.0;
    k[j] = x.added > 0.0 ? std::min(x.excess / x.added, 1.0) : 1.0;
  }
  if (g_seen <= g[0]) return {k[0], kTwinCorrelations[0]};
  if (g_seen >= g[kTwins - 1]) return {k[kTwins - 1], kTwinCorrelations[kTwins - 1]};
  // The bracket nearest the long-correlated end, which keeps more of the term.
  for (std::size_t j = kTwins - 1; j-- > 0;) {
    if (!(g[j] <= g_seen && g_seen <= g[j + 1]) || !(g[j + 1] > g[j])) continue;
    const double u = (g_seen - g[j]) / (g[j + 1] - g[j]);
    return {k[j] + u * (k[j + 1] - k[j]),
            kTwinCorrelations[j] + u * (kTwinCorrelations[j + 1] - kTwinCorrelations[j])};
  }
  return out;
}

// The prior disagreement: the mean rotation from the image-only poses to the measured ones
// over the frames that used the pivot prior, in C. Without a pivot error it is noise about
// zero; a pivot error turns every such measurement by about the same rotation in C (the
// rotation the solve needs to fit the tags at the translation the prior sets), which no
// residual shows and the smoother cannot average. The frames' errors are correlated, so
// the mean's covariance comes from batch means (kPriorBatches stretches of consecutive
// frames); what the mean's square exceeds it by (the positive part) is that shared
// rotation's covariance. It is counted whether or not the mean stands out of that scatter
// in one run: on the hard preset a shared rotation of 0.045 deg is there in every run (the
// same in all 20), yet its T^2 against the run's own batch scatter is only 4.3, about what
// noise alone gives, because the image-only poses' own error wanders slowly. A test at
// T^2's 0.99 quantile counted it in none of them. Without a pivot error the positive part
// adds about the mean's own sigma (0.0003 deg on the default preset, where the smoothed
// sigma is 0.003 deg). The image-only poses carry their own small-tag bias: the term counts
// the two's disagreement, not which is right, so it errs on the cautious side.
constexpr int kPriorBatches = 16;
constexpr int kPriorMinFramesPerBatch = 8;

struct PriorDisagreement {
  std::uint64_t frames = 0;  // 0: too few to tell
  core::Vec3 mean = core::Vec3::Zero();
  core::Mat3 mean_cov = core::Mat3::Zero();
  double t2 = 0.0;                         // the mean against its covariance
  core::Mat3 excess = core::Mat3::Zero();  // in C, rad^2
  double largest_rad = 0.0;                // the root of excess's largest eigenvalue
};

PriorDisagreement priorDisagreement(const std::vector<RecordedFrame>& frames) {
  PriorDisagreement d;
  std::vector<const core::Vec3*> r;
  r.reserve(frames.size());
  for (const RecordedFrame& f : frames)
    if (f.prior_vs_image && f.prior_rotation_C.allFinite()) r.push_back(&f.prior_rotation_C);
  const std::size_t n = r.size();
  if (n < static_cast<std::size_t>(kPriorBatches * kPriorMinFramesPerBatch)) return d;
  std::array<core::Vec3, kPriorBatches> batch{};
  for (std::size_t k = 0; k < kPriorBatches; ++k) {
    const std::size_t begin = k * n / kPriorBatches, end = (k + 1) * n / kPriorBatches;
    core::Vec3 sum = core::Vec3::Zero();
    for (std::size_t i = begin; i < end; ++i) sum += *r[i];
    batch[k] = sum / static_cast<double>(end - begin);
    d.mean += batch[k];
  }
  d.mean /= kPriorBatches;
  for (const core::Vec3& b : batch) d.mean_cov.noalias() += (b - d.mean) * (b - d.mean).transpose();
  d.mean_cov /= static_cast<double>(kPriorBatches * (kPriorBatches - 1));
  d.frames = n;
  if (const Eigen::LDLT<core::Mat3> ldlt(d.mean_cov);
      ldlt.info() == Eigen::Success && ldlt.isPositive())
    d.t2 = d.mean.dot(ldlt.solve(d.mean));
  const Eigen::SelfAdjointEigenSolver<core::Mat3> eig(d.mean * d.mean.transpose() - d.mean_cov);
  const core::Vec3 lambda = eig.eigenvalues().cwiseMax(0.0);
  d.excess = eig.eigenvectors() * lambda.asDiagonal() * eig.eigenvectors().transpose();
  d.largest_rad = std::sqrt(lambda.maxCoeff());
  return d;
}

}  // namespace

void RunRecorder::onFrame(const hal::Frame& frame, const core::DetectionSet& /*detections*/,
                          const core::BodyPoseResult& pose, const core::AttitudeSample& sample) {
  RecordedFrame f;
  if (frame.name != nullptr) f.name = frame.name;
  if (sample.has_measurement && pose.ok && pose.pivot_used) {
    f.prior_vs_image = true;
    f.prior_rotation_C = core::logSO3(pose.R_CB * pose.R_CB_image.transpose());
    f.R_CB = pose.R_CB;
  }
  // The CSV's times: the loop's, [camera] time_offset_s included (the sample's
  // mid-exposure time is the capture time plus that offset).
  const std::int64_t offset_ns = sample.mid_exposure_ns - frame.capture_time_ns;
  f.t_s = static_cast<double>(sample.mid_exposure_ns) * 1e-9;
  f.utc_s = sample.capture_utc_ns != 0
                ? static_cast<double>(sample.capture_utc_ns + offset_ns) * 1e-9
                : std::numeric_limits<double>::quiet_NaN();
  f.sample = sample;
  frames_.push_back(std::move(f));
}

std::vector<SmoothedEstimate> smoothRun(const std::vector<RecordedFrame>& frames,
                                        const core::EkfConfig& filter, SmoothingStats& stats,
                                        SmoothingOptions options) {
  stats = SmoothingStats{};
  std::vector<GateDecision> decisions(frames.size(), GateDecision::kAuto);
  std::vector<Pass> passes;
  std::vector<core::SmoothedState> smoothed = smoothModels(frames, filter, decisions, passes);
  // The forward outliers as the manoeuvring model saw them.
  const std::vector<bool> forward_rejected = passes[0].rejected;

  // Revisit every decision against the smoothed estimate.
  const double threshold = core::chiSquareQuantile(filter.gate_probability, 3);
  const core::OutlierGateConfig range{filter.gate, threshold, filter.gate_sigma,
                                      filter.tower_limit_rad};
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const core::AttitudeSample& s = frames[i].sample;
    if (!s.has_measurement) continue;
    ++stats.measurements;
    const bool was_rejected = forward_rejected[i];
    if (was_rejected) ++stats.forward_outliers;
    if (!smoothed[i].valid) continue;
    if (core::checkMeasurementRange(s.measured, range) != core::OutlierReason::kNone) continue;
    const core::Vec3 r =
        core::EulerAttitudeMeasurementModel::residual(s.measured.asVector(), smoothed[i].x);
    const core::Mat3 S = s.meas_covariance + smoothed[i].P.topLeftCorner<3, 3>();
    const bool agrees = core::normalisedInnovationSquared(r, S) <= threshold;
    if (was_rejected && agrees) {
      decisions[i] = GateDecision::kForceAccept;
      ++stats.taken_back;
    } else if (!was_rejected && !agrees) {
      decisions[i] = GateDecision::kForceReject;
      ++stats.newly_rejected;
    } else {
      decisions[i] = was_rejected ? GateDecision::kForceReject : GateDecision::kForceAccept;
    }
  }
  smoothed = smoothModels(frames, filter, decisions, passes);
  const std::vector<bool>& rejected = passes[0].rejected;
  std::vector<double> carried(frames.size(), 0.0);
  if (options.carried_error) {
    const std::vector<core::Vec3> draws = twinDraws(frames.size());
    const Residuals seen = smoothedResiduals(frames, smoothed, rejected);
    const Twin white = smoothedTwin(frames, filter, decisions, smoothed, rejected, draws, 0.0);
    carried = smoothedCarriedFractions(seen.nis, white.residuals.nis);
    if (options.correlated_twins) {
      const CarriedScale k =
          carriedScale(frames, filter, decisions, smoothed, rejected, draws, seen, white);
      for (double& c : carried) c = std::min(k.scale * c, core::CarriedErrorConfig{}.max_fraction);
      stats.carried_scale = k.scale;
      stats.twin_correlation = k.correlation;
    }
  }
  double carried_sum = 0.0;
  PriorDisagreement prior;
  if (options.prior_disagreement) prior = priorDisagreement(frames);
  stats.prior_frames = prior.frames;
  stats.prior_t2 = prior.t2;
  stats.prior_rotation_mean_C = prior.mean;
  stats.prior_rotation_sigma_C = prior.mean_cov.diagonal().cwiseMax(0.0).cwiseSqrt();
  stats.prior_added_rad = prior.largest_rad;
  core::Mat3 R_CB = core::Mat3::Identity();  // the latest prior-using measurement's
  SmoothingStats::SigmaBudget budget;        // sums of the parts' variances

  std::vector<SmoothedEstimate> out(frames.size());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const core::SmoothedState& st = smoothed[i];
    SmoothedEstimate& e = out[i];
    e.outlier = frames[i].sample.has_measurement && rejected[i];
    if (e.outlier) ++stats.smoothed_outliers;
    if (!st.valid) continue;
    e.valid = true;
    e.attitude = core::Euler321::fromVector(st.x.segment<3>(core::ekf::kAngleIndex));
    e.body_rates = st.x.segment<3>(core::ekf::kRateIndex);
    // The measurements' shared bias stays in the smoothed estimate too, and so does the
    // part of their error the frames it averages share.
    const core::AttitudeSample& s = frames[i].sample;
    const core::Mat3 P = st.P.block<3, 3>(core::ekf::kAngleIndex, core::ekf::kAngleIndex);
    e.carried_fraction = carried[i];
    carried_sum += carried[i];
    ++stats.smoothed_frames;
    const core::Mat3 carried_cov = core::carriedCovariance(carried[i], s.carried_reference, P);
    e.attitude_covariance = P + s.systematic_covariance + carried_cov;
    budget.smoothing += P.diagonal();
    budget.pivot += s.systematic_covariance.diagonal();
    budget.carried += carried_cov.diagonal();
    if (frames[i].prior_vs_image) R_CB = frames[i].R_CB;
    // The prior's shared rotation where the estimate rests on prior-using measurements (the
    // systematic part is theirs, held through frames without one): w in B is R_CB^T of it.
    if (prior.frames > 0 && !s.systematic_covariance.isZero(0.0)) {
      const core::Mat3 E = core::eulerFromBodyMatrix(st.x.segment<3>(core::ekf::kAngleIndex));
      const core::Mat3 A = E * R_CB.transpose();
      const core::Mat3 prior_cov = A * prior.excess * A.transpose();
      e.attitude_covariance += prior_cov;
      budget.prior += prior_cov.diagonal();
    }
    e.sigma_attitude = e.attitude_covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
    e.sigma_body_rates = st.P.block<3, 3>(core::ekf::kRateIndex, core::ekf::kRateIndex)
                             .diagonal()
                             .cwiseMax(0.0)
                             .cwiseSqrt();
  }
  stats.mean_carried_fraction =
      stats.smoothed_frames > 0 ? carried_sum / static_cast<double>(stats.smoothed_frames) : 0.0;
  if (stats.smoothed_frames > 0) {
    const double n = static_cast<double>(stats.smoothed_frames);
    for (core::Vec3* part : {&budget.smoothing, &budget.pivot, &budget.carried, &budget.prior})
      *part = (*part / n).cwiseMax(0.0).cwiseSqrt();
    stats.budget = budget;
  }
  return out;
}

bool wholeRunPivot(const core::PivotEstimator& pivot, PivotConfig& held) {
  if (pivot.known() || pivot.moves() != 0 || pivot.prior() == nullptr) return false;
  held.body_m = pivot.pivotInBody();
  held.camera_m = pivot.pivotInCamera();
  held.covariance = pivot.covariance();
  held.refine = false;  // held as given for the whole pass
  return true;
}

}  // namespace tagtruth::firmware
