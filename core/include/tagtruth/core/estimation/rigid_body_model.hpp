// Process model of the attitude EKF: Euler kinematics (paper eq. 1), rigid-body dynamics
// (paper eq. 2: torque-free Euler equations, optional) plus the unmodelled body angular
// acceleration alpha of the state (ekf_state.hpp), held constant between frames (a random
// walk driven by the process noise); its analytic Jacobian, and an RK4 integrator.
#pragma once

#include "tagtruth/core/estimation/ekf_state.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

// |cos(pitch)| is never taken below this in eq. 1, so the model stays finite at the
// gimbal-lock singularity (pitch = +-90 deg; the tower keeps the testbed within 15 deg).
inline constexpr double kMinAbsCosPitch = 1e-6;

// cos(pitch) moved away from zero by at most kMinAbsCosPitch, keeping its sign.
[[nodiscard]] double guardedCosPitch(double pitch_rad);

// Eq. 1: Euler angle rates [phi' theta' psi'] from body rates [p q r] at the given angles.
[[nodiscard]] Vec3 eulerRatesFromBodyRates(const Vec3& euler_rad, const Vec3& body_rates);

// Eq. 1's matrix E(e): a small attitude error w in B (R_IB exp([w]x)), as body rates are,
// moves the Euler angles by E w, so cov(e) = E cov(w) E^T.
[[nodiscard]] Mat3 eulerFromBodyMatrix(const Vec3& euler_rad);

// The exact inverse of eq. 1:
//   p = phi' - sin(theta) psi'
//   q = cos(phi) theta' + sin(phi) cos(theta) psi'
//   r = -sin(phi) theta' + cos(phi) cos(theta) psi'
// (the paper's eq. 8-10 set p = phi', q = theta', r = psi', which holds only at zero
// roll and pitch).
[[nodiscard]] Vec3 bodyRatesFromEulerRates(const Vec3& euler_rad, const Vec3& euler_rates);

// Rigid body with principal inertia J = diag(Jxx, Jyy, Jzz) (kg m^2) about the body axes,
// and the Euler-angle kinematics: x' = f(x) of paper eq. 7 extended by alpha:
//   e' = E(e) omega (eq. 1),  omega' = g(omega) + alpha,  alpha' = 0,
// with g the torque-free Euler equations (eq. 2, tau = 0) when torque_free, else g = 0.
class RigidBodyModel {
 public:
  explicit RigidBodyModel(const Vec3& inertia_kgm2, bool torque_free = true);

  [[nodiscard]] bool torqueFree() const { return torque_free_; }
  // g(omega): the torque-free Euler equations' angular acceleration (zero when disabled).
  [[nodiscard]] Vec3 gyroscopicAcceleration(const Vec3& omega) const;

  [[nodiscard]] const Vec3& inertia() const { return inertia_; }

  // f(x) of eq. 7 (without the noise terms).
  [[nodiscard]] ekf::StateVector derivative(const ekf::StateVector& x) const;

  // F = df/dx, analytic.
  [[nodiscard]] ekf::StateMatrix jacobian(const ekf::StateVector& x) const;

  // One classical Runge-Kutta step of length dt_s. Angles are not wrapped.
  [[nodiscard]] ekf::StateVector integrateRk4(const ekf::StateVector& x, double dt_s) const;

  // Angular momentum J omega in B and rotational kinetic energy omega^T J omega / 2: both
  // conserved by torque-free motion (|J omega| in any frame; energy exactly).
  [[nodiscard]] Vec3 angularMomentumBody(const ekf::StateVector& x) const;
  [[nodiscard]] double kineticEnergy(const ekf::StateVector& x) const;

 private:
  Vec3 inertia_;
  bool torque_free_ = true;
  // Euler's equations: p' = a q r, q' = b p r, r' = c p q (all zero when not torque_free).
  double a_;
  double b_;
  double c_;
};

}  // namespace tagtruth::core
