#include "smoothing/run_smoother.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "tagtruth/core/estimation/carried_error.hpp"
#include "tagtruth/core/estimation/mm_euler_attitude.hpp"
#include "tagtruth/core/estimation/multi_model_ekf.hpp"
#include "tagtruth/core/estimation/outlier_gate.hpp"
#include "tagtruth/core/estimation/rts_smoother.hpp"

namespace tagtruth::firmware {

namespace {

using core::GateDecision;

// The white twin's draws (whiteTwinResiduals): fixed, so a replay repeats.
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

// Each measured frame's normalised smoothed residual rho^T R^-1 rho (0 where none).
std::vector<double> normalisedResiduals(const std::vector<RecordedFrame>& frames,
                                        const std::vector<core::SmoothedState>& smoothed,
                                        const std::vector<bool>& rejected) {
  std::vector<double> out(frames.size(), 0.0);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const core::AttitudeSample& s = frames[i].sample;
    if (!s.has_measurement || rejected[i] || !smoothed[i].valid) continue;
    const Eigen::LDLT<core::Mat3> R(s.meas_covariance);
    if (R.info() != Eigen::Success || !(R.vectorD().minCoeff() > 0.0)) continue;
    const core::Vec3 rho =
        core::EulerAttitudeMeasurementModel::residual(s.measured.asVector(), smoothed[i].x);
    const double t = rho.dot(R.solve(rho));
    if (std::isfinite(t)) out[i] = t;
  }
  return out;
}

// The same run's twin with white measurement errors: every accepted measurement replaced
// by the smoothed attitude plus an error drawn from its own R, smoothed again with the same
// decisions. Its residuals are what the smoother leaves of errors no two frames share.
std::vector<double> whiteTwinResiduals(const std::vector<RecordedFrame>& frames,
                                       const core::EkfConfig& filter,
                                       const std::vector<GateDecision>& decisions,
                                       const std::vector<core::SmoothedState>& smoothed,
                                       const std::vector<bool>& rejected) {
  std::vector<RecordedFrame> twin = frames;
  std::mt19937 rng(kTwinSeed);
  std::normal_distribution<double> unit(0.0, 1.0);
  for (std::size_t i = 0; i < twin.size(); ++i) {
    core::AttitudeSample& s = twin[i].sample;
    if (!s.has_measurement || rejected[i] || !smoothed[i].valid) continue;
    const Eigen::LLT<core::Mat3> R(s.meas_covariance);
    if (R.info() != Eigen::Success) continue;
    const core::Vec3 z(unit(rng), unit(rng), unit(rng));
    core::Vec3 y = smoothed[i].x.segment<3>(core::ekf::kAngleIndex) + R.matrixL() * z;
    for (int k = 0; k < 3; ++k) y[k] = core::wrapAngle(y[k]);
    s.measured = core::Euler321::fromVector(y);
  }
  std::vector<Pass> passes;
  const std::vector<core::SmoothedState> twin_smoothed =
      smoothModels(twin, filter, decisions, passes);
  return normalisedResiduals(twin, twin_smoothed, rejected);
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

}  // namespace

void RunRecorder::onFrame(const hal::Frame& frame, const core::DetectionSet& /*detections*/,
                          const core::BodyPoseResult& /*pose*/,
                          const core::AttitudeSample& sample) {
  RecordedFrame f;
  if (frame.name != nullptr) f.name = frame.name;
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
                                        bool carried_error) {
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
  const std::vector<double> carried =
      carried_error ? smoothedCarriedFractions(
                          normalisedResiduals(frames, smoothed, rejected),
                          whiteTwinResiduals(frames, filter, decisions, smoothed, rejected))
                    : std::vector<double>(frames.size(), 0.0);
  double carried_sum = 0.0;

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
    e.attitude_covariance =
        P + s.systematic_covariance + core::carriedCovariance(carried[i], s.carried_reference, P);
    e.sigma_attitude = e.attitude_covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
    e.sigma_body_rates = st.P.block<3, 3>(core::ekf::kRateIndex, core::ekf::kRateIndex)
                             .diagonal()
                             .cwiseMax(0.0)
                             .cwiseSqrt();
  }
  stats.mean_carried_fraction =
      stats.smoothed_frames > 0 ? carried_sum / static_cast<double>(stats.smoothed_frames) : 0.0;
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
