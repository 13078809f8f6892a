#include "tagtruth/core/estimation/rigid_body_model.hpp"

#include <cmath>

namespace tagtruth::core {

double guardedCosPitch(double pitch_rad) {
  const double c = std::cos(pitch_rad);
  if (std::abs(c) >= kMinAbsCosPitch) return c;
  return c < 0.0 ? -kMinAbsCosPitch : kMinAbsCosPitch;
}

Vec3 eulerRatesFromBodyRates(const Vec3& euler_rad, const Vec3& body_rates) {
  const double sphi = std::sin(euler_rad.x());
  const double cphi = std::cos(euler_rad.x());
  const double ctheta = guardedCosPitch(euler_rad.y());
  const double ttheta = std::sin(euler_rad.y()) / ctheta;
  const double p = body_rates.x(), q = body_rates.y(), r = body_rates.z();
  const double qr_rot = sphi * q + cphi * r;  // the body rate about the rolled z'
  return {p + ttheta * qr_rot, cphi * q - sphi * r, qr_rot / ctheta};
}

Mat3 eulerFromBodyMatrix(const Vec3& euler_rad) {
  Mat3 E;
  for (int i = 0; i < 3; ++i) E.col(i) = eulerRatesFromBodyRates(euler_rad, Vec3::Unit(i));
  return E;
}

Vec3 bodyRatesFromEulerRates(const Vec3& euler_rad, const Vec3& euler_rates) {
  const double sphi = std::sin(euler_rad.x());
  const double cphi = std::cos(euler_rad.x());
  const double stheta = std::sin(euler_rad.y());
  const double ctheta = std::cos(euler_rad.y());
  const double dphi = euler_rates.x(), dtheta = euler_rates.y(), dpsi = euler_rates.z();
  return {dphi - stheta * dpsi, cphi * dtheta + sphi * ctheta * dpsi,
          -sphi * dtheta + cphi * ctheta * dpsi};
}

RigidBodyModel::RigidBodyModel(const Vec3& inertia_kgm2, bool torque_free)
    : inertia_(inertia_kgm2),
      torque_free_(torque_free),
      a_(torque_free ? (inertia_kgm2.y() - inertia_kgm2.z()) / inertia_kgm2.x() : 0.0),
      b_(torque_free ? (inertia_kgm2.z() - inertia_kgm2.x()) / inertia_kgm2.y() : 0.0),
      c_(torque_free ? (inertia_kgm2.x() - inertia_kgm2.y()) / inertia_kgm2.z() : 0.0) {}

Vec3 RigidBodyModel::gyroscopicAcceleration(const Vec3& omega) const {
  return {a_ * omega.y() * omega.z(), b_ * omega.x() * omega.z(), c_ * omega.x() * omega.y()};
}

ekf::StateVector RigidBodyModel::derivative(const ekf::StateVector& x) const {
  const Vec3 angles = x.segment<ekf::kAngleSize>(ekf::kAngleIndex);
  const Vec3 rates = x.segment<ekf::kRateSize>(ekf::kRateIndex);
  const double p = rates.x(), q = rates.y(), r = rates.z();
  ekf::StateVector dx;
  dx.segment<ekf::kAngleSize>(ekf::kAngleIndex) = eulerRatesFromBodyRates(angles, rates);
  // Euler's equations J w' = (J w) x w + tau (eq. 2) for diagonal J, tau / J = alpha.
  dx(ekf::kRateP) = a_ * q * r + x(ekf::kAccelP);
  dx(ekf::kRateQ) = b_ * p * r + x(ekf::kAccelQ);
  dx(ekf::kRateR) = c_ * p * q + x(ekf::kAccelR);
  dx.segment<ekf::kAccelSize>(ekf::kAccelIndex).setZero();
  return dx;
}

ekf::StateMatrix RigidBodyModel::jacobian(const ekf::StateVector& x) const {
  using namespace ekf;
  const double sphi = std::sin(x(kRoll));
  const double cphi = std::cos(x(kRoll));
  const double stheta = std::sin(x(kPitch));
  const double ctheta = guardedCosPitch(x(kPitch));
  const double ttheta = stheta / ctheta;
  const double sec2 = 1.0 / (ctheta * ctheta);
  const double p = x(kRateP), q = x(kRateQ), r = x(kRateR);
  const double qr_rot = sphi * q + cphi * r;  // d/dphi of it is qr_rot_d
  const double qr_rot_d = cphi * q - sphi * r;

  StateMatrix F = StateMatrix::Zero();
  // phi' = p + tan(theta) (sin(phi) q + cos(phi) r)
  F(kRoll, kRoll) = ttheta * qr_rot_d;
  F(kRoll, kPitch) = sec2 * qr_rot;
  F(kRoll, kRateP) = 1.0;
  F(kRoll, kRateQ) = sphi * ttheta;
  F(kRoll, kRateR) = cphi * ttheta;
  // theta' = cos(phi) q - sin(phi) r
  F(kPitch, kRoll) = -qr_rot;
  F(kPitch, kRateQ) = cphi;
  F(kPitch, kRateR) = -sphi;
  // psi' = (sin(phi) q + cos(phi) r) / cos(theta)
  F(kYaw, kRoll) = qr_rot_d / ctheta;
  F(kYaw, kPitch) = qr_rot * stheta * sec2;
  F(kYaw, kRateQ) = sphi / ctheta;
  F(kYaw, kRateR) = cphi / ctheta;
  // Euler's equations.
  F(kRateP, kRateQ) = a_ * r;
  F(kRateP, kRateR) = a_ * q;
  F(kRateQ, kRateP) = b_ * r;
  F(kRateQ, kRateR) = b_ * p;
  F(kRateR, kRateP) = c_ * q;
  F(kRateR, kRateQ) = c_ * p;
  F.block<kRateSize, kAccelSize>(kRateIndex, kAccelIndex).setIdentity();
  return F;
}

ekf::StateVector RigidBodyModel::integrateRk4(const ekf::StateVector& x, double dt_s) const {
  const ekf::StateVector k1 = derivative(x);
  const ekf::StateVector k2 = derivative(x + (0.5 * dt_s) * k1);
  const ekf::StateVector k3 = derivative(x + (0.5 * dt_s) * k2);
  const ekf::StateVector k4 = derivative(x + dt_s * k3);
  return x + (dt_s / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
}

Vec3 RigidBodyModel::angularMomentumBody(const ekf::StateVector& x) const {
  return inertia_.cwiseProduct(x.segment<ekf::kRateSize>(ekf::kRateIndex));
}

double RigidBodyModel::kineticEnergy(const ekf::StateVector& x) const {
  const Vec3 w = x.segment<ekf::kRateSize>(ekf::kRateIndex);
  return 0.5 * w.dot(inertia_.cwiseProduct(w));
}

}  // namespace tagtruth::core
