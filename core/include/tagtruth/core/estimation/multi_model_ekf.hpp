// Three attitude EKFs side by side, for quiet motion, manoeuvres and what lies between,
// blended by their recent likelihoods: a multiple-model estimator (Magill 1965; Bar-Shalom, Li and
// Kirubarajan, "Estimation with Applications to Tracking and Navigation", 2001, sec. 11.6)
// with a fading memory of the likelihoods instead of the cumulative one, so that neither
// model locks in.
//
// Why: one angular-jerk spectral density cannot suit every regime. The one a fast slew
// with reversals needs (EkfConfig::accel_psd) lets the filter follow every frame's noise
// in slow wobble; a small one smooths slow wobble but lags a slew. The manoeuvring model
// uses accel_psd, the quiet one accel_psd * quiet_accel_ratio, the middle one accel_psd *
// sqrt(quiet_accel_ratio) (the geometric mean of the two); the quiet and middle ones use
// angle_psd * quiet_angle_ratio. Everything else is shared. The middle model carries the
// steady parts of fast slews, which the quiet one lags and the manoeuvring one does not
// smooth (bench_filter_mc fast: smoothed RMS 0.67-0.74 of raw with two models, 0.53-0.55
// with three).
// Each model is a complete AttitudeEkf with its own gate, look-back and recovery.
//
// Each step, model j's innovation log-likelihood -1/2 (min(NIS, gate) + log det S) is
// added to a sum that fades by model_memory per step (about ten frames); the weights are
// w_j ~ exp(sum_j). The output is the moment-matched mixture: x = sum w_j x_j (angles
// about the heavier model's), P = sum w_j (P_j + d_j d_j^T), d_j = x_j - x. A model
// that has no state yet has weight 0.
#pragma once

#include <array>
#include <cstdint>

#include "tagtruth/core/estimation/attitude_ekf.hpp"

namespace tagtruth::core {

// One model's state in a mixture: its mean, covariance and (unnormalised) weight; a model
// with weight 0 (or no state) is left out.
struct ModelMoments {
  const ekf::StateVector* x = nullptr;
  const ekf::StateMatrix* P = nullptr;
  double weight = 0.0;
};

// The moment-matched mixture of the models: x = sum w_j x_j, P = sum w_j (P_j + d_j d_j^T)
// with the weights normalised and d_j = x_j - x, the angle differences taken about the
// heaviest model's state and wrapped. Used by the live blend, the replay smoother and the
// fixed-lag smoother alike. False (x, P untouched) when no weight is positive.
bool mixModelStates(const ModelMoments* models, int count, ekf::StateVector& x,
                    ekf::StateMatrix& P);

class MultiModelEkf {
 public:
  static constexpr int kModels = 3;
  static constexpr int kManoeuvre = 0;
  static constexpr int kQuiet = 1;
  static constexpr int kMiddle = 2;

  // config.model_mixture false: the manoeuvring model alone (the others are not stepped).
  // (The key's name is older than the third model: true runs all kModels.)
  explicit MultiModelEkf(const EkfConfig& config = EkfConfig{});

  // The configuration of model j (kManoeuvre: config as given; kQuiet, kMiddle: accel_psd
  // and angle_psd scaled).
  [[nodiscard]] static EkfConfig modelConfig(const EkfConfig& config, int j);
  // Model j's step log-likelihood for the blend (0 without an innovation).
  [[nodiscard]] static double stepLogLikelihood(const EkfStepResult& r, double nis_cap);

  void reset();
  // Steps every model. The result is the heavier model's (after this step's weights).
  EkfStepResult step(double t_s, const AttitudeMeasurement* measurement);

  [[nodiscard]] Euler321 predictAttitude(double t_s) const;
  [[nodiscard]] bool initialised() const { return initialised_; }
  [[nodiscard]] const ekf::StateVector& state() const { return x_; }
  [[nodiscard]] const ekf::StateMatrix& covariance() const { return P_; }
  [[nodiscard]] double stateTime() const {
    return models_[static_cast<std::size_t>(dominant_)].stateTime();
  }
  [[nodiscard]] const EkfConfig& config() const { return config_; }

  [[nodiscard]] Euler321 attitude() const;
  [[nodiscard]] Vec3 bodyRates() const;
  [[nodiscard]] Vec3 eulerRates() const;
  [[nodiscard]] Vec3 sigmaAttitude() const;
  [[nodiscard]] Vec3 sigmaBodyRates() const;
  [[nodiscard]] Mat3 attitudeCovariance() const;
  [[nodiscard]] Mat3 rateCovariance() const;  // of [p q r]

  [[nodiscard]] const AttitudeEkf& model(int j) const {
    return models_[static_cast<std::size_t>(j)];
  }
  [[nodiscard]] double weight(int j) const { return weights_[static_cast<std::size_t>(j)]; }
  [[nodiscard]] int dominantModel() const { return dominant_; }
  [[nodiscard]] std::uint32_t staleTimestampCount() const {
    return model(kManoeuvre).staleTimestampCount();
  }
  // Re-initialisations of the manoeuvring model (the quiet model's own: model(kQuiet)).
  [[nodiscard]] std::uint32_t reinitialisationCount() const;

 private:
  void combine();

  EkfConfig config_;
  int model_count_ = kModels;
  double nis_cap_ = 16.266;
  std::array<AttitudeEkf, kModels> models_;
  std::array<double, kModels> log_likelihood_{};
  std::array<double, kModels> weights_{};
  int dominant_ = kManoeuvre;
  bool initialised_ = false;
  ekf::StateVector x_ = ekf::StateVector::Zero();
  ekf::StateMatrix P_ = ekf::StateMatrix::Zero();
};

}  // namespace tagtruth::core
