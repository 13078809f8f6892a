#include "tagtruth/core/estimation/mm_euler_attitude.hpp"

namespace tagtruth::core {

EulerAttitudeMeasurementModel::Vector EulerAttitudeMeasurementModel::predict(
    const ekf::StateVector& x) {
  return x.segment<kSize>(ekf::kAngleIndex);
}

EulerAttitudeMeasurementModel::Jacobian EulerAttitudeMeasurementModel::jacobian() {
  Jacobian H = Jacobian::Zero();
  H.block<kSize, ekf::kAngleSize>(0, ekf::kAngleIndex).setIdentity();
  return H;
}

EulerAttitudeMeasurementModel::Vector EulerAttitudeMeasurementModel::residual(
    const Vector& y, const ekf::StateVector& x) {
  Vector r = y - predict(x);
  r(0) = wrapAngle(r(0));
  r(2) = wrapAngle(r(2));
  return r;
}

EulerAttitudeMeasurementModel::Covariance EulerAttitudeMeasurementModel::noise(
    const Vec3& sigma_rad) {
  return sigma_rad.cwiseProduct(sigma_rad).asDiagonal();
}

}  // namespace tagtruth::core
