// Rotations and frames (DESIGN.md "Frames and conventions").
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "tagtruth/core/geometry/rotation.hpp"

using namespace tagtruth::core;

namespace {

// Roll, pitch and yaw grid (deg): pitch includes the gimbal-lock values and their
// immediate neighbourhood, where the angles stop being unique.
std::vector<double> pitchGridDeg() {
  return {-90.0, -90.0 + 1e-9, -89.9999, -89.0,   -60.0,       -15.0, 0.0,
          15.0,  45.0,         89.0,     89.9999, 90.0 - 1e-9, 90.0};
}
std::vector<double> angleGridDeg() {
  return {-180.0, -179.999, -135.0, -90.0, -30.0,   -1.0, 0.0,
          1e-7,   30.0,     90.0,   135.0, 179.999, 180.0};
}

double maxAbs(const Mat3& M) {
  return M.cwiseAbs().maxCoeff();
}

bool isRotation(const Mat3& R, double tol) {
  return maxAbs(R.transpose() * R - Mat3::Identity()) < tol && std::abs(R.determinant() - 1) < tol;
}

}  // namespace

TEST(Rotation, WrapAngleRange) {
  EXPECT_DOUBLE_EQ(wrapAngle(kPi), kPi);
  EXPECT_DOUBLE_EQ(wrapAngle(-kPi), kPi);
  EXPECT_NEAR(wrapAngle(3 * kPi / 2), -kPi / 2, 1e-12);
  EXPECT_NEAR(wrapAngle(-7.0), -7.0 + 2 * kPi, 1e-12);
  EXPECT_DOUBLE_EQ(wrapAngle(0.0), 0.0);
  EXPECT_DOUBLE_EQ(wrapAngle(1.0), 1.0);
  EXPECT_NEAR(wrapAngle(5.0 * kPi), kPi, 1e-12);
  EXPECT_NEAR(wrapAngle(-kPi - 1e-9), kPi - 1e-9, 1e-12);
  EXPECT_NEAR(wrapAngle(1000.0), 1000.0 - 159 * 2 * kPi, 1e-10);
  // Every output in (-pi, pi] and equal to the input modulo 2 pi.
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> any(-100.0, 100.0);
  for (int i = 0; i < 1000; ++i) {
    const double a = any(rng);
    const double w = wrapAngle(a);
    EXPECT_GT(w, -kPi);
    EXPECT_LE(w, kPi);
    EXPECT_NEAR(std::remainder(a - w, 2 * kPi), 0.0, 1e-12);
  }
  EXPECT_TRUE(std::isnan(wrapAngle(std::nan(""))));
}

TEST(Rotation, ElementaryRotationsAreActiveRightHanded) {
  // Rz(90) turns x into y, Ry(90) turns z into x, Rx(90) turns y into z.
  EXPECT_TRUE((rotZ(kPi / 2) * Vec3::UnitX()).isApprox(Vec3::UnitY(), 1e-15));
  EXPECT_TRUE((rotY(kPi / 2) * Vec3::UnitZ()).isApprox(Vec3::UnitX(), 1e-15));
  EXPECT_TRUE((rotX(kPi / 2) * Vec3::UnitY()).isApprox(Vec3::UnitZ(), 1e-15));
}

TEST(Rotation, YawNinetyMapsBodyXToInertialY) {
  // R_IB maps body coordinates to inertial: with yaw +90 deg (about z down, so clockwise
  // seen from above) the body's forward axis points along inertial y (right).
  const Mat3 R_IB = rotationFromEuler321({0.0, 0.0, deg2rad(90.0)});
  EXPECT_TRUE((R_IB * Vec3::UnitX()).isApprox(Vec3::UnitY(), 1e-15));
  // Pitch +90 (nose up, with z down): body x points to inertial -z (up).
  const Mat3 R_pitch = rotationFromEuler321({0.0, deg2rad(90.0), 0.0});
  EXPECT_LT((R_pitch * Vec3::UnitX() - Vec3(0, 0, -1)).norm(), 1e-15);
  // Roll +90 (right wing down): body y points to inertial z (down).
  const Mat3 R_roll = rotationFromEuler321({deg2rad(90.0), 0.0, 0.0});
  EXPECT_LT((R_roll * Vec3::UnitY() - Vec3(0, 0, 1)).norm(), 1e-15);
}

TEST(Rotation, Euler321OrderIsRzRyRxByHand) {
  // roll 30, pitch 45, yaw 60 deg; R = Rz(60) Ry(45) Rx(30) multiplied out by hand:
  //   [ c60 c45   c60 s45 s30 - s60 c30   c60 s45 c30 + s60 s30 ]
  //   [ s60 c45   s60 s45 s30 + c60 c30   s60 s45 c30 - c60 s30 ]
  //   [ -s45      c45 s30                 c45 c30               ]
  const double s30 = 0.5, c30 = std::sqrt(3.0) / 2, s45 = std::sqrt(0.5), c45 = s45;
  const double s60 = c30, c60 = s30;
  Mat3 expected;
  expected << c60 * c45, c60 * s45 * s30 - s60 * c30, c60 * s45 * c30 + s60 * s30,  //
      s60 * c45, s60 * s45 * s30 + c60 * c30, s60 * s45 * c30 - c60 * s30,          //
      -s45, c45 * s30, c45 * c30;
  const Euler321 e{deg2rad(30.0), deg2rad(45.0), deg2rad(60.0)};
  EXPECT_LT(maxAbs(rotationFromEuler321(e) - expected), 1e-15);
  // Numerically: 0.3535534 -0.5732233 0.7391989 / 0.6123724 0.7391989 0.2803301 / ...
  EXPECT_NEAR(expected(0, 0), 0.3535533906, 1e-10);
  EXPECT_NEAR(expected(0, 1), -0.5732233047, 1e-10);
  EXPECT_NEAR(expected(1, 2), 0.2803300859, 1e-10);
  // The other order (Rx Ry Rz) gives a different matrix: the test can tell.
  EXPECT_GT(maxAbs(rotX(e.roll) * rotY(e.pitch) * rotZ(e.yaw) - expected), 0.1);
  // And the quaternion is the same rotation.
  EXPECT_LT(maxAbs(quaternionFromEuler321(e).toRotationMatrix() - expected), 1e-15);
}

TEST(Rotation, EulerMatrixEulerRoundTripOverGrid) {
  for (const double pitch : pitchGridDeg()) {
    for (const double roll : angleGridDeg()) {
      for (const double yaw : angleGridDeg()) {
        const Euler321 e{deg2rad(roll), deg2rad(pitch), deg2rad(yaw)};
        const Mat3 R = rotationFromEuler321(e);
        const Euler321 back = euler321FromRotation(R);
        ASSERT_TRUE(std::isfinite(back.roll) && std::isfinite(back.pitch) &&
                    std::isfinite(back.yaw));
        // Ranges: pitch [-90, 90], roll and yaw (-180, 180].
        EXPECT_LE(std::abs(back.pitch), kPi / 2);
        EXPECT_GT(back.roll, -kPi);
        EXPECT_LE(back.roll, kPi);
        EXPECT_GT(back.yaw, -kPi);
        EXPECT_LE(back.yaw, kPi);
        // The rotation is reproduced, even where the angles are not unique.
        EXPECT_LT(maxAbs(rotationFromEuler321(back) - R), 1e-12)
            << "roll " << roll << " pitch " << pitch << " yaw " << yaw;
        // Away from gimbal lock the angles themselves come back.
        if (std::abs(pitch) < 89.0) {
          EXPECT_NEAR(wrapAngle(back.roll - e.roll), 0.0, 1e-12);
          EXPECT_NEAR(back.pitch, e.pitch, 1e-12);
          EXPECT_NEAR(wrapAngle(back.yaw - e.yaw), 0.0, 1e-12);
        }
      }
    }
  }
}

TEST(Rotation, GimbalLockCombinationIsPreserved) {
  // At pitch +90 only yaw - roll is defined, at -90 only yaw + roll.
  for (const double roll : {-100.0, -20.0, 0.0, 35.0, 170.0}) {
    for (const double yaw : {-150.0, 0.0, 40.0, 180.0}) {
      const Euler321 up =
          euler321FromRotation(rotationFromEuler321({deg2rad(roll), deg2rad(90.0), deg2rad(yaw)}));
      EXPECT_NEAR(up.pitch, kPi / 2, 1e-7);
      EXPECT_NEAR(wrapAngle((up.yaw - up.roll) - deg2rad(yaw - roll)), 0.0, 1e-12);
      const Euler321 down =
          euler321FromRotation(rotationFromEuler321({deg2rad(roll), deg2rad(-90.0), deg2rad(yaw)}));
      EXPECT_NEAR(down.pitch, -kPi / 2, 1e-7);
      EXPECT_NEAR(wrapAngle((down.yaw + down.roll) - deg2rad(yaw + roll)), 0.0, 1e-12);
    }
  }
}

TEST(Rotation, EulerQuaternionEulerRoundTripOverGrid) {
  for (const double pitch : pitchGridDeg()) {
    for (const double roll : angleGridDeg()) {
      for (const double yaw : angleGridDeg()) {
        const Euler321 e{deg2rad(roll), deg2rad(pitch), deg2rad(yaw)};
        const Quat q = quaternionFromEuler321(e);
        EXPECT_NEAR(q.norm(), 1.0, 1e-15);
        EXPECT_GE(q.w(), 0.0);  // canonical sign
        const Euler321 back = euler321FromQuaternion(q);
        ASSERT_TRUE(std::isfinite(back.roll) && std::isfinite(back.pitch) &&
                    std::isfinite(back.yaw));
        EXPECT_LT(maxAbs(rotationFromEuler321(back) - rotationFromEuler321(e)), 1e-12)
            << "roll " << roll << " pitch " << pitch << " yaw " << yaw;
        if (std::abs(pitch) < 89.0) {
          EXPECT_NEAR(wrapAngle(back.roll - e.roll), 0.0, 1e-12);
          EXPECT_NEAR(back.pitch, e.pitch, 1e-12);
          EXPECT_NEAR(wrapAngle(back.yaw - e.yaw), 0.0, 1e-12);
        }
      }
    }
  }
}

TEST(Rotation, MatrixQuaternionMatrixRoundTrip) {
  std::mt19937 rng(2);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 1000; ++i) {
    const Quat q = Quat(n(rng), n(rng), n(rng), n(rng)).normalized();
    const Mat3 R = q.toRotationMatrix();
    const Euler321 e = euler321FromRotation(R);
    const Quat q2 = quaternionFromEuler321(e);
    EXPECT_LT(maxAbs(q2.toRotationMatrix() - R), 1e-12) << i;
    // Same rotation, same quaternion up to sign.
    EXPECT_NEAR(std::abs(q2.dot(q)), 1.0, 1e-12);
  }
}

TEST(Rotation, SlightlyNonOrthogonalInputGivesNoNaN) {
  // A measured R with rounding: |R(2,0)| slightly above 1 must not give NaN (asin would).
  Mat3 R = rotationFromEuler321({0.3, kPi / 2, 0.1});
  R *= 1.0 + 1e-12;
  const Euler321 e = euler321FromRotation(R);
  EXPECT_TRUE(std::isfinite(e.roll) && std::isfinite(e.pitch) && std::isfinite(e.yaw));
  EXPECT_NEAR(e.pitch, kPi / 2, 1e-6);
}

TEST(Rotation, ExpLogRoundTripIncludingNearPi) {
  std::mt19937 rng(4);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<double> angles = {0.0, 1e-12, 1e-9, 1e-6,       1e-3,       0.5,
                                1.0, 2.0,   3.0,  kPi - 1e-3, kPi - 1e-6, kPi - 1e-9};
  for (const double angle : angles) {
    for (int i = 0; i < 50; ++i) {
      const Vec3 axis = Vec3(n(rng), n(rng), n(rng)).normalized();
      const Vec3 w = angle * axis;
      const Mat3 R = expSO3(w);
      ASSERT_TRUE(isRotation(R, 1e-12)) << angle;
      // Against Eigen's angle-axis.
      EXPECT_LT(maxAbs(R - Eigen::AngleAxisd(angle, axis).toRotationMatrix()), 1e-12);
      const Vec3 back = logSO3(R);
      ASSERT_TRUE(back.allFinite());
      EXPECT_LT(maxAbs(expSO3(back) - R), 1e-12) << angle;
      // The vector itself comes back (below pi it is unique); near pi the direction is
      // poorly conditioned but the rotation is still reproduced above.
      if (angle < kPi - 1e-4) {
        EXPECT_LT((back - w).norm(), 1e-9) << angle;
      } else {
        EXPECT_NEAR(back.norm(), angle, 1e-6);
      }
    }
  }
  // Exactly pi: either sign of the axis is the same rotation.
  const Mat3 Rpi = expSO3(Vec3(0, 0, kPi));
  const Vec3 l = logSO3(Rpi);
  EXPECT_NEAR(l.norm(), kPi, 1e-9);
  EXPECT_NEAR(std::abs(l.z()), kPi, 1e-9);
  EXPECT_LT(maxAbs(expSO3(l) - Rpi), 1e-12);
  EXPECT_NEAR(rotationAngleBetween(Mat3::Identity(), Rpi), kPi, 1e-9);
  EXPECT_NEAR(rotationAngleBetween(rotZ(0.3), rotZ(0.5)), 0.2, 1e-12);
}

TEST(Rotation, SkewIsTheCrossProduct) {
  const Vec3 a(0.3, -1.2, 2.0), b(-0.7, 0.4, 1.1);
  EXPECT_TRUE((skew(a) * b).isApprox(a.cross(b), 1e-15));
}

TEST(Rotation, OrthonormalizeProjectsOntoSO3) {
  std::mt19937 rng(6);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const Mat3 R = Quat(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
    Mat3 noisy = R;
    for (int k = 0; k < 9; ++k) noisy(k) += 1e-3 * n(rng);
    const Mat3 fixed = orthonormalize(noisy);
    EXPECT_TRUE(isRotation(fixed, 1e-12));
    EXPECT_LT(rotationAngleBetween(fixed, R), 5e-3);
    // A rotation is left alone.
    EXPECT_LT(maxAbs(orthonormalize(R) - R), 1e-12);
  }
  // A reflection is turned into the nearest proper rotation (det +1), not kept.
  Mat3 reflect = Mat3::Identity();
  reflect(2, 2) = -1.0;
  const Mat3 fixed = orthonormalize(reflect);
  EXPECT_NEAR(fixed.determinant(), 1.0, 1e-12);
  EXPECT_TRUE(isRotation(fixed, 1e-12));
}
