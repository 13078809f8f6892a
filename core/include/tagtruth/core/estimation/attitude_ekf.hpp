// The attitude EKF (DESIGN.md "The estimator"; paper section III and V.A).
//
// State x = [phi theta psi p q r ap aq ar] (ekf_state.hpp), process model RigidBodyModel
// (Euler kinematics eq. 1, optionally the torque-free Euler equations eq. 2, plus the
// body angular acceleration state), measurement model EulerAttitudeMeasurementModel
// (eq. 11) with each frame's full 3x3 covariance, outlier gate outlier_gate.hpp.
//
// Where it departs from the paper (see README.md, "The attitude filter"):
// - the angular acceleration alpha is a state, driven by white angular jerk: one setting
//   then follows both the slow wobble and fast slews with reversals, because the filter
//   tracks the manoeuvre's acceleration instead of treating it as white noise on the rates
//   (a constant-rate model needs a large rate noise for slews, which is wrong for slow
//   motion, or lags a slew by a/omega_n). EkfConfig::paper() holds alpha at zero and is
//   the paper's six-state filter;
// - each frame's measurement noise R is the pose fit's full attitude covariance (off
//   diagonals included), not a fixed diagonal (eq. 13);
// - the gate is a chi-square test on the whole innovation with its full covariance S, and
//   rejections cannot lock the filter out: a run of strong measurements that agree with
//   each other but not with the prediction re-initialises it from them;
// - a proper discrete step over the actual time between capture timestamps: x by RK4 of f
//   (eq. 14), P- = Phi P Phi^T + Qd with Phi = exp(F h) and Qd = Van Loan's integral
//   int_0^h exp(F s) Qc exp(F s)^T ds, both by their Taylor series through h^5 (exact for
//   the angle <- rate <- acceleration chain; the printed eq. 15 mixes continuous and
//   discrete forms); sub-steps of at most max_substep_s;
// - Joseph-form update, P kept symmetric (eq. 18 in its numerically safe form);
// - (re-)initialisation from a weighted least-squares polynomial fit over the first
//   init_frames measurements (eq. 8-10 difference two; with init_frames = 2 and the paper
//   configuration this is exactly that), with the exact inverse of eq. 1 for the body
//   rates and the fit's covariance carried into P.
//
// Everything is fixed-size: no heap allocation after construction.
#pragma once

#include <array>
#include <cstdint>

#include "tagtruth/core/estimation/ekf_state.hpp"
#include "tagtruth/core/estimation/outlier_gate.hpp"
#include "tagtruth/core/estimation/rigid_body_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

struct EkfConfig {
  // Principal moments of inertia of the testbed about B's axes (kg m^2), for the
  // torque-free Euler equations. Only the ratios matter. Default: a flat CubeSat testbed
  // platform on the air bearing, nearly symmetric about z (its spin axis).
  Vec3 inertia_kgm2 = Vec3(0.30, 0.32, 0.45);
  // Use the torque-free Euler equations (eq. 2). Off by default: a testbed under test is
  // driven by its own actuators, so its motion is not torque-free, and the acceleration
  // state absorbs the gyroscopic term at these rates (README.md gives the measurement).
  bool torque_free = false;
  // Track the body angular acceleration (the state's alpha block). Off: the paper's
  // six-state filter (alpha held at zero, rate_psd drives the rates).
  bool acceleration_state = true;

  // Spectral density of white noise on the angle states (rad^2/s): eq. 7's xi_phi,
  // xi_theta, xi_psi. Small: it only covers what the rigid-body model leaves out between
  // frames (a slightly flexible mount).
  Vec3 angle_psd = Vec3::Constant(0.01 * kRadPerDeg * kRadPerDeg);
  // Spectral density of white angular-acceleration noise on p, q, r ((rad/s)^2/s). With
  // the acceleration state this is small; the paper's filter needs it large (paper()).
  Vec3 rate_psd = Vec3::Constant(1.0 * kRadPerDeg * kRadPerDeg);
  // Spectral density of white angular jerk on the acceleration states ((rad/s^2)^2/s):
  // the manoeuvring model's. Fast slews with reversals (60 deg/s^2 ramps over about a
  // second) need about this much.
  Vec3 accel_psd = Vec3::Constant(1.0e4 * kRadPerDeg * kRadPerDeg);
  // Three models run side by side (MultiModelEkf, multi_model_ekf.hpp): the manoeuvring
  // one above, a quiet one with accel_psd * quiet_accel_ratio and angle_psd *
  // quiet_angle_ratio, and a middle one with accel_psd * sqrt(quiet_accel_ratio) and the
  // quiet one's angle noise, blended by their recent likelihoods. Off: the manoeuvring
  // model alone ([filter] model_mixture; two_models is its older name). The quiet model's angles
  // are quieter too: with angle_psd's 0.018 deg per frame the smoother could average no more than a
  // frame or two of 0.01 deg measurements (docs/filter.md "Smoothed truth").
  bool model_mixture = true;
  double quiet_accel_ratio = 0.01;
  double quiet_angle_ratio = 0.01;
  // Forgetting factor per step of the models' log-likelihood sums (0.9: about 10 frames).
  double model_memory = 0.9;

  // 1-sigma of the tag attitude measurement per angle (rad), R = diag(sigma^2) (eq. 13),
  // for steps given no covariance of their own.
  Vec3 meas_sigma_rad = Vec3::Constant(deg2rad(1.0));

  // The innovation gate: a chi-square test of the NIS at gate_probability (3 dof), or the
  // paper's per-axis test at gate_sigma.
  GateKind gate = GateKind::kChiSquare;
  double gate_probability = 0.999;
  double gate_sigma = 2.0;
  // Algorithm 1: reject when |roll| or |pitch| >= this (the air-bearing tower's limit).
  double tower_limit_rad = deg2rad(15.0);

  // With no accepted measurement for longer than this (s), the covariance no longer means
  // anything useful: the filter drops its state and re-initialises.
  double reinit_gap_s = 2.0;
  // This many innovation-gate rejections in a row mean the filter has lost track,
  // whatever the measurements' strength: it drops its state and re-initialises.
  // Tower-limit and range rejections do not count (bad measurements, not a bad filter).
  std::uint32_t max_consecutive_innovation_rejections = 30;
  // Chi-square gate only: the same limit on a fading count of rejections (each step the
  // count fades by 0.95 and a rejection adds one; about 20 frames of memory), so a filter
  // that accepts one measurement in five by chance while it is lost still re-initialises.
  // The fading count reaches half the limit.
  bool fading_rejection_count = true;
  // Chi-square gate only: the look-back test of a rejected measurement against the state
  // before the previous update (see step()).
  bool look_back = true;
  // Chi-square gate only: this many strong measurements in a row (AttitudeMeasurement::
  // strong) that the gate rejected but that agree with each other (their joint fit passes
  // its own chi-square test) show the prediction is what is wrong: the filter restarts
  // from their fit instead of discarding the truth. 0: never.
  std::uint32_t recovery_frames = 4;

  // (Re-)initialisation: a weighted least-squares fit over this many measurements within
  // init_window_s (angle, rate and, with the acceleration state, acceleration). Two is the
  // paper's eq. 8-10.
  std::uint32_t init_frames = 3;
  double init_window_s = 0.5;
  // An initialising fit implying a faster Euler angle rate than this (rad/s, any axis) is
  // not right: the oldest measurement is dropped and the fit waits for another. This keeps
  // a gross outlier (a mirrored pose passes the range checks) out of the initial state.
  double max_init_rate_radps = deg2rad(120.0);

  // Longest integration sub-step (s): a longer interval is split into equal sub-steps.
  double max_substep_s = 0.05;

  // Uncertainty added to the initial covariance on top of the fit's: the motion over the
  // fit's window is not exactly polynomial.
  Vec3 init_sigma_angle_rad = Vec3::Zero();
  Vec3 init_sigma_rate_radps = Vec3::Constant(deg2rad(0.5));
  // The prior on the angular acceleration in the initialising fit (zero mean, this
  // 1-sigma): a testbed's torques are bounded, and it lets three frames test themselves.
  Vec3 init_sigma_accel_radps2 = Vec3::Constant(deg2rad(60.0));

  // The paper's filter: six states (no acceleration), torque-free dynamics, Q on the rates
  // only (eq. 12, read as 25, 25, 10 (deg/s)^2/s; README.md), fixed R, the per-axis 2-sigma
  // gate of Algorithm 1, initialisation from two frames (eq. 8-10).
  [[nodiscard]] static EkfConfig paper();
};

// One tag attitude measurement: R_IB as 3-2-1 Euler angles (rad) and its covariance.
struct AttitudeMeasurement {
  Euler321 angles;
  Mat3 R = Mat3::Identity();  // rad^2, in [phi theta psi]
  // Several tags and a clean fit: a run of these that the gate rejects may re-initialise
  // the filter (recovery_frames). A lone tag's pose can be its mirror image consistently
  // for many frames, so it is never strong.
  bool strong = true;
};

// Overrides of the gate, for the smoother's second pass (rts_smoother.hpp).
enum class GateDecision : std::uint8_t { kAuto, kForceAccept, kForceReject };

struct EkfStepResult {
  bool initialised = false;       // the filter has a state after this step
  bool measurement_used = false;  // the measurement went into the estimate (update or init)
  bool outlier = false;           // the measurement was rejected (reason says why)
  OutlierReason reason = OutlierReason::kNone;
  Vec3 innovation = Vec3::Zero();        // y - h(x-) (rad), valid when innovation_valid
  Vec3 innovation_sigma = Vec3::Zero();  // sqrt(diag S) (rad), valid when innovation_valid
  double nis = 0.0;                      // r^T S^-1 r, valid when innovation_valid
  double log_det_S = 0.0;                // log det S, valid when innovation_valid
  bool innovation_valid = false;
  double dt_s = 0.0;             // time advanced by this step (0 when not propagated)
  bool stale_timestamp = false;  // t_s not after the previous step: ignored entirely
  bool reinitialised = false;    // the state was dropped in this step (gap or lost track)
  bool recovered = false;        // re-initialised from rejected measurements that agreed
  // The gate rejected this measurement against the prediction, but it agrees with the
  // state before the previous update: the previous measurement was the outlier, so its
  // update was undone and this one applied (AttitudeEkf's look-back, see step()).
  bool previous_revoked = false;
};

// What one step did to the state, for a Rauch-Tung-Striebel smoother: the prior at t_s
// (propagated from the previous record's posterior by transition), and the posterior.
// segment_start: the filter (re-)initialised at this step, so nothing before it links to
// it. valid false: the filter had no state after this step.
struct EkfStepRecord {
  double t_s = 0.0;
  bool valid = false;
  bool segment_start = false;
  // The look-back revoked the previous step's update: its posterior is its prior, and this
  // step's prior was propagated from that.
  bool revokes_previous = false;
  ekf::StateVector x_prior = ekf::StateVector::Zero();
  ekf::StateMatrix P_prior = ekf::StateMatrix::Zero();
  ekf::StateMatrix transition = ekf::StateMatrix::Identity();
  ekf::StateVector x_post = ekf::StateVector::Zero();
  ekf::StateMatrix P_post = ekf::StateMatrix::Zero();
};

class AttitudeEkf {
 public:
  static constexpr int kMaxInitFrames = 16;

  explicit AttitudeEkf(const EkfConfig& config = EkfConfig{});

  // Forget everything: not initialised, no time reference, counters kept.
  void reset();

  // Advance to capture time t_s (seconds) and process an optional measurement. A t_s that
  // is not after the previous step's (duplicate or out-of-order frame) changes nothing:
  // the filter never propagates backwards (stale_timestamp, counted).
  EkfStepResult step(double t_s, const AttitudeMeasurement* measurement,
                     GateDecision decision = GateDecision::kAuto);
  // The same with R = diag(sigma^2) (meas_sigma_rad when sigma is null), strong.
  EkfStepResult step(double t_s, const Euler321* measurement, const Vec3* meas_sigma = nullptr);

  // The attitude predicted at t_s from the current state (for choosing between ambiguous
  // poses), without changing the filter. t_s before the state's time gives the current
  // attitude. Not initialised: the newest pending measurement if there is one, else zero.
  [[nodiscard]] Euler321 predictAttitude(double t_s) const;

  [[nodiscard]] bool initialised() const { return initialised_; }
  [[nodiscard]] const ekf::StateVector& state() const { return x_; }
  [[nodiscard]] const ekf::StateMatrix& covariance() const { return P_; }
  [[nodiscard]] double stateTime() const { return t_; }
  [[nodiscard]] const EkfConfig& config() const { return config_; }
  [[nodiscard]] const EkfStepRecord& lastRecord() const { return record_; }

  [[nodiscard]] Euler321 attitude() const;
  [[nodiscard]] Vec3 bodyRates() const;
  [[nodiscard]] Vec3 eulerRates() const;  // eq. 1 from the state
  [[nodiscard]] Vec3 sigmaAttitude() const;
  [[nodiscard]] Vec3 sigmaBodyRates() const;
  // The angles' 3x3 covariance (rad^2).
  [[nodiscard]] Mat3 attitudeCovariance() const;

  // Diagnostics, counted since construction.
  [[nodiscard]] std::uint32_t staleTimestampCount() const { return stale_timestamps_; }
  [[nodiscard]] std::uint32_t reinitialisationCount() const { return reinitialisations_; }
  [[nodiscard]] std::uint32_t recoveryCount() const { return recoveries_; }
  [[nodiscard]] std::uint32_t revocationCount() const { return revocations_; }

 private:
  // Measurements held for a fit: while not initialised (start-up) and, when initialised,
  // the run of strong measurements the gate rejected (recovery).
  struct Pending {
    double t_s = 0.0;
    Vec3 y = Vec3::Zero();
    Mat3 R = Mat3::Identity();
  };
  struct PendingBuffer {
    std::array<Pending, kMaxInitFrames> items{};
    int count = 0;
    void clear() { count = 0; }
    void dropOldest();
    void push(const Pending& p);  // drops the oldest when full
  };

  void predict(double dt_s);
  void dropState();
  // Fits the buffer; on success sets the state and covariance at the newest item's time
  // and returns true. False: the fit failed its chi-square test or implied an implausible
  // rate (nothing changed).
  bool initialiseFrom(const PendingBuffer& buffer);
  // The initialising logic of a not-initialised filter for one accepted measurement.
  void addInitMeasurement(const Pending& p, EkfStepResult& result);

  EkfConfig config_;
  RigidBodyModel model_;
  OutlierGateConfig gate_;
  ekf::StateMatrix Qc_;  // continuous process noise spectral density, diag
  int fit_order_ = 2;    // polynomial order of the initialising fit
  int init_frames_ = 5;
  // chiSquareQuantile(gate_probability, dof) for the fits' dof.
  std::array<double, 3 * kMaxInitFrames + 1> fit_threshold_{};

  ekf::StateVector x_;
  ekf::StateMatrix P_;
  ekf::StateMatrix transition_;  // Phi accumulated by predict() since the last step
  EkfStepRecord record_;
  double t_ = 0.0;  // time of x_ (or of the last step before initialisation)
  bool has_time_ = false;
  bool initialised_ = false;

  // The prior of the last step whose measurement was applied, for the look-back test:
  // one accepted outlier (a corner glitch) pulls the state, and the gate then rejects the
  // good measurements that follow it; testing them against the state without that update
  // finds the culprit.
  struct LookBack {
    bool valid = false;
    double t_s = 0.0;
    ekf::StateVector x = ekf::StateVector::Zero();
    ekf::StateMatrix P = ekf::StateMatrix::Zero();
  };
  LookBack look_back_;

  PendingBuffer init_;      // start-up
  PendingBuffer rejected_;  // strong rejected measurements in a row (recovery)

  double last_accepted_t_ = 0.0;
  std::uint32_t consecutive_innovation_rejections_ = 0;
  double fading_rejections_ = 0.0;
  std::uint32_t stale_timestamps_ = 0;
  std::uint32_t reinitialisations_ = 0;
  std::uint32_t recoveries_ = 0;
  std::uint32_t revocations_ = 0;
};

}  // namespace tagtruth::core
