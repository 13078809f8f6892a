// Rotations and frames (DESIGN.md "Frames and conventions").
//
// Rotations are named R_XY: R_XY maps coordinates in frame Y into frame X,
// v_X = R_XY * v_Y. Attitude is the 3-2-1 Euler sequence
// R_IB = Rz(yaw) * Ry(pitch) * Rx(roll). Angles are in radians everywhere in core.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace tagtruth::core {

using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;
using Vec2 = Eigen::Vector2d;
using Quat = Eigen::Quaterniond;

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kDegPerRad = 180.0 / kPi;
inline constexpr double kRadPerDeg = kPi / 180.0;

constexpr double deg2rad(double deg) {
  return deg * kRadPerDeg;
}
constexpr double rad2deg(double rad) {
  return rad * kDegPerRad;
}

// 3-2-1 (yaw-pitch-roll) Euler angles in radians.
struct Euler321 {
  double roll = 0.0;   // phi, about x
  double pitch = 0.0;  // theta, about y
  double yaw = 0.0;    // psi, about z

  [[nodiscard]] Vec3 asVector() const { return {roll, pitch, yaw}; }
  static Euler321 fromVector(const Vec3& v) { return {v.x(), v.y(), v.z()}; }
};

// Wraps an angle to (-pi, pi].
[[nodiscard]] double wrapAngle(double rad);

// Elementary rotations (active, right-handed): Rx(a) rotates vectors about +x by a.
[[nodiscard]] Mat3 rotX(double rad);
[[nodiscard]] Mat3 rotY(double rad);
[[nodiscard]] Mat3 rotZ(double rad);

// R = Rz(yaw) * Ry(pitch) * Rx(roll).
[[nodiscard]] Mat3 rotationFromEuler321(const Euler321& e);

// Inverse of rotationFromEuler321. Pitch in [-pi/2, pi/2], roll and yaw in (-pi, pi].
// At the gimbal-lock singularity (|pitch| = 90 deg) only yaw - roll (pitch > 0) or
// yaw + roll (pitch < 0) is defined; roll is then set to 0. Never returns NaN for
// a finite rotation matrix, even one slightly off orthogonal.
[[nodiscard]] Euler321 euler321FromRotation(const Mat3& R);

[[nodiscard]] Quat quaternionFromEuler321(const Euler321& e);
[[nodiscard]] Euler321 euler321FromQuaternion(const Quat& q);

// Nearest rotation matrix (SVD projection onto SO(3)).
[[nodiscard]] Mat3 orthonormalize(const Mat3& M);

// Angle of the relative rotation between A and B (radians, in [0, pi]).
[[nodiscard]] double rotationAngleBetween(const Mat3& A, const Mat3& B);

// so(3) exponential and logarithm (rotation vector <-> matrix).
[[nodiscard]] Mat3 expSO3(const Vec3& rotationVector);
[[nodiscard]] Vec3 logSO3(const Mat3& R);
[[nodiscard]] Mat3 skew(const Vec3& v);

}  // namespace tagtruth::core
