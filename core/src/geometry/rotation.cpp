#include "tagtruth/core/geometry/rotation.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

namespace tagtruth::core {

double wrapAngle(double rad) {
  if (!std::isfinite(rad)) return rad;
  double w = std::remainder(rad, 2.0 * kPi);  // [-pi, pi]
  if (w <= -kPi) w += 2.0 * kPi;              // map -pi to +pi
  return w;
}

Mat3 rotX(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 R;
  R << 1, 0, 0, 0, c, -s, 0, s, c;
  return R;
}

Mat3 rotY(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 R;
  R << c, 0, s, 0, 1, 0, -s, 0, c;
  return R;
}

Mat3 rotZ(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 R;
  R << c, -s, 0, s, c, 0, 0, 0, 1;
  return R;
}

Mat3 rotationFromEuler321(const Euler321& e) {
  return rotZ(e.yaw) * rotY(e.pitch) * rotX(e.roll);
}

Euler321 euler321FromRotation(const Mat3& R) {
  // R = Rz(psi) Ry(theta) Rx(phi):
  //   R(2,0) = -sin(theta), R(2,1) = cos(theta) sin(phi), R(2,2) = cos(theta) cos(phi)
  //   R(1,0) = sin(psi) cos(theta), R(0,0) = cos(psi) cos(theta)
  // theta from atan2 of (sin, cos) rather than asin, so values slightly beyond +-1 from
  // numerical drift cannot give NaN, and precision is kept near +-90 deg.
  Euler321 e;
  e.pitch = std::atan2(-R(2, 0), std::hypot(R(0, 0), R(1, 0)));
  // Roll from the last row whenever it carries any information; only at exact gimbal lock
  // (where only yaw - roll or yaw + roll is defined) is roll set to 0.
  constexpr double kGimbalEps = 1e-14;
  e.roll = std::hypot(R(2, 1), R(2, 2)) > kGimbalEps ? std::atan2(R(2, 1), R(2, 2)) : 0.0;
  // Yaw from M = R Rx(roll)^T = Rz(psi) Ry(theta), whose middle column is
  // [-sin(psi), cos(psi), 0] for any pitch: yaw is then well conditioned even near
  // gimbal lock, and consistent with the roll chosen, so the rotation is reproduced to
  // rounding wherever the angles stop being unique.
  const double c = std::cos(e.roll), s = std::sin(e.roll);
  const double m01 = R(0, 1) * c - R(0, 2) * s;
  const double m11 = R(1, 1) * c - R(1, 2) * s;
  e.yaw = std::atan2(-m01, m11);
  // atan2 returns -pi for a negative zero sine: the documented range is (-pi, pi].
  e.roll = wrapAngle(e.roll);
  e.yaw = wrapAngle(e.yaw);
  return e;
}

Quat quaternionFromEuler321(const Euler321& e) {
  const Quat q = Eigen::AngleAxisd(e.yaw, Vec3::UnitZ()) *
                 Eigen::AngleAxisd(e.pitch, Vec3::UnitY()) *
                 Eigen::AngleAxisd(e.roll, Vec3::UnitX());
  // Canonical sign: scalar part non-negative.
  return q.w() < 0.0 ? Quat(-q.w(), -q.x(), -q.y(), -q.z()) : q;
}

Euler321 euler321FromQuaternion(const Quat& q) {
  return euler321FromRotation(q.normalized().toRotationMatrix());
}

Mat3 orthonormalize(const Mat3& M) {
  const Eigen::JacobiSVD<Mat3> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 D = Mat3::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

double rotationAngleBetween(const Mat3& A, const Mat3& B) {
  return logSO3(A.transpose() * B).norm();
}

Mat3 skew(const Vec3& v) {
  Mat3 S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

Mat3 expSO3(const Vec3& w) {
  const double theta = w.norm();
  const Mat3 W = skew(w);
  if (theta < 1e-8) return Mat3::Identity() + W + 0.5 * W * W;
  return Mat3::Identity() + (std::sin(theta) / theta) * W +
         ((1.0 - std::cos(theta)) / (theta * theta)) * W * W;
}

Vec3 logSO3(const Mat3& R) {
  // Quaternion route: stable for all angles including near pi.
  Quat q(R);
  q.normalize();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Vec3 v = q.vec();
  const double s = v.norm();
  if (s < 1e-12) return 2.0 * v;  // small-angle limit
  const double angle = 2.0 * std::atan2(s, q.w());
  return (angle / s) * v;
}

}  // namespace tagtruth::core
