// Measurement model of the tag attitude: the 3-2-1 Euler angles of R_IB (paper eq. 11),
// on its own as Crazyflie keeps each mm_*.c (STYLE.md). Later sensors (gyro) get their
// own model next to this one.
#pragma once

#include <Eigen/Core>

#include "tagtruth/core/estimation/ekf_state.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

class EulerAttitudeMeasurementModel {
 public:
  static constexpr int kSize = 3;  // [phi theta psi]
  using Vector = Eigen::Matrix<double, kSize, 1>;
  using Jacobian = Eigen::Matrix<double, kSize, ekf::kStateSize>;
  using Covariance = Eigen::Matrix<double, kSize, kSize>;

  // h(x) = [phi theta psi].
  [[nodiscard]] static Vector predict(const ekf::StateVector& x);

  // H = dh/dx = [I_3 0_3] (eq. 11).
  [[nodiscard]] static Jacobian jacobian();

  // y - h(x) with the roll and yaw components wrapped to (-pi, pi] (both are angles on a
  // circle; a measured yaw of +179 deg against a state of -179 deg is a 2 deg residual,
  // not 358). Pitch lies in [-pi/2, pi/2] and is not wrapped.
  [[nodiscard]] static Vector residual(const Vector& y, const ekf::StateVector& x);

  // R = diag(sigma^2).
  [[nodiscard]] static Covariance noise(const Vec3& sigma_rad);
};

}  // namespace tagtruth::core
