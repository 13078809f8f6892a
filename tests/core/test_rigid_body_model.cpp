// Process model of the attitude EKF: Euler kinematics (eq. 1), torque-free Euler equations
// (eq. 2, optional), the angular acceleration state, the analytic Jacobian against a
// numerical one (9 states, with and without the Euler equations), and RK4.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "tagtruth/core/estimation/ekf_state.hpp"
#include "tagtruth/core/estimation/rigid_body_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

using namespace tagtruth::core;
using ekf::StateMatrix;
using ekf::StateVector;

namespace {

StateVector makeState(double roll, double pitch, double yaw, double p, double q, double r,
                      const Vec3& alpha = Vec3::Zero()) {
  StateVector x;
  x << roll, pitch, yaw, p, q, r, alpha.x(), alpha.y(), alpha.z();
  return x;
}

const Vec3 kAsymmetricInertia(0.30, 0.32, 0.45);

}  // namespace

TEST(EulerKinematics, KnownValues) {
  // Zero attitude: Euler rates are the body rates.
  const Vec3 w(0.1, -0.2, 0.3);
  EXPECT_TRUE(eulerRatesFromBodyRates(Vec3::Zero(), w).isApprox(w, 1e-15));

  // Rolled 90 deg: body y is inertial z (down), body z is inertial -y. A body q rate then
  // turns yaw, a body r rate lowers pitch: phi' = p, theta' = -r, psi' = q.
  const Vec3 rolled(kPi / 2, 0.0, 0.0);
  const Vec3 e = eulerRatesFromBodyRates(rolled, w);
  EXPECT_NEAR(e.x(), 0.1, 1e-15);
  EXPECT_NEAR(e.y(), -0.3, 1e-15);
  EXPECT_NEAR(e.z(), -0.2, 1e-15);

  // Hand-computed at roll 30, pitch 45 deg, w = [0, 1, 0]:
  //   phi' = sin30 tan45 = 0.5, theta' = cos30, psi' = sin30 / cos45 = 0.5 sqrt2.
  const Vec3 e2 = eulerRatesFromBodyRates(Vec3(deg2rad(30), deg2rad(45), 0.3), Vec3(0, 1, 0));
  EXPECT_NEAR(e2.x(), 0.5, 1e-14);
  EXPECT_NEAR(e2.y(), std::sqrt(3.0) / 2.0, 1e-14);
  EXPECT_NEAR(e2.z(), 0.5 * std::sqrt(2.0), 1e-14);
}

TEST(EulerKinematics, MatchesRotationMatrixDerivative) {
  // The convention check that matters: body rates are in B, R_IB' = R_IB [w]x. Moving R_IB
  // by exp([w] h) on the right and differencing the Euler angles gives eq. 1.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> angle(-1.2, 1.2), rate(-1.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const Euler321 e{angle(rng), angle(rng), 2.0 * angle(rng)};
    const Vec3 w(rate(rng), rate(rng), rate(rng));
    const double h = 1e-6;
    const Mat3 R = rotationFromEuler321(e);
    const Euler321 ep = euler321FromRotation(R * expSO3(w * h));
    const Euler321 em = euler321FromRotation(R * expSO3(-w * h));
    const Vec3 numeric(wrapAngle(ep.roll - em.roll) / (2 * h), (ep.pitch - em.pitch) / (2 * h),
                       wrapAngle(ep.yaw - em.yaw) / (2 * h));
    EXPECT_TRUE(eulerRatesFromBodyRates(e.asVector(), w).isApprox(numeric, 1e-7))
        << "i=" << i << " numeric " << numeric.transpose();
  }
}

TEST(EulerKinematics, InverseIsExact) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> angle(-1.4, 1.4), rate(-2.0, 2.0);
  for (int i = 0; i < 500; ++i) {
    const Vec3 e(angle(rng), angle(rng), 2.0 * angle(rng));
    const Vec3 w(rate(rng), rate(rng), rate(rng));
    const Vec3 back = bodyRatesFromEulerRates(e, eulerRatesFromBodyRates(e, w));
    EXPECT_TRUE(back.isApprox(w, 1e-10)) << i;
  }
}

TEST(EulerKinematics, FiniteAtGimbalLock) {
  for (const double pitch : {kPi / 2, -kPi / 2, kPi / 2 - 1e-12, -kPi / 2 + 1e-9}) {
    const Vec3 e = eulerRatesFromBodyRates(Vec3(0.2, pitch, 0.1), Vec3(0.1, 0.2, 0.3));
    EXPECT_TRUE(e.allFinite()) << pitch;
    const RigidBodyModel model(kAsymmetricInertia);
    const StateVector x = makeState(0.2, pitch, 0.1, 0.1, 0.2, 0.3);
    EXPECT_TRUE(model.derivative(x).allFinite());
    EXPECT_TRUE(model.jacobian(x).allFinite());
    EXPECT_TRUE(model.integrateRk4(x, 0.033).allFinite());
  }
  EXPECT_DOUBLE_EQ(guardedCosPitch(kPi / 2), kMinAbsCosPitch);
  EXPECT_DOUBLE_EQ(guardedCosPitch(-kPi / 2), kMinAbsCosPitch);  // cos(-pi/2) is +6e-17
  EXPECT_DOUBLE_EQ(guardedCosPitch(0.3), std::cos(0.3));
}

TEST(RigidBodyModel, EulerEquationsKnownValues) {
  // p' = (Jyy - Jzz) q r / Jxx etc. (eq. 2 with tau = 0), hand-computed.
  const RigidBodyModel model(Vec3(1.0, 2.0, 4.0));
  const StateVector dx = model.derivative(makeState(0, 0, 0, 0.5, -1.0, 2.0));
  EXPECT_NEAR(dx(ekf::kRateP), (2.0 - 4.0) * -1.0 * 2.0 / 1.0, 1e-15);  // 4
  EXPECT_NEAR(dx(ekf::kRateQ), (4.0 - 1.0) * 0.5 * 2.0 / 2.0, 1e-15);   // 1.5
  EXPECT_NEAR(dx(ekf::kRateR), (1.0 - 2.0) * 0.5 * -1.0 / 4.0, 1e-15);  // 0.125
  // A spin about one principal axis has no torque-free acceleration.
  const StateVector spin = model.derivative(makeState(0.1, 0.05, 1.0, 0, 0, 0.7));
  EXPECT_EQ(spin.segment<3>(ekf::kRateIndex), Vec3::Zero());
}

TEST(RigidBodyModel, TorqueFreeIsTheDefaultAndCanBeSwitchedOff) {
  const RigidBodyModel euler(Vec3(1.0, 2.0, 4.0));
  const RigidBodyModel driven(Vec3(1.0, 2.0, 4.0), false);
  EXPECT_TRUE(euler.torqueFree());
  EXPECT_FALSE(driven.torqueFree());
  const Vec3 w(0.5, -1.0, 2.0);
  // g(omega) of eq. 2, hand-computed as above; zero when the Euler equations are off.
  EXPECT_TRUE(euler.gyroscopicAcceleration(w).isApprox(Vec3(4.0, 1.5, 0.125), 1e-15));
  EXPECT_EQ(driven.gyroscopicAcceleration(w), Vec3::Zero());
  // The rates' derivative is g(omega) + alpha; alpha itself is constant (a random walk
  // driven only by the process noise).
  const Vec3 alpha(0.3, -0.2, 0.1);
  const StateVector x = makeState(0.1, 0.05, 1.0, w.x(), w.y(), w.z(), alpha);
  const StateVector de = euler.derivative(x);
  const StateVector dd = driven.derivative(x);
  EXPECT_TRUE(de.segment<3>(ekf::kRateIndex).isApprox(Vec3(4.3, 1.3, 0.225), 1e-14));
  EXPECT_TRUE(dd.segment<3>(ekf::kRateIndex).isApprox(alpha, 1e-15));
  EXPECT_EQ(de.segment<3>(ekf::kAccelIndex), Vec3::Zero());
  EXPECT_EQ(dd.segment<3>(ekf::kAccelIndex), Vec3::Zero());
  // The kinematics do not depend on the dynamics.
  EXPECT_EQ(de.segment<3>(ekf::kAngleIndex), dd.segment<3>(ekf::kAngleIndex));
  EXPECT_TRUE(
      de.segment<3>(ekf::kAngleIndex).isApprox(eulerRatesFromBodyRates(x.head<3>(), w), 1e-15));
}

TEST(RigidBodyModel, AnalyticJacobianMatchesNumerical) {
  // All nine states, with a non-zero acceleration, for the torque-free and the driven
  // model.
  for (const bool torque_free : {true, false}) {
    SCOPED_TRACE(torque_free ? "torque-free" : "driven");
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> angle(-1.3, 1.3), rate(-1.5, 1.5), accel(-3.0, 3.0);
    const RigidBodyModel model(kAsymmetricInertia, torque_free);
    for (int trial = 0; trial < 300; ++trial) {
      const StateVector x =
          makeState(angle(rng), angle(rng), 2.0 * angle(rng), rate(rng), rate(rng), rate(rng),
                    Vec3(accel(rng), accel(rng), accel(rng)));
      const StateMatrix F = model.jacobian(x);
      StateMatrix numeric;
      for (int j = 0; j < ekf::kStateSize; ++j) {
        const double h = 1e-6;
        StateVector xp = x, xm = x;
        xp(j) += h;
        xm(j) -= h;
        numeric.col(j) = (model.derivative(xp) - model.derivative(xm)) / (2 * h);
      }
      const double scale = std::max(1.0, numeric.cwiseAbs().maxCoeff());
      ASSERT_LT((F - numeric).cwiseAbs().maxCoeff(), 1e-7 * scale) << "trial " << trial << "\nF=\n"
                                                                   << F << "\nnumeric=\n"
                                                                   << numeric;
      // The structure the filter relies on: omega' = g + alpha (identity block), alpha' = 0.
      const Mat3 rate_accel = F.block<3, 3>(ekf::kRateIndex, ekf::kAccelIndex);
      const Mat3 angle_accel = F.block<3, 3>(ekf::kAngleIndex, ekf::kAccelIndex);
      const Mat3 rate_rate = F.block<3, 3>(ekf::kRateIndex, ekf::kRateIndex);
      EXPECT_EQ(rate_accel, Mat3::Identity());
      EXPECT_TRUE(F.middleRows<3>(ekf::kAccelIndex).isZero(0.0));
      EXPECT_TRUE(angle_accel.isZero(0.0));
      // Without the Euler equations the rates do not couple to each other.
      EXPECT_EQ(rate_rate.isZero(0.0), !torque_free);
    }
  }
}

TEST(RigidBodyModel, ConstantYawSpinIsAnalytic) {
  // Level testbed spinning about z at 20 deg/s: yaw(t) = yaw0 + r t, nothing else moves.
  const RigidBodyModel model(kAsymmetricInertia);
  const double r = deg2rad(20.0);
  StateVector x = makeState(0, 0, deg2rad(-170.0), 0, 0, r);
  const double h = 1.0 / 30.0;
  const int steps = 30 * 20;  // 20 s, 400 deg: crosses +-180 twice as an unwrapped angle
  for (int i = 0; i < steps; ++i) x = model.integrateRk4(x, h);
  EXPECT_NEAR(wrapAngle(x(ekf::kYaw) - (deg2rad(-170.0) + r * steps * h)), 0.0, 1e-12);
  EXPECT_NEAR(x(ekf::kRoll), 0.0, 1e-15);
  EXPECT_NEAR(x(ekf::kPitch), 0.0, 1e-15);
  EXPECT_NEAR(x(ekf::kRateR), r, 1e-15);
}

TEST(RigidBodyModel, ConstantAccelerationIsIntegratedExactly) {
  // Level testbed, yaw acceleration only, Euler equations off: r(t) = r0 + a t and
  // yaw(t) = yaw0 + r0 t + a t^2 / 2, which RK4 integrates exactly (a polynomial of degree
  // two); roll and pitch stay zero and alpha does not change.
  const RigidBodyModel model(kAsymmetricInertia, false);
  const double r0 = deg2rad(-10.0), a = deg2rad(15.0);
  StateVector x = makeState(0, 0, deg2rad(20.0), 0, 0, r0, Vec3(0, 0, a));
  const double h = 1.0 / 30.0;
  const int steps = 90;
  for (int i = 0; i < steps; ++i) x = model.integrateRk4(x, h);
  const double t = steps * h;
  EXPECT_NEAR(x(ekf::kYaw), deg2rad(20.0) + r0 * t + 0.5 * a * t * t, 1e-12);
  EXPECT_NEAR(x(ekf::kRateR), r0 + a * t, 1e-13);
  EXPECT_EQ(x(ekf::kAccelR), a);
  EXPECT_EQ(x(ekf::kRoll), 0.0);
  EXPECT_EQ(x(ekf::kPitch), 0.0);
  EXPECT_EQ(x(ekf::kRateP), 0.0);
  EXPECT_EQ(x(ekf::kRateQ), 0.0);
}

TEST(RigidBodyModel, Rk4ConservesMomentumAndEnergy) {
  // Torque-free: rotational energy and |J w| are invariants; so is the angular momentum in
  // the inertial frame, R_IB J w, which also checks that the kinematics and the dynamics
  // agree on the frame of w. A spin near the major axis (z) with some nutation keeps the
  // pitch small, away from the Euler singularity.
  const RigidBodyModel model(kAsymmetricInertia);
  StateVector x = makeState(0.05, -0.03, 0.4, 0.15, -0.10, 1.0);
  const double e0 = model.kineticEnergy(x);
  const double l0 = model.angularMomentumBody(x).norm();
  const Vec3 L0 =
      rotationFromEuler321(Euler321::fromVector(x.head<3>())) * model.angularMomentumBody(x);
  double max_pitch = 0.0;
  for (int i = 0; i < 20000; ++i) {  // 200 s at 100 Hz
    x = model.integrateRk4(x, 0.01);
    max_pitch = std::max(max_pitch, std::abs(x(ekf::kPitch)));
  }
  const Vec3 L =
      rotationFromEuler321(Euler321::fromVector(x.head<3>())) * model.angularMomentumBody(x);
  EXPECT_NEAR(model.kineticEnergy(x) / e0, 1.0, 1e-9);
  EXPECT_NEAR(model.angularMomentumBody(x).norm() / l0, 1.0, 1e-9);
  EXPECT_LT((L - L0).norm() / L0.norm(), 1e-8);
  // The run really tumbled: the rates wandered (a rigid spin would prove nothing).
  EXPECT_GT(std::abs(x(ekf::kRateP) - 0.15) + std::abs(x(ekf::kRateQ) + 0.10), 0.05);
  EXPECT_LT(max_pitch, deg2rad(45.0));
}
