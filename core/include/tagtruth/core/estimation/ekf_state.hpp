// The attitude EKF's state layout, in one table (PX4 EKF2 state.h style).
//
// x = [phi theta psi p q r ap aq ar]: the 3-2-1 Euler angles of R_IB (rad), the body rates
// omega = [p q r] in B (rad/s) of paper eq. 6 (in the order of DESIGN.md, not the printed
// [phi psi theta] of eq. 6, which disagrees with eq. 7 and eq. 11), and the body angular
// acceleration alpha = J^-1 tau in B (rad/s^2) that the torque-free model of eq. 2 leaves
// out: the torques of the actuators under test, a slew's ramps, an unbalanced bearing.
// The paper's six-state filter is this one with alpha held at zero (EkfConfig::paper()).
#pragma once

#include <Eigen/Core>

namespace tagtruth::core::ekf {

// Blocks of the state vector.
inline constexpr int kAngleIndex = 0;  // [phi theta psi]
inline constexpr int kAngleSize = 3;
inline constexpr int kRateIndex = kAngleIndex + kAngleSize;  // [p q r]
inline constexpr int kRateSize = 3;
inline constexpr int kAccelIndex = kRateIndex + kRateSize;  // [ap aq ar]
inline constexpr int kAccelSize = 3;
inline constexpr int kStateSize = kAccelIndex + kAccelSize;

// Single states.
inline constexpr int kRoll = kAngleIndex + 0;
inline constexpr int kPitch = kAngleIndex + 1;
inline constexpr int kYaw = kAngleIndex + 2;
inline constexpr int kRateP = kRateIndex + 0;
inline constexpr int kRateQ = kRateIndex + 1;
inline constexpr int kRateR = kRateIndex + 2;
inline constexpr int kAccelP = kAccelIndex + 0;
inline constexpr int kAccelQ = kAccelIndex + 1;
inline constexpr int kAccelR = kAccelIndex + 2;

static_assert(kStateSize == 9, "three Euler angles, three body rates, three accelerations");
static_assert(kYaw + 1 == kRateIndex && kRateR + 1 == kAccelIndex && kAccelR + 1 == kStateSize,
              "state table has a hole");

using StateVector = Eigen::Matrix<double, kStateSize, 1>;
using StateMatrix = Eigen::Matrix<double, kStateSize, kStateSize>;

}  // namespace tagtruth::core::ekf
