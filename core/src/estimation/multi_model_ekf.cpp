#include "tagtruth/core/estimation/multi_model_ekf.hpp"

#include <algorithm>
#include <cmath>

namespace tagtruth::core {

EkfConfig MultiModelEkf::modelConfig(const EkfConfig& config, int j) {
  EkfConfig c = config;
  if (j == kQuiet) {
    c.accel_psd = config.accel_psd * config.quiet_accel_ratio;
    c.angle_psd = config.angle_psd * config.quiet_angle_ratio;
  } else if (j == kMiddle) {
    c.accel_psd = config.accel_psd * std::sqrt(config.quiet_accel_ratio);
    c.angle_psd = config.angle_psd * config.quiet_angle_ratio;
  }
  return c;
}

double MultiModelEkf::stepLogLikelihood(const EkfStepResult& r, double nis_cap) {
  if (!r.innovation_valid) return 0.0;
  // Capped at the gate: one outlier should not decide which motion model is right.
  return -0.5 * (std::min(r.nis, nis_cap) + r.log_det_S);
}

MultiModelEkf::MultiModelEkf(const EkfConfig& config)
    : config_(config),
      model_count_(config.model_mixture ? kModels : 1),
      nis_cap_(chiSquareQuantile(std::clamp(config.gate_probability, 1e-6, 1.0 - 1e-12), 3)),
      models_{AttitudeEkf(modelConfig(config, kManoeuvre)),
              AttitudeEkf(modelConfig(config, kQuiet)), AttitudeEkf(modelConfig(config, kMiddle))} {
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
  dominant_ =
      static_cast<int>(std::max_element(weights_.begin(), weights_.end()) - weights_.begin());
  std::array<ModelMoments, kModels> m{};
  for (int j = 0; j < model_count_; ++j) {
    const auto i = static_cast<std::size_t>(j);
    m[i] = {&models_[i].state(), &models_[i].covariance(), weights_[i]};
  }
  (void)mixModelStates(m.data(), model_count_, x_, P_);
}

bool mixModelStates(const ModelMoments* models, int count, ekf::StateVector& x,
                    ekf::StateMatrix& P) {
  double total = 0.0;
  int ref = -1;
  for (int j = 0; j < count; ++j) {
    if (!(models[j].weight > 0.0)) continue;
    total += models[j].weight;
    if (ref < 0 || models[j].weight > models[ref].weight) ref = j;
  }
  if (ref < 0) return false;
  const ekf::StateVector& origin = *models[ref].x;
  ekf::StateVector mean = ekf::StateVector::Zero();
  for (int j = 0; j < count; ++j) {
    if (!(models[j].weight > 0.0)) continue;
    ekf::StateVector d = *models[j].x - origin;
    d(ekf::kRoll) = wrapAngle(d(ekf::kRoll));
    d(ekf::kYaw) = wrapAngle(d(ekf::kYaw));
    mean += (models[j].weight / total) * d;
  }
  ekf::StateMatrix cov = ekf::StateMatrix::Zero();
  for (int j = 0; j < count; ++j) {
    if (!(models[j].weight > 0.0)) continue;
    const double w = models[j].weight / total;
    ekf::StateVector e = *models[j].x - origin;
    e(ekf::kRoll) = wrapAngle(e(ekf::kRoll));
    e(ekf::kYaw) = wrapAngle(e(ekf::kYaw));
    e -= mean;
    cov += w * *models[j].P;
    cov.noalias() += w * (e * e.transpose());
  }
  x = origin + mean;
  x(ekf::kRoll) = wrapAngle(x(ekf::kRoll));
  x(ekf::kYaw) = wrapAngle(x(ekf::kYaw));
  P = cov;
  return true;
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
