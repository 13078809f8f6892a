#include "tagtruth/core/multi_model_ekf.hpp"

#include <algorithm>
#include <cmath>

namespace tagtruth::core {

EkfConfig MultiModelEkf::modelConfig(const EkfConfig& config, int j) {
  EkfConfig c = config;
  if (j == kQuiet) c.accel_psd = config.accel_psd * config.quiet_accel_ratio;
  return c;
}

double MultiModelEkf::stepLogLikelihood(const EkfStepResult& r, double nis_cap) {
  if (!r.innovation_valid) return 0.0;
  // Capped at the gate: one outlier should not decide which motion model is right.
  return -0.5 * (std::min(r.nis, nis_cap) + r.log_det_S);
}

MultiModelEkf::MultiModelEkf(const EkfConfig& config)
    : config_(config),
      model_count_(config.two_models ? kModels : 1),
      nis_cap_(chiSquareQuantile(std::clamp(config.gate_probability, 1e-6, 1.0 - 1e-12), 3)),
      models_{AttitudeEkf(modelConfig(config, kManoeuvre)),
              AttitudeEkf(modelConfig(config, kQuiet))} {
  weights_.fill(0.0);
  weights_[kManoeuvre] = 1.0;
}

void MultiModelEkf::reset() {
  for (AttitudeEkf& m : models_) m.reset();
  log_likelihood_.fill(0.0);
  weights_.fill(0.0);
  weights_[kManoeuvre] = 1.0;
  dominant_ = kManoeuvre;
  initialised_ = false;
}

std::uint32_t MultiModelEkf::reinitialisationCount() const {
  // The manoeuvring model runs always and follows every motion; the quiet one may restart
  // on its own during a slew (its recovery) while the blend carries on.
  return models_[kManoeuvre].reinitialisationCount();
}

EkfStepResult MultiModelEkf::step(double t_s, const AttitudeMeasurement* measurement) {
  std::array<EkfStepResult, kModels> results{};
  for (int j = 0; j < model_count_; ++j) {
    const auto i = static_cast<std::size_t>(j);
    results[i] = models_[i].step(t_s, measurement);
    if (results[i].stale_timestamp) continue;
    log_likelihood_[i] =
        config_.model_memory * log_likelihood_[i] + stepLogLikelihood(results[i], nis_cap_);
    if (results[i].reinitialised || !models_[i].initialised()) log_likelihood_[i] = 0.0;
  }
  combine();
  EkfStepResult out = results[static_cast<std::size_t>(dominant_)];
  out.initialised = initialised_;
  return out;
}

void MultiModelEkf::combine() {
  // Weights from the faded log-likelihoods of the models that have a state.
  double best = -INFINITY;
  for (int j = 0; j < model_count_; ++j)
    if (models_[static_cast<std::size_t>(j)].initialised())
      best = std::max(best, log_likelihood_[static_cast<std::size_t>(j)]);
  initialised_ = std::isfinite(best);
  double total = 0.0;
  for (int j = 0; j < kModels; ++j) {
    const auto i = static_cast<std::size_t>(j);
    weights_[i] =
        (j < model_count_ && models_[i].initialised()) ? std::exp(log_likelihood_[i] - best) : 0.0;
    total += weights_[i];
  }
  if (!initialised_ || !(total > 0.0)) {
    weights_.fill(0.0);
    weights_[kManoeuvre] = 1.0;
    dominant_ = kManoeuvre;
    x_ = models_[kManoeuvre].state();
    P_ = models_[kManoeuvre].covariance();
    return;
  }
  for (double& w : weights_) w /= total;
  dominant_ = weights_[kQuiet] > weights_[kManoeuvre] ? kQuiet : kManoeuvre;
  // Moment-matched mixture; angle differences taken about the dominant model's state.
  const ekf::StateVector& ref = models_[static_cast<std::size_t>(dominant_)].state();
  std::array<ekf::StateVector, kModels> d{};
  ekf::StateVector mean_offset = ekf::StateVector::Zero();
  for (int j = 0; j < model_count_; ++j) {
    const auto i = static_cast<std::size_t>(j);
    if (weights_[i] == 0.0) continue;
    d[i] = models_[i].state() - ref;
    d[i](ekf::kRoll) = wrapAngle(d[i](ekf::kRoll));
    d[i](ekf::kYaw) = wrapAngle(d[i](ekf::kYaw));
    mean_offset += weights_[i] * d[i];
  }
  x_ = ref + mean_offset;
  x_(ekf::kRoll) = wrapAngle(x_(ekf::kRoll));
  x_(ekf::kYaw) = wrapAngle(x_(ekf::kYaw));
  P_.setZero();
  for (int j = 0; j < model_count_; ++j) {
    const auto i = static_cast<std::size_t>(j);
    if (weights_[i] == 0.0) continue;
    const ekf::StateVector e = d[i] - mean_offset;
    P_ += weights_[i] * models_[i].covariance();
    P_.noalias() += weights_[i] * (e * e.transpose());
  }
}

Euler321 MultiModelEkf::predictAttitude(double t_s) const {
  return models_[static_cast<std::size_t>(dominant_)].predictAttitude(t_s);
}

Euler321 MultiModelEkf::attitude() const {
  return Euler321::fromVector(x_.segment<ekf::kAngleSize>(ekf::kAngleIndex));
}

Vec3 MultiModelEkf::bodyRates() const {
  return x_.segment<ekf::kRateSize>(ekf::kRateIndex);
}

Vec3 MultiModelEkf::eulerRates() const {
  return eulerRatesFromBodyRates(x_.segment<ekf::kAngleSize>(ekf::kAngleIndex), bodyRates());
}

Vec3 MultiModelEkf::sigmaAttitude() const {
  return P_.diagonal().segment<ekf::kAngleSize>(ekf::kAngleIndex).cwiseMax(0.0).cwiseSqrt();
}

Vec3 MultiModelEkf::sigmaBodyRates() const {
  return P_.diagonal().segment<ekf::kRateSize>(ekf::kRateIndex).cwiseMax(0.0).cwiseSqrt();
}

Mat3 MultiModelEkf::attitudeCovariance() const {
  return P_.block<ekf::kAngleSize, ekf::kAngleSize>(ekf::kAngleIndex, ekf::kAngleIndex);
}

Mat3 MultiModelEkf::rateCovariance() const {
  return P_.block<ekf::kRateSize, ekf::kRateSize>(ekf::kRateIndex, ekf::kRateIndex);
}

}  // namespace tagtruth::core
