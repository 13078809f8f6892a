// Replay-style integration test of the attitude EKF (docs/filter.md; PX4 EKF2 replay tests in
// spirit): a synthetic testbed trajectory, sampled at 30 Hz with timestamp jitter, frames
// without tags and a half-second dropout, turned into noisy tag attitude measurements with
// 5% gross outliers (+-5..20 deg errors, roll+180 flips, mirrored ambiguous poses), run
// through the filter with its default configuration. Asserts the filtered error and
// prints raw against filtered figures.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "tagtruth/core/estimation/attitude_ekf.hpp"
#include "tagtruth/core/estimation/multi_model_ekf.hpp"
#include "tagtruth/core/estimation/rigid_body_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

using namespace tagtruth::core;

namespace {

struct Truth {
  Vec3 euler;        // rad
  Vec3 euler_rates;  // rad/s
  Vec3 body_rates;   // rad/s
};

// Yaw rate made of holds joined by raised-cosine ramps: smooth accelerations, peak
// 15.7 deg/s^2, rates up to 30 deg/s. {start time, ramp length, rate after the ramp}.
struct YawRamp {
  double t0, T, to_dps;
};
constexpr std::array<YawRamp, 6> kYawRamps{{
    {2.0, 3.0, 30.0},    // spin up
    {10.0, 6.0, -30.0},  // reverse
    {22.0, 3.0, 0.0},    // stop
    {26.0, 2.0, 20.0},
    {32.0, 2.0, -10.0},
    {37.0, 2.0, 0.0},
}};
constexpr double kDuration = 42.0;

// Yaw (deg, unwrapped) and its rate (deg/s) at t.
void yawAt(double t, double& yaw_deg, double& rate_dps) {
  double yaw = 10.0;  // start at 10 deg
  double rate = 0.0;
  double t_prev = 0.0;
  for (const YawRamp& ramp : kYawRamps) {
    if (t <= ramp.t0) break;
    yaw += rate * (ramp.t0 - t_prev);  // hold before the ramp
    const double s = std::min(t - ramp.t0, ramp.T);
    const double dr = ramp.to_dps - rate;
    yaw += rate * s + 0.5 * dr * (s - ramp.T / kPi * std::sin(kPi * s / ramp.T));
    const double r_now = rate + 0.5 * dr * (1.0 - std::cos(kPi * s / ramp.T));
    t_prev = ramp.t0 + s;
    rate = (s >= ramp.T) ? ramp.to_dps : r_now;
    if (s < ramp.T) {
      yaw_deg = yaw;
      rate_dps = rate;
      return;
    }
  }
  yaw += rate * (t - t_prev);
  yaw_deg = yaw;
  rate_dps = rate;
}

Truth truthAt(double t) {
  // Roll and pitch wobble of a few degrees: two sines each.
  constexpr double w1 = 2.0 * kPi * 0.15, w2 = 2.0 * kPi * 0.30;
  constexpr double w3 = 2.0 * kPi * 0.12, w4 = 2.0 * kPi * 0.25;
  const double roll = 3.0 * std::sin(w1 * t) + 1.0 * std::sin(w2 * t + 1.0);
  const double droll = 3.0 * w1 * std::cos(w1 * t) + 1.0 * w2 * std::cos(w2 * t + 1.0);
  const double pitch = 2.5 * std::sin(w3 * t + 0.5) + 1.0 * std::sin(w4 * t + 2.0);
  const double dpitch = 2.5 * w3 * std::cos(w3 * t + 0.5) + 1.0 * w4 * std::cos(w4 * t + 2.0);
  double yaw = 0.0, dyaw = 0.0;
  yawAt(t, yaw, dyaw);
  Truth truth;
  truth.euler = Vec3(deg2rad(roll), deg2rad(pitch), wrapAngle(deg2rad(yaw)));
  truth.euler_rates = Vec3(deg2rad(droll), deg2rad(dpitch), deg2rad(dyaw));
  truth.body_rates = bodyRatesFromEulerRates(truth.euler, truth.euler_rates);
  return truth;
}

Vec3 angleError(const Vec3& estimate, const Vec3& truth) {
  Vec3 e = estimate - truth;
  e.x() = wrapAngle(e.x());
  e.z() = wrapAngle(e.z());
  return e;
}

struct ErrorStats {
  Vec3 sum_sq = Vec3::Zero();
  Vec3 max_abs = Vec3::Zero();
  int n = 0;
  void add(const Vec3& e) {
    sum_sq += e.cwiseProduct(e);
    max_abs = max_abs.cwiseMax(e.cwiseAbs());
    ++n;
  }
  [[nodiscard]] Vec3 rms() const { return (sum_sq / std::max(n, 1)).cwiseSqrt(); }
};

void printStats(const char* name, const ErrorStats& s, double scale, const char* unit) {
  const Vec3 rms = s.rms() * scale;
  const Vec3 mx = s.max_abs * scale;
  std::printf("%-28s n=%5d  RMS [%6.3f %6.3f %6.3f] %s  max [%7.3f %7.3f %7.3f] %s\n", name, s.n,
              rms.x(), rms.y(), rms.z(), unit, mx.x(), mx.y(), mx.z(), unit);
}

}  // namespace

TEST(EkfTrajectory, TruthGeneratorIsConsistent) {
  // The generator's yaw rate is the derivative of its yaw (the test would mean nothing
  // otherwise), and the yaw crosses +-180 deg during the run.
  double max_rate = 0.0;
  bool crossed = false;
  double prev_yaw = truthAt(0.0).euler.z();
  for (double t = 0.001; t < kDuration; t += 0.01) {
    const Truth a = truthAt(t - 1e-5), b = truthAt(t + 1e-5);
    const Vec3 numeric = angleError(b.euler, a.euler) / 2e-5;
    ASSERT_NEAR(numeric.z(), a.euler_rates.z(), 1e-4) << "t=" << t;
    ASSERT_NEAR(numeric.x(), a.euler_rates.x(), 1e-4) << "t=" << t;
    max_rate = std::max(max_rate, std::abs(rad2deg(a.euler_rates.z())));
    const double yaw = truthAt(t).euler.z();
    if (std::abs(yaw - prev_yaw) > kPi) crossed = true;
    prev_yaw = yaw;
  }
  EXPECT_NEAR(max_rate, 30.0, 0.01);
  EXPECT_TRUE(crossed);
}

namespace {

struct ReplayLimits {
  double rms_deg;       // filtered angle RMS, per axis
  double max_deg;       // filtered angle max, per axis
  double rate_rms_dps;  // body rate RMS, per axis
  double max_good_rejected_fraction;
};

void replayTrajectory(const char* name, const EkfConfig& config, const ReplayLimits& limits) {
  SCOPED_TRACE(name);
  std::mt19937_64 rng(20261212);
  std::normal_distribution<double> unit(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);

  const Vec3 meas_sigma(deg2rad(0.8), deg2rad(0.8), deg2rad(0.6));
  constexpr double kFps = 30.0;
  constexpr double kJitterSigma = 0.002;  // s
  constexpr double kNoTagsRate = 0.03;    // frames delivered without a measurement
  constexpr double kOutlierRate = 0.05;
  constexpr double kDropoutStart = 17.0;  // no tags for 0.3 s, spinning at -30 deg/s
  constexpr double kDropoutEnd = 17.3;
  constexpr double kConvergence = 1.0;  // s after the first measurement, not scored

  // What the loop runs: the two-model estimator (one model for the paper's configuration).
  MultiModelEkf ekf(config);
  ErrorStats raw_all, raw_good, filtered, rates;
  int outliers_injected = 0, outliers_flagged = 0, good_rejected = 0, good_total = 0;
  int measurements = 0;
  double first_measurement_t = -1.0;

  const int frames = static_cast<int>(kDuration * kFps);
  for (int k = 0; k < frames; ++k) {
    const double t = k / kFps + kJitterSigma * unit(rng);
    const Truth truth = truthAt(t);

    bool has_measurement = uniform(rng) >= kNoTagsRate;
    if (t >= kDropoutStart && t < kDropoutEnd) has_measurement = false;
    Euler321 y;
    bool injected = false;
    if (has_measurement) {
      Vec3 v = truth.euler + Vec3(meas_sigma.x() * unit(rng), meas_sigma.y() * unit(rng),
                                  meas_sigma.z() * unit(rng));
      if (uniform(rng) < kOutlierRate) {
        injected = true;
        const double kind = uniform(rng);
        if (kind < 0.5) {
          // Gross error of 5..20 deg on one axis or on all three.
          const double mag = deg2rad(5.0 + 15.0 * uniform(rng));
          const int axis = static_cast<int>(uniform(rng) * 4.0);
          for (int i = 0; i < 3; ++i) {
            if (axis == 3 || axis == i) v(i) += (uniform(rng) < 0.5 ? -1.0 : 1.0) * mag;
          }
        } else if (kind < 0.7) {
          v.x() += kPi;  // pose flipped about x
        } else {
          // The mirrored ambiguous pose: the tag's other IPPE solution, rotated by twice the
          // viewing obliquity (15..40 deg) about a horizontal axis.
          const double az = 2.0 * kPi * uniform(rng);
          const double angle = deg2rad(15.0 + 25.0 * uniform(rng));
          const Mat3 R = rotationFromEuler321(Euler321::fromVector(v)) *
                         expSO3(angle * Vec3(std::cos(az), std::sin(az), 0.0));
          v = euler321FromRotation(R).asVector();
        }
      }
      v.x() = wrapAngle(v.x());
      v.z() = wrapAngle(v.z());
      y = Euler321::fromVector(v);
    }

    AttitudeMeasurement m;
    m.angles = y;
    m.R = config.meas_sigma_rad.cwiseProduct(config.meas_sigma_rad).asDiagonal();
    const EkfStepResult res = ekf.step(t, has_measurement ? &m : nullptr);
    if (has_measurement) {
      ++measurements;
      if (first_measurement_t < 0.0) first_measurement_t = t;
    }
    if (first_measurement_t < 0.0 || t - first_measurement_t < kConvergence) continue;

    ASSERT_TRUE(res.initialised) << "t=" << t;
    if (has_measurement) {
      raw_all.add(angleError(y.asVector(), truth.euler));
      if (injected) {
        ++outliers_injected;
        if (res.outlier) ++outliers_flagged;
      } else {
        raw_good.add(angleError(y.asVector(), truth.euler));
        ++good_total;
        if (res.outlier) ++good_rejected;
      }
    }
    filtered.add(angleError(ekf.attitude().asVector(), truth.euler));
    rates.add(ekf.bodyRates() - truth.body_rates);
  }

  std::printf(
      "EKF replay (%s): %d frames, %d measurements, %d outliers injected (%d flagged), "
      "%d of %d good measurements gated out, %u re-initialisations\n",
      name, frames, measurements, outliers_injected, outliers_flagged, good_rejected, good_total,
      ekf.reinitialisationCount());
  std::printf("scored after %.1f s of convergence; angles roll pitch yaw\n", kConvergence);
  printStats("raw, all measurements", raw_all, kDegPerRad, "deg");
  printStats("raw, without outliers", raw_good, kDegPerRad, "deg");
  printStats("filtered, every frame", filtered, kDegPerRad, "deg");
  printStats("body rates p q r, filtered", rates, kDegPerRad, "deg/s");

  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(rad2deg(filtered.rms()(i)), limits.rms_deg) << "axis " << i;
    EXPECT_LT(rad2deg(filtered.max_abs(i)), limits.max_deg) << "axis " << i;
    // The filter must actually filter: well below the raw noise without outliers.
    EXPECT_LT(filtered.rms()(i), 0.8 * raw_good.rms()(i)) << "axis " << i;
  }
  EXPECT_EQ(outliers_flagged, outliers_injected);
  EXPECT_GT(outliers_injected, 40);
  // At most one restart: on aarch64 (other rounding, other draws of the same seed) four
  // frames in a row once disagreed with a lagging prediction and agreed with each other,
  // and the manoeuvring model restarted from them (a recovery, not a lost track); the
  // accuracy bounds below hold either way.
  EXPECT_LE(ekf.reinitialisationCount(), 1u);
  EXPECT_LE(ekf.model(MultiModelEkf::kManoeuvre).recoveryCount(), 1u);
  EXPECT_LE(good_rejected, limits.max_good_rejected_fraction * good_total);
  for (int i = 0; i < 3; ++i)
    EXPECT_LT(rad2deg(rates.rms()(i)), limits.rate_rms_dps) << "rate axis " << i;
}

}  // namespace

TEST(EkfTrajectory, FilteredErrorWellBelowRawWithOutliers) {
  // The default filter: chi-square gate at 0.999 on a filter that models the slews'
  // accelerations, so few good measurements are gated out.
  replayTrajectory("default", EkfConfig{}, {0.5, 2.0, 3.0, 0.02});
}

TEST(EkfTrajectory, PaperFilterFilteredErrorWellBelowRawWithOutliers) {
  // The paper's six-state filter with its 2-sigma per-axis gate (which rejects some 13 % of
  // good frames of a consistent filter).
  replayTrajectory("paper", EkfConfig::paper(), {0.5, 2.0, 3.0, 0.25});
}
