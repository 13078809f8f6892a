#include "tagtruth/core/estimation/attitude_ekf.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

#include "tagtruth/core/estimation/mm_euler_attitude.hpp"

namespace tagtruth::core {

namespace {

using ekf::StateMatrix;
using ekf::StateVector;
using Mm = EulerAttitudeMeasurementModel;

// Sub-steps are capped so a huge configured reinit_gap_s cannot make one step unbounded.
constexpr int kMaxSubsteps = 200;
// Terms of the Taylor series of exp(F h) and of Van Loan's integral: through h^5, exact
// for the nilpotent angle <- rate <- acceleration chain (F^3 of the chain is zero) and for
// its Qd up to the h^5/20 term of the angles.
constexpr int kSeriesTerms = 5;

// The initialising fit's parameters: angle, angle rate and angle acceleration at the
// newest measurement's time, three each.
constexpr int kMaxFitParams = 9;
using FitMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxFitParams, kMaxFitParams>;
using FitVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxFitParams, 1>;
using FitParams = Eigen::Matrix<double, kMaxFitParams, 1>;

void wrapAngles(StateVector& x) {
  x(ekf::kRoll) = wrapAngle(x(ekf::kRoll));
  x(ekf::kYaw) = wrapAngle(x(ekf::kYaw));
}

void symmetrise(StateMatrix& P) {
  const StateMatrix Pt = P.transpose();
  P = 0.5 * (P + Pt);
}

int substepCount(double dt_s, double max_substep_s) {
  if (!(max_substep_s > 0.0)) return 1;
  const double n = std::ceil(dt_s / max_substep_s);
  return static_cast<int>(std::clamp(n, 1.0, static_cast<double>(kMaxSubsteps)));
}

// Covariance of the "not initialised" state: every angle anywhere on the circle.
StateMatrix unknownCovariance() {
  StateVector d;
  d.setConstant(kPi * kPi);
  return d.asDiagonal();
}

// The state of the fitted motion e(tau) = a + b tau + c tau^2 / 2 at tau = 0: the angles
// a, the body rates by the exact inverse of eq. 1, and the body angular acceleration
// d(omega)/dt - g(omega) (by a central difference of omega along the fitted motion).
StateVector stateFromFit(const FitParams& theta, bool with_accel, const RigidBodyModel& model) {
  const Vec3 a = theta.segment<3>(0), b = theta.segment<3>(3), c = theta.segment<3>(6);
  StateVector x = StateVector::Zero();
  x.segment<3>(ekf::kAngleIndex) = a;
  const Vec3 omega = bodyRatesFromEulerRates(a, b);
  x.segment<3>(ekf::kRateIndex) = omega;
  if (with_accel) {
    constexpr double kH = 1e-3;  // s
    const Vec3 plus = bodyRatesFromEulerRates(a + kH * b + 0.5 * kH * kH * c, b + kH * c);
    const Vec3 minus = bodyRatesFromEulerRates(a - kH * b + 0.5 * kH * kH * c, b - kH * c);
    x.segment<3>(ekf::kAccelIndex) =
        (plus - minus) / (2.0 * kH) - model.gyroscopicAcceleration(omega);
  }
  return x;
}

}  // namespace

EkfConfig EkfConfig::paper() {
  EkfConfig c;
  c.torque_free = true;
  c.acceleration_state = false;
  // Eq. 12 read as (deg/s)^2/s; yaw raised from 10 to 50 because yaw manoeuvres (up to
  // 30 deg/s with ~15 deg/s^2 ramps) are the largest unmodelled torques, and with 10 the
  // lag drives the 2-sigma gate into rejecting every measurement.
  c.rate_psd = Vec3(25.0, 25.0, 50.0) * (kRadPerDeg * kRadPerDeg);
  c.accel_psd = Vec3::Zero();
  c.model_mixture = false;
  c.meas_sigma_rad = Vec3::Constant(deg2rad(1.0));
  c.gate = GateKind::kPaper;
  c.gate_sigma = 2.0;
  c.max_consecutive_innovation_rejections = 10;
  c.recovery_frames = 0;
  c.fading_rejection_count = false;
  c.look_back = false;
  c.init_frames = 2;
  c.init_window_s = c.reinit_gap_s;  // eq. 8-10 pair any two frames within the gap
  c.init_sigma_rate_radps = Vec3::Constant(deg2rad(2.0));
  c.init_sigma_accel_radps2 = Vec3::Zero();
  return c;
}

void AttitudeEkf::PendingBuffer::dropOldest() {
  if (count == 0) return;
  for (int i = 1; i < count; ++i)
    items[static_cast<std::size_t>(i - 1)] = items[static_cast<std::size_t>(i)];
  --count;
}

void AttitudeEkf::PendingBuffer::push(const Pending& p) {
  if (count == kMaxInitFrames) dropOldest();
  items[static_cast<std::size_t>(count++)] = p;
}

AttitudeEkf::AttitudeEkf(const EkfConfig& config)
    : config_(config),
      model_(config.inertia_kgm2, config.torque_free),
      Qc_(StateMatrix::Zero()),
      x_(StateVector::Zero()),
      P_(unknownCovariance()),
      transition_(StateMatrix::Identity()) {
  gate_.kind = config.gate;
  gate_.gate_sigma = config.gate_sigma;
  gate_.tower_limit_rad = config.tower_limit_rad;
  const double p = std::clamp(config.gate_probability, 1e-6, 1.0 - 1e-12);
  gate_.nis_threshold = chiSquareQuantile(p, Mm::kSize);
  for (std::size_t dof = 1; dof < fit_threshold_.size(); ++dof)
    fit_threshold_[dof] = chiSquareQuantile(p, static_cast<int>(dof));
  fit_order_ = config.acceleration_state ? 2 : 1;
  init_frames_ = std::clamp(static_cast<int>(config.init_frames), fit_order_ + 1, kMaxInitFrames);
  Qc_.diagonal().segment<ekf::kAngleSize>(ekf::kAngleIndex) = config.angle_psd;
  Qc_.diagonal().segment<ekf::kRateSize>(ekf::kRateIndex) = config.rate_psd;
  if (config.acceleration_state)
    Qc_.diagonal().segment<ekf::kAccelSize>(ekf::kAccelIndex) = config.accel_psd;
}

void AttitudeEkf::dropState() {
  initialised_ = false;
  look_back_.valid = false;
  init_.clear();
  rejected_.clear();
  consecutive_innovation_rejections_ = 0;
  fading_rejections_ = 0.0;
  x_.setZero();
  P_ = unknownCovariance();
}

void AttitudeEkf::reset() {
  dropState();
  has_time_ = false;
  t_ = 0.0;
}

void AttitudeEkf::predict(double dt_s) {
  const int n = substepCount(dt_s, config_.max_substep_s);
  const double h = dt_s / n;
  StateMatrix F, Fh, term, Phi, L, FL, Qd, PhiP, total;
  total.setIdentity();
  for (int i = 0; i < n; ++i) {
    F = model_.jacobian(x_);
    Fh = F * h;
    // Phi = sum_k (F h)^k / k!
    Phi.setIdentity();
    term.setIdentity();
    for (int k = 1; k <= kSeriesTerms; ++k) {
      PhiP.noalias() = term * Fh;
      term = PhiP / k;
      Phi += term;
    }
    // Qd = int_0^h exp(F s) Qc exp(F s)^T ds = sum_k h^(k+1)/(k+1)! L^k(Qc), with
    // L(X) = F X + X F^T (Van Loan). The higher terms carry the acceleration and rate
    // noise into the rates and angles (the kinematic chain).
    L = Qc_;
    double coefficient = h;
    Qd = coefficient * L;
    for (int k = 1; k < kSeriesTerms; ++k) {
      FL.noalias() = F * L;
      L = FL + FL.transpose();
      coefficient *= h / (k + 1);
      Qd += coefficient * L;
    }

    x_ = model_.integrateRk4(x_, h);
    PhiP.noalias() = Phi * P_;
    P_.noalias() = PhiP * Phi.transpose();
    P_ += Qd;
    PhiP.noalias() = Phi * total;
    total = PhiP;
  }
  if (!config_.acceleration_state) {
    // Held at zero exactly: the paper's six-state filter.
    x_.segment<ekf::kAccelSize>(ekf::kAccelIndex).setZero();
  }
  wrapAngles(x_);
  symmetrise(P_);
  transition_ = total;
}

bool AttitudeEkf::initialiseFrom(const PendingBuffer& buffer) {
  const int n = buffer.count;
  const int params = 3 * (fit_order_ + 1);
  const bool accel_prior = fit_order_ == 2 && config_.init_sigma_accel_radps2.minCoeff() > 0.0;
  if (n < 1 || 3 * n < params - (accel_prior ? 3 : 0)) return false;
  const double t_ref = buffer.items[static_cast<std::size_t>(n - 1)].t_s;
  const Vec3 y0 = buffer.items[0].y;

  // Weighted least squares: y_k = A_k theta + v_k, v_k ~ N(0, R_k), A_k = [I, tau I,
  // tau^2/2 I]. Roll and yaw are unwrapped against the first item so a fit across +-180
  // deg is continuous.
  FitMatrix normal = FitMatrix::Zero(params, params);
  FitVector rhs = FitVector::Zero(params);
  std::array<Vec3, kMaxInitFrames> ys{};
  std::array<Mat3, kMaxInitFrames> weights{};
  for (int k = 0; k < n; ++k) {
    const Pending& p = buffer.items[static_cast<std::size_t>(k)];
    Vec3 y = p.y;
    y.x() = y0.x() + wrapAngle(y.x() - y0.x());
    y.z() = y0.z() + wrapAngle(y.z() - y0.z());
    const Eigen::LLT<Mat3> llt(p.R);
    if (llt.info() != Eigen::Success) return false;
    const Mat3 W = llt.solve(Mat3::Identity());
    ys[static_cast<std::size_t>(k)] = y;
    weights[static_cast<std::size_t>(k)] = W;
    const double tau = p.t_s - t_ref;
    const double basis[3] = {1.0, tau, 0.5 * tau * tau};
    for (int i = 0; i <= fit_order_; ++i) {
      rhs.segment<3>(3 * i) += basis[i] * (W * y);
      for (int j = 0; j <= fit_order_; ++j)
        normal.block<3, 3>(3 * i, 3 * j) += (basis[i] * basis[j]) * W;
    }
  }
  // A prior on the angle acceleration, zero with init_sigma_accel: a testbed does not
  // accelerate without bound, and three frames alone leave the acceleration free to fit
  // anything (a mirrored pose among them). It also gives the fit degrees of freedom to
  // test itself with.
  if (accel_prior) {
    const Vec3 v = config_.init_sigma_accel_radps2.cwiseProduct(config_.init_sigma_accel_radps2);
    normal.block<3, 3>(6, 6).diagonal() += v.cwiseInverse();
  }
  const Eigen::LDLT<FitMatrix> ldlt(normal);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
  const FitVector solution = ldlt.solve(rhs);
  const FitMatrix cov = ldlt.solve(FitMatrix::Identity(params, params));
  if (!solution.allFinite() || !cov.allFinite()) return false;

  // The fit's own consistency: its weighted residual against chi-square with 3n - params
  // dof. Measurements that do not lie on one smooth motion (a mirrored pose among them)
  // fail it.
  FitParams theta = FitParams::Zero();
  theta.head(params) = solution;
  double chi2 = 0.0;
  for (int k = 0; k < n; ++k) {
    const double tau = buffer.items[static_cast<std::size_t>(k)].t_s - t_ref;
    const Vec3 fitted =
        theta.segment<3>(0) + tau * theta.segment<3>(3) + 0.5 * tau * tau * theta.segment<3>(6);
    const Vec3 r = ys[static_cast<std::size_t>(k)] - fitted;
    chi2 += r.dot(weights[static_cast<std::size_t>(k)] * r);
  }
  if (accel_prior) {
    const Vec3 c = theta.segment<3>(6);
    chi2 += c.cwiseProduct(config_.init_sigma_accel_radps2.cwiseInverse()).squaredNorm();
  }
  const int dof = 3 * n - params + (accel_prior ? 3 : 0);
  if (dof > 0 && !(chi2 <= fit_threshold_[static_cast<std::size_t>(dof)])) return false;
  if (!(theta.segment<3>(3).cwiseAbs().maxCoeff() <= config_.max_init_rate_radps)) return false;

  // The state and its covariance through the numerical Jacobian of stateFromFit.
  const bool with_accel = config_.acceleration_state;
  StateVector x = stateFromFit(theta, with_accel, model_);
  Eigen::Matrix<double, ekf::kStateSize, kMaxFitParams> J =
      Eigen::Matrix<double, ekf::kStateSize, kMaxFitParams>::Zero();
  for (int j = 0; j < params; ++j) {
    const double step = 1e-6 * std::max(1.0, std::abs(theta(j)));
    FitParams plus = theta, minus = theta;
    plus(j) += step;
    minus(j) -= step;
    J.col(j) = (stateFromFit(plus, with_accel, model_) - stateFromFit(minus, with_accel, model_)) /
               (2.0 * step);
  }
  FitMatrix Jcov = FitMatrix::Zero(kMaxFitParams, kMaxFitParams);
  Jcov.topLeftCorner(params, params) = cov;
  Eigen::Matrix<double, kMaxFitParams, kMaxFitParams> C = Jcov;
  Eigen::Matrix<double, ekf::kStateSize, kMaxFitParams> JC;
  JC.noalias() = J * C;
  P_.noalias() = JC * J.transpose();
  P_.diagonal().segment<ekf::kAngleSize>(ekf::kAngleIndex) +=
      config_.init_sigma_angle_rad.cwiseProduct(config_.init_sigma_angle_rad);
  P_.diagonal().segment<ekf::kRateSize>(ekf::kRateIndex) +=
      config_.init_sigma_rate_radps.cwiseProduct(config_.init_sigma_rate_radps);
  symmetrise(P_);
  wrapAngles(x);
  x_ = x;
  t_ = t_ref;
  initialised_ = true;
  look_back_.valid = false;
  last_accepted_t_ = t_ref;
  consecutive_innovation_rejections_ = 0;
  return true;
}

void AttitudeEkf::addInitMeasurement(const Pending& p, EkfStepResult& result) {
  while (init_.count > 0 && p.t_s - init_.items[0].t_s > config_.init_window_s) init_.dropOldest();
  init_.push(p);
  result.measurement_used = true;
  while (init_.count >= init_frames_) {
    if (initialiseFrom(init_)) {
      init_.clear();
      record_.segment_start = true;
      return;
    }
    // Not one smooth motion: the oldest measurement goes, the newer ones wait for more.
    init_.dropOldest();
  }
}

EkfStepResult AttitudeEkf::step(double t_s, const Euler321* measurement, const Vec3* meas_sigma) {
  if (measurement == nullptr) return step(t_s, static_cast<const AttitudeMeasurement*>(nullptr));
  AttitudeMeasurement m;
  m.angles = *measurement;
  m.R = Mm::noise(meas_sigma != nullptr ? *meas_sigma : config_.meas_sigma_rad);
  m.strong = true;
  return step(t_s, &m);
}

EkfStepResult AttitudeEkf::step(double t_s, const AttitudeMeasurement* measurement,
                                GateDecision decision) {
  EkfStepResult result;
  if (!std::isfinite(t_s) || (has_time_ && !(t_s > t_))) {
    // Duplicate or out-of-order frame: never propagate backwards, never apply a
    // measurement that belongs to the past of the state.
    ++stale_timestamps_;
    result.stale_timestamp = true;
    result.initialised = initialised_;
    return result;
  }
  record_.segment_start = false;
  record_.revokes_previous = false;

  // A long gap since the last accepted measurement: the covariance has grown past the
  // point where the gate or the state mean anything. Start again.
  if (initialised_ && t_s - last_accepted_t_ > config_.reinit_gap_s) {
    dropState();
    ++reinitialisations_;
    result.reinitialised = true;
  }

  transition_.setIdentity();
  if (initialised_) {
    result.dt_s = t_s - t_;
    predict(result.dt_s);
  }
  t_ = t_s;
  has_time_ = true;
  record_.t_s = t_s;
  record_.x_prior = x_;
  record_.P_prior = P_;
  record_.transition = transition_;

  const auto finish = [&]() {
    result.initialised = initialised_;
    record_.valid = initialised_;
    record_.x_post = x_;
    record_.P_post = P_;
    if (record_.segment_start) {
      record_.x_prior = x_;
      record_.P_prior = P_;
      record_.transition.setIdentity();
    }
    return result;
  };

  if (measurement == nullptr) return finish();
  if (initialised_) fading_rejections_ *= 0.95;

  const Vec3 y = measurement->angles.asVector();
  const Pending pending{t_s, y, measurement->R};

  if (!initialised_) {
    result.reason = checkMeasurementRange(measurement->angles, gate_);
    if (result.reason == OutlierReason::kNone && decision == GateDecision::kForceReject)
      result.reason = OutlierReason::kInnovation;
    result.outlier = result.reason != OutlierReason::kNone;
    if (!result.outlier) addInitMeasurement(pending, result);
    return finish();
  }

  // Update (eq. 16-18) gated on S = H P- H^T + R.
  const Mm::Jacobian H = Mm::jacobian();
  const Mat3& R = measurement->R;
  Eigen::Matrix<double, ekf::kStateSize, 3> PHt;
  PHt.noalias() = P_ * H.transpose();
  Mat3 S = R;
  S.noalias() += H * PHt;
  const Vec3 r = Mm::residual(y, x_);
  result.innovation = r;
  result.innovation_sigma = S.diagonal().cwiseMax(0.0).cwiseSqrt();
  result.nis = normalisedInnovationSquared(r, S);
  result.log_det_S = std::log(std::max(S.determinant(), 1e-300));
  result.innovation_valid = true;
  result.reason = checkMeasurement(measurement->angles, r, S, result.nis, gate_);
  if (decision == GateDecision::kForceAccept && result.reason == OutlierReason::kInnovation)
    result.reason = OutlierReason::kNone;
  if (decision == GateDecision::kForceReject && result.reason == OutlierReason::kNone)
    result.reason = OutlierReason::kInnovation;
  result.outlier = result.reason != OutlierReason::kNone;

  if (result.outlier && result.reason == OutlierReason::kInnovation &&
      decision == GateDecision::kAuto && look_back_.valid && config_.look_back &&
      config_.gate == GateKind::kChiSquare) {
    // Look-back: would this measurement pass against the state without the previous
    // update? Then the previous measurement was the outlier.
    const StateVector x_now = x_;
    const StateMatrix P_now = P_, transition_now = transition_;
    x_ = look_back_.x;
    P_ = look_back_.P;
    predict(t_s - look_back_.t_s);
    Mat3 S_alt = R;
    S_alt.noalias() += P_.block<3, 3>(ekf::kAngleIndex, ekf::kAngleIndex);
    const Vec3 r_alt = Mm::residual(y, x_);
    const double nis_alt = normalisedInnovationSquared(r_alt, S_alt);
    if (checkMeasurement(measurement->angles, r_alt, S_alt, nis_alt, gate_) ==
        OutlierReason::kNone) {
      ++revocations_;
      result.previous_revoked = true;
      record_.revokes_previous = true;
      result.innovation = r_alt;
      result.innovation_sigma = S_alt.diagonal().cwiseMax(0.0).cwiseSqrt();
      result.nis = nis_alt;
      result.reason = OutlierReason::kNone;
      result.outlier = false;
      record_.x_prior = x_;
      record_.P_prior = P_;
      record_.transition = transition_;
      PHt.noalias() = P_ * H.transpose();
      S = S_alt;
    } else {
      x_ = x_now;
      P_ = P_now;
      transition_ = transition_now;
    }
  }
  const Vec3 r_used = result.innovation;

  if (result.outlier) {
    // Predict-only step: the filter interpolates through the rejected frame.
    look_back_.valid = false;
    if (result.reason != OutlierReason::kInnovation || decision == GateDecision::kForceReject)
      return finish();
    ++consecutive_innovation_rejections_;
    fading_rejections_ += 1.0;
    if (config_.gate == GateKind::kChiSquare && config_.recovery_frames > 0 &&
        measurement->strong) {
      rejected_.push(pending);
      if (rejected_.count >= static_cast<int>(config_.recovery_frames) &&
          initialiseFrom(rejected_)) {
        // The rejected measurements agree with each other: the prediction was wrong. The
        // filter restarts from their fit, which uses this measurement.
        rejected_.clear();
        ++reinitialisations_;
        ++recoveries_;
        result.reinitialised = true;
        result.recovered = true;
        result.outlier = false;
        result.reason = OutlierReason::kNone;
        result.measurement_used = true;
        record_.segment_start = true;
        return finish();
      }
    }
    const bool fading_lost =
        config_.fading_rejection_count && config_.gate == GateKind::kChiSquare &&
        fading_rejections_ >= 0.5 * config_.max_consecutive_innovation_rejections;
    if (consecutive_innovation_rejections_ >= config_.max_consecutive_innovation_rejections ||
        fading_lost) {
      // Lost track: the measurements keep disagreeing with a filter that is sure of
      // itself. Trust the measurements and start again from this one.
      dropState();
      ++reinitialisations_;
      result.reinitialised = true;
      addInitMeasurement(pending, result);
    }
    return finish();
  }
  consecutive_innovation_rejections_ = 0;
  rejected_.clear();
  // Kept for the next step's look-back (not after a revocation: one step back only).
  look_back_.valid = !result.previous_revoked;
  look_back_.t_s = t_s;
  look_back_.x = x_;
  look_back_.P = P_;

  const Mat3 S_inv = S.inverse();  // 3x3 SPD: closed-form inverse, no heap
  Eigen::Matrix<double, ekf::kStateSize, 3> K;
  K.noalias() = PHt * S_inv;
  x_.noalias() += K * r_used;
  wrapAngles(x_);

  // Joseph form P+ = (I - K H) P- (I - K H)^T + K R K^T: stays symmetric positive
  // definite under rounding, unlike eq. 18's (I - K H) P-.
  StateMatrix A = StateMatrix::Identity();
  A.noalias() -= K * H;
  StateMatrix AP;
  AP.noalias() = A * P_;
  P_.noalias() = AP * A.transpose();
  Eigen::Matrix<double, ekf::kStateSize, 3> KR;
  KR.noalias() = K * R;
  P_.noalias() += KR * K.transpose();
  symmetrise(P_);

  last_accepted_t_ = t_s;
  result.measurement_used = true;
  return finish();
}

Euler321 AttitudeEkf::predictAttitude(double t_s) const {
  if (!initialised_) {
    return init_.count > 0
               ? Euler321::fromVector(init_.items[static_cast<std::size_t>(init_.count - 1)].y)
               : Euler321{};
  }
  StateVector x = x_;
  const double dt = t_s - t_;
  if (dt > 0.0) {
    const int n = substepCount(dt, config_.max_substep_s);
    const double h = dt / n;
    for (int i = 0; i < n; ++i) x = model_.integrateRk4(x, h);
    wrapAngles(x);
  }
  return Euler321::fromVector(x.segment<ekf::kAngleSize>(ekf::kAngleIndex));
}

Euler321 AttitudeEkf::attitude() const {
  return Euler321::fromVector(x_.segment<ekf::kAngleSize>(ekf::kAngleIndex));
}

Vec3 AttitudeEkf::bodyRates() const {
  return x_.segment<ekf::kRateSize>(ekf::kRateIndex);
}

Vec3 AttitudeEkf::eulerRates() const {
  return eulerRatesFromBodyRates(x_.segment<ekf::kAngleSize>(ekf::kAngleIndex), bodyRates());
}

Vec3 AttitudeEkf::sigmaAttitude() const {
  return P_.diagonal().segment<ekf::kAngleSize>(ekf::kAngleIndex).cwiseMax(0.0).cwiseSqrt();
}

Vec3 AttitudeEkf::sigmaBodyRates() const {
  return P_.diagonal().segment<ekf::kRateSize>(ekf::kRateIndex).cwiseMax(0.0).cwiseSqrt();
}

Mat3 AttitudeEkf::attitudeCovariance() const {
  return P_.block<ekf::kAngleSize, ekf::kAngleSize>(ekf::kAngleIndex, ekf::kAngleIndex);
}

}  // namespace tagtruth::core
