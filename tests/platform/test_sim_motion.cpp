// The simulated testbed's motion profile: rates are the true derivatives of the attitude,
// body rates obey the kinematics of DESIGN.md (paper eq. 1), and the manoeuvres are the
// paper's kind (30 deg/s yaw, +-180 crossing, a reversal, wobble inside the tower limits).
#include <gtest/gtest.h>

#include <cmath>

#include "tagtruth/platform/sim/motion_profile.hpp"

namespace {

using namespace tagtruth;
using namespace tagtruth::platform::sim;
using core::deg2rad;
using core::rad2deg;
using core::Vec3;

// DESIGN.md, paper eq. 1: Euler angle rates from body rates.
Vec3 eulerRatesFromBodyRates(const core::Euler321& e, const Vec3& w) {
  const double p = w.x(), q = w.y(), r = w.z();
  const double sphi = std::sin(e.roll), cphi = std::cos(e.roll), tth = std::tan(e.pitch);
  return {p + sphi * tth * q + cphi * tth * r, cphi * q - sphi * r,
          (sphi * q + cphi * r) / std::cos(e.pitch)};
}

TEST(SimMotion, EulerRatesAreTheDerivativeOfTheAttitude) {
  for (const MotionProfile& m :
       {MotionProfile::paperManeuvers(), MotionProfile::vigorousManeuvers()}) {
    const double h = 1e-5;
    double worst = 0.0;
    for (double t = -1.0; t < 2.2 * m.schedulePeriod_s(); t += 0.0731) {
      const Truth a = m.at(t - h), b = m.at(t + h), c = m.at(t);
      const Vec3 numeric((b.attitude.roll - a.attitude.roll) / (2 * h),
                         (b.attitude.pitch - a.attitude.pitch) / (2 * h),
                         core::wrapAngle(b.attitude.yaw - a.attitude.yaw) / (2 * h));
      worst = std::max(worst, (numeric - c.euler_rates).cwiseAbs().maxCoeff());
      EXPECT_NEAR(numeric.x(), c.euler_rates.x(), 1e-6) << t;
      EXPECT_NEAR(numeric.y(), c.euler_rates.y(), 1e-6) << t;
      EXPECT_NEAR(numeric.z(), c.euler_rates.z(), 1e-6) << t;
    }
    EXPECT_LT(worst, 1e-6);
  }
}

TEST(SimMotion, BodyRatesSatisfyTheKinematics) {
  const MotionProfile m;
  double max_p = 0.0, max_q = 0.0;
  for (double t = 0.0; t < m.schedulePeriod_s(); t += 0.05) {
    const Truth s = m.at(t);
    const Vec3 back = eulerRatesFromBodyRates(s.attitude, s.body_rates);
    EXPECT_NEAR((back - s.euler_rates).norm(), 0.0, 1e-12) << t;
    max_p = std::max(max_p, std::abs(s.body_rates.x()));
    max_q = std::max(max_q, std::abs(s.body_rates.y()));
  }
  // With the testbed tilted while it slews, yaw rate couples into p and q: the truth is
  // not the trivial p = roll rate.
  EXPECT_GT(rad2deg(max_p), 1.0);
  EXPECT_GT(rad2deg(max_q), 1.0);
}

TEST(SimMotion, BodyRatesMatchTheRotationMatrixDerivative) {
  // Independent check: dR_IB/dt = R_IB * skew(w) (w in B).
  const MotionProfile m;
  const double h = 1e-6;
  for (double t : {0.5, 14.0, 17.3, 33.0, 47.9, 52.0, 61.0}) {
    const core::Mat3 Ra = core::rotationFromEuler321(m.at(t - h).attitude);
    const core::Mat3 Rb = core::rotationFromEuler321(m.at(t + h).attitude);
    const Vec3 w_numeric = core::logSO3(Ra.transpose() * Rb) / (2 * h);
    EXPECT_NEAR((w_numeric - m.at(t).body_rates).norm(), 0.0, 1e-6) << t;
  }
}

TEST(SimMotion, PaperManoeuvres) {
  for (const MotionProfile& m :
       {MotionProfile::paperManeuvers(), MotionProfile::vigorousManeuvers()}) {
    double max_rate = 0.0, min_rate = 0.0, max_roll = 0.0, max_pitch = 0.0, max_jump = 0.0;
    int crossings = 0;
    Truth prev = m.at(0.0);
    for (double t = 0.01; t < 60.0; t += 0.01) {
      const Truth s = m.at(t);
      max_rate = std::max(max_rate, rad2deg(s.euler_rates.z()));
      min_rate = std::min(min_rate, rad2deg(s.euler_rates.z()));
      max_roll = std::max(max_roll, std::abs(rad2deg(s.attitude.roll)));
      max_pitch = std::max(max_pitch, std::abs(rad2deg(s.attitude.pitch)));
      max_jump = std::max(max_jump, std::abs(rad2deg(s.euler_rates.z() - prev.euler_rates.z())));
      EXPECT_LE(s.attitude.yaw, core::kPi);
      EXPECT_GT(s.attitude.yaw, -core::kPi);
      if (std::abs(s.attitude.yaw - prev.attitude.yaw) > core::kPi) ++crossings;
      prev = s;
    }
    EXPECT_NEAR(max_rate, 30.0, 1e-6);  // reaches and holds 30 deg/s, never more
    EXPECT_LT(min_rate, -19.9);         // and turns back
    EXPECT_GE(crossings, 1);            // through +-180 deg within the first minute
    EXPECT_LT(max_jump, 0.2);           // smooth ramps: < 0.2 deg/s change per 10 ms
    EXPECT_GT(max_roll, 1.0);
    EXPECT_GT(max_pitch, 1.0);
    EXPECT_LT(max_roll, 12.0);  // well inside the tower's 15 deg limits
    EXPECT_LT(max_pitch, 12.0);
  }
  // The default wobble is "a few degrees".
  const MotionProfile m;
  for (double t = 0.0; t < 200.0; t += 0.05) {
    EXPECT_LT(std::abs(rad2deg(m.at(t).attitude.roll)), 5.0);
    EXPECT_LT(std::abs(rad2deg(m.at(t).attitude.pitch)), 5.0);
  }
}

TEST(SimMotion, PausesAtRestAndRepeatsTheSchedule) {
  const MotionProfile m;
  EXPECT_NEAR(m.at(1.5).euler_rates.z(), 0.0, 1e-12);  // the opening pause
  EXPECT_NEAR(rad2deg(m.at(0.0).attitude.yaw), 30.0, 1e-9);
  EXPECT_NEAR(rad2deg(m.at(-2.0).attitude.yaw), 30.0, 1e-9);  // before the start: holds
  const double T = m.schedulePeriod_s();
  EXPECT_GT(T, 60.0);
  for (double t : {2.0, 13.3, 40.0, 55.5}) {
    EXPECT_NEAR(m.at(t + T).euler_rates.z(), m.at(t).euler_rates.z(), 1e-9) << t;
    // Yaw keeps going: one pass turns the testbed by a fixed angle.
    const double d1 = core::wrapAngle(m.at(t + T).attitude.yaw - m.at(t).attitude.yaw);
    const double d2 = core::wrapAngle(m.at(T).attitude.yaw - m.at(0.0).attitude.yaw);
    EXPECT_NEAR(d1, d2, 1e-9) << t;
  }
  // Yaw is continuous across the repeat.
  EXPECT_NEAR(core::wrapAngle(m.at(T + 1e-7).attitude.yaw - m.at(T - 1e-7).attitude.yaw), 0.0,
              1e-6);
}

TEST(SimMotion, StationaryProfileHoldsItsAttitude) {
  const core::Euler321 att{deg2rad(3.0), deg2rad(-4.0), deg2rad(170.0)};
  const MotionProfile m = MotionProfile::stationary(att);
  for (double t : {-1.0, 0.0, 12.5, 1000.0}) {
    const Truth s = m.at(t);
    EXPECT_DOUBLE_EQ(s.attitude.roll, att.roll);
    EXPECT_DOUBLE_EQ(s.attitude.pitch, att.pitch);
    EXPECT_NEAR(s.attitude.yaw, att.yaw, 1e-15);
    EXPECT_EQ(s.body_rates.norm(), 0.0);
    EXPECT_EQ(s.euler_rates.norm(), 0.0);
  }
}

TEST(SimMotion, ScheduleNotEndingAtRestHoldsItsLastRate) {
  MotionSpec spec;
  spec.yaw_segments[0] = {2.0, deg2rad(10.0)};
  spec.yaw_segment_count = 1;
  const MotionProfile m(spec);
  EXPECT_NEAR(rad2deg(m.at(1.0).euler_rates.z()), 5.0, 1e-9);  // half way up the ramp
  EXPECT_NEAR(rad2deg(m.at(2.0).attitude.yaw), 10.0, 1e-9);    // mean rate 5 deg/s x 2 s
  EXPECT_NEAR(rad2deg(m.at(5.0).attitude.yaw), 40.0, 1e-9);
  EXPECT_NEAR(rad2deg(m.at(5.0).euler_rates.z()), 10.0, 1e-12);
}

}  // namespace
