// The moment-matched mixture of model states (core::mixModelStates), which the live
// two-model blend, the replay smoother and the fixed-lag smoother all use.
#include <gtest/gtest.h>

#include <cmath>

#include "tagtruth/core/estimation/multi_model_ekf.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace {

using namespace tagtruth::core;

TEST(ModelMixture, MeanAndCovarianceOfTwoWeightedModels) {
  ekf::StateVector a = ekf::StateVector::Zero(), b = ekf::StateVector::Zero();
  a(ekf::kPitch) = 0.10;
  b(ekf::kPitch) = 0.20;
  a(ekf::kRateP) = 1.0;
  b(ekf::kRateP) = 2.0;
  const ekf::StateMatrix Pa = 0.01 * ekf::StateMatrix::Identity();
  const ekf::StateMatrix Pb = 0.04 * ekf::StateMatrix::Identity();
  // Unnormalised weights 3 : 1.
  const ModelMoments m[2] = {{&a, &Pa, 3.0}, {&b, &Pb, 1.0}};
  ekf::StateVector x;
  ekf::StateMatrix P;
  ASSERT_TRUE(mixModelStates(m, 2, x, P));
  EXPECT_NEAR(x(ekf::kPitch), 0.125, 1e-15);
  EXPECT_NEAR(x(ekf::kRateP), 1.25, 1e-15);
  // P = sum w (P_j + d_j d_j^T): pitch 0.75 (0.01 + 0.025^2) + 0.25 (0.04 + 0.075^2).
  EXPECT_NEAR(P(ekf::kPitch, ekf::kPitch), 0.75 * (0.01 + 0.000625) + 0.25 * (0.04 + 0.005625),
              1e-15);
  // The spread of the means couples pitch and p: 0.75 (-0.025)(-0.25) + 0.25 (0.075)(0.75).
  EXPECT_NEAR(P(ekf::kPitch, ekf::kRateP), 0.75 * 0.025 * 0.25 + 0.25 * 0.075 * 0.75, 1e-15);
  EXPECT_NEAR(P(ekf::kRoll, ekf::kRoll), 0.75 * 0.01 + 0.25 * 0.04, 1e-15);
}

TEST(ModelMixture, AnglesAcrossTheWrapAreAveragedTheShortWay) {
  ekf::StateVector a = ekf::StateVector::Zero(), b = ekf::StateVector::Zero();
  a(ekf::kYaw) = kPi - 0.01;
  b(ekf::kYaw) = -kPi + 0.03;  // 0.04 rad from a, across +-180 deg
  a(ekf::kRoll) = -kPi + 0.01;
  b(ekf::kRoll) = kPi - 0.01;
  const ekf::StateMatrix P0 = 1e-4 * ekf::StateMatrix::Identity();
  const ModelMoments m[2] = {{&a, &P0, 1.0}, {&b, &P0, 1.0}};
  ekf::StateVector x;
  ekf::StateMatrix P;
  ASSERT_TRUE(mixModelStates(m, 2, x, P));
  EXPECT_NEAR(wrapAngle(x(ekf::kYaw) - (kPi + 0.01)), 0.0, 1e-12);
  EXPECT_NEAR(std::abs(x(ekf::kRoll)), kPi, 1e-12);
  // The spread is the short way's: (0.02)^2, not (2 pi - 0.04)^2 / 4.
  EXPECT_NEAR(P(ekf::kYaw, ekf::kYaw), 1e-4 + 0.02 * 0.02, 1e-12);
}

TEST(ModelMixture, ZeroWeightsAreLeftOutAndNoWeightIsNoMixture) {
  ekf::StateVector a = ekf::StateVector::Constant(0.1), b = ekf::StateVector::Constant(5.0);
  const ekf::StateMatrix Pa = 0.01 * ekf::StateMatrix::Identity();
  const ekf::StateMatrix Pb = 9.0 * ekf::StateMatrix::Identity();
  const ModelMoments m[2] = {{&a, &Pa, 0.5}, {&b, &Pb, 0.0}};
  ekf::StateVector x;
  ekf::StateMatrix P;
  ASSERT_TRUE(mixModelStates(m, 2, x, P));
  EXPECT_TRUE(x.isApprox(a, 1e-15));
  EXPECT_TRUE(P.isApprox(Pa, 1e-15));
  const ModelMoments none[2] = {{&a, &Pa, 0.0}, {&b, &Pb, 0.0}};
  x.setConstant(7.0);
  EXPECT_FALSE(mixModelStates(none, 2, x, P));
  EXPECT_EQ(x(0), 7.0);
}

}  // namespace
