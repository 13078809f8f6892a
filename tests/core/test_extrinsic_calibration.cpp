#include <gtest/gtest.h>

#include <limits>
#include <random>
#include <vector>

#include "tagtruth/core/calibration/extrinsic_calibration.hpp"

using namespace tagtruth::core;

namespace {

// A camera beside the tower, looking down at it (the paper's Fig. 4 view).
Mat3 trueCameraAttitude() {
  return rotationFromEuler321({deg2rad(-118.0), deg2rad(7.0), deg2rad(33.0)});
}

Mat3 noisy(const Mat3& R, std::mt19937& rng, double sigma_deg) {
  std::normal_distribution<double> n(0.0, deg2rad(sigma_deg));
  return expSO3(Vec3(n(rng), n(rng), n(rng))) * R;
}

std::vector<PlacementObservation> sixSlots(const Mat3& R_IC, std::mt19937& rng, double sigma_deg) {
  std::vector<PlacementObservation> obs;
  for (int k = 0; k < 6; ++k) {
    PlacementObservation o;
    o.R_IP = plateAttitudeFromDegrees(0, 0, 60.0 * k);
    o.R_CP = noisy(R_IC.transpose() * o.R_IP, rng, sigma_deg);
    obs.push_back(o);
  }
  return obs;
}

}  // namespace

TEST(RotationAveraging, MeanOfSymmetricPerturbationsIsTheCentre) {
  const Mat3 centre = rotationFromEuler321({0.3, -0.2, 1.1});
  std::vector<Mat3> rs;
  for (int axis = 0; axis < 3; ++axis) {
    Vec3 v = Vec3::Zero();
    v(axis) = deg2rad(2.0);
    rs.push_back(centre * expSO3(v));
    rs.push_back(centre * expSO3(-v));
  }
  RotationMean m;
  ASSERT_TRUE(averageRotations(rs, m));
  EXPECT_LT(rad2deg(rotationAngleBetween(m.mean, centre)), 1e-9);
  EXPECT_NEAR(rad2deg(m.rms_spread_rad), 2.0, 1e-6);
  EXPECT_NEAR(rad2deg(m.max_spread_rad), 2.0, 1e-6);
  EXPECT_FALSE(averageRotations({}, m));
}

TEST(RotationAveraging, NoisyFramesAverageTowardsTruth) {
  std::mt19937 rng(7);
  const Mat3 truth = rotationFromEuler321({1.0, 0.2, -2.0});
  std::vector<Mat3> rs;
  for (int i = 0; i < 400; ++i) rs.push_back(noisy(truth, rng, 0.5));
  RotationMean m;
  ASSERT_TRUE(averageRotations(rs, m));
  // 0.5 deg per axis over 400 frames: error of the mean ~ 0.5*sqrt(3)/20 = 0.04 deg.
  EXPECT_LT(rad2deg(rotationAngleBetween(m.mean, truth)), 0.12);
  EXPECT_NEAR(rad2deg(m.rms_spread_rad), 0.5 * std::sqrt(3.0), 0.1);
}

TEST(Wahba, RecoversRotationAndFixesReflection) {
  const Mat3 R = trueCameraAttitude();
  std::vector<Mat3> A, B;
  for (int k = 0; k < 6; ++k) {
    B.push_back(rotationFromEuler321({0.1 * k, -0.05 * k, 0.4 * k}));
    A.push_back(R * B.back());
  }
  Mat3 est;
  ASSERT_TRUE(solveWahba(A, B, {}, est));
  EXPECT_LT(rotationAngleBetween(est, R), 1e-12);
  EXPECT_NEAR(est.determinant(), 1.0, 1e-12);
  // A reflected target: the answer must still be a proper rotation.
  std::vector<Mat3> Aref;
  for (const Mat3& a : A) Aref.push_back(Eigen::Vector3d(1, 1, -1).asDiagonal() * a);
  ASSERT_TRUE(solveWahba(Aref, B, {}, est));
  EXPECT_NEAR(est.determinant(), 1.0, 1e-12);
  EXPECT_FALSE(solveWahba({}, {}, {}, est));
}

TEST(ExtrinsicCalibration, ExactPlacementsGiveExactCameraAttitude) {
  std::mt19937 rng(1);
  const Mat3 R_IC = trueCameraAttitude();
  const auto obs = sixSlots(R_IC, rng, 0.0);
  ExtrinsicCalibrationResult r;
  ASSERT_EQ(solveExtrinsicCalibration(obs, {}, r), CalibrationSolveStatus::kOk);
  EXPECT_LT(rad2deg(rotationAngleBetween(r.R_IC, R_IC)), 1e-9);
  EXPECT_LT(r.rms_deg, 1e-9);
  EXPECT_EQ(r.count, 6u);
  EXPECT_EQ(r.disagreeing, 0u);
}

TEST(ExtrinsicCalibration, NoisyPlacementsStayWithinNoiseAndAgree) {
  std::mt19937 rng(2);
  const Mat3 R_IC = trueCameraAttitude();
  const auto obs = sixSlots(R_IC, rng, 0.1);
  ExtrinsicCalibrationResult r;
  ASSERT_EQ(solveExtrinsicCalibration(obs, {}, r), CalibrationSolveStatus::kOk);
  EXPECT_LT(rad2deg(rotationAngleBetween(r.R_IC, R_IC)), 0.2);
  EXPECT_GT(r.rms_deg, 0.02);  // the residuals do show the noise
  EXPECT_LT(r.rms_deg, 0.4);
  for (std::size_t i = 0; i < r.count; ++i) {
    EXPECT_FALSE(r.placements[i].disagrees) << i;
    EXPECT_GE(r.placements[i].loo_residual_deg, r.placements[i].residual_deg - 1e-9) << i;
  }
}

TEST(ExtrinsicCalibration, PlateTiltCancelsOverTheSixSlots) {
  // The plate's tags sit tilted by 1.5 deg about an in-plane axis (a warped plate):
  // R_IP_true = R_IP_nominal * exp(v). Over six evenly spaced yaws the tilt averages out
  // (header comment); a single placement would carry it straight into R_IC.
  const Mat3 R_IC = trueCameraAttitude();
  const Mat3 tilt = expSO3(Vec3(deg2rad(1.0), deg2rad(-1.1), 0.0));
  std::vector<PlacementObservation> obs;
  for (int k = 0; k < 6; ++k) {
    PlacementObservation o;
    o.R_IP = plateAttitudeFromDegrees(0, 0, 60.0 * k);
    o.R_CP = R_IC.transpose() * o.R_IP * tilt;
    obs.push_back(o);
  }
  ExtrinsicCalibrationResult r;
  // 1.5 deg residuals on every placement: none is unlike the others, and with the
  // absolute rule relaxed the calibration passes.
  ExtrinsicCalibrationOptions opts;
  opts.max_residual_deg = 2.0;
  ASSERT_EQ(solveExtrinsicCalibration(obs, opts, r), CalibrationSolveStatus::kOk);
  EXPECT_LT(rad2deg(rotationAngleBetween(r.R_IC, R_IC)), 0.05);
  // Each placement shows the tilt as its residual.
  for (std::size_t i = 0; i < 6; ++i) EXPECT_NEAR(r.placements[i].residual_deg, 1.487, 0.05);
  // One placement alone would be off by the full tilt.
  ExtrinsicCalibrationOptions one;
  one.min_placements = 1;
  ExtrinsicCalibrationResult r1;
  ASSERT_EQ(solveExtrinsicCalibration(std::span(obs).first(1), one, r1),
            CalibrationSolveStatus::kOk);
  EXPECT_GT(rad2deg(rotationAngleBetween(r1.R_IC, R_IC)), 1.4);
}

TEST(ExtrinsicCalibration, NamesThePlacementThatDisagrees) {
  std::mt19937 rng(3);
  const Mat3 R_IC = trueCameraAttitude();
  auto obs = sixSlots(R_IC, rng, 0.05);
  // Slot 4 seated one notch off by 2 deg of yaw (plate not pushed down onto its pins).
  obs[4].R_CP = obs[4].R_CP * rotZ(deg2rad(2.0));
  ExtrinsicCalibrationResult r;
  ASSERT_EQ(solveExtrinsicCalibration(obs, {}, r), CalibrationSolveStatus::kDisagreement);
  EXPECT_EQ(r.disagreeing, 1u);
  for (std::size_t i = 0; i < 6; ++i) EXPECT_EQ(r.placements[i].disagrees, i == 4) << i;
  EXPECT_NEAR(r.placements[4].residual_deg, 2.0, 0.2);
  // R_IC comes from the five good placements.
  EXPECT_LT(rad2deg(rotationAngleBetween(r.R_IC, R_IC)), 0.1);
  EXPECT_LT(r.rms_deg, 0.2);
}

TEST(ExtrinsicCalibration, SmallButOddPlacementIsNamedByTheMedianRule) {
  std::mt19937 rng(4);
  const Mat3 R_IC = trueCameraAttitude();
  auto obs = sixSlots(R_IC, rng, 0.02);
  obs[1].R_CP = obs[1].R_CP * rotX(deg2rad(0.6));  // below 1 deg, but far beyond the rest
  ExtrinsicCalibrationResult r;
  ASSERT_EQ(solveExtrinsicCalibration(obs, {}, r), CalibrationSolveStatus::kDisagreement);
  EXPECT_TRUE(r.placements[1].disagrees);
  EXPECT_EQ(r.disagreeing, 1u);
  // With the median rule relaxed, the same data passes.
  ExtrinsicCalibrationOptions lax;
  lax.median_factor = 100.0;
  ASSERT_EQ(solveExtrinsicCalibration(obs, lax, r), CalibrationSolveStatus::kOk);
}

TEST(ExtrinsicCalibration, TwoBadPlacementsAreBothNamed) {
  std::mt19937 rng(5);
  const Mat3 R_IC = trueCameraAttitude();
  auto obs = sixSlots(R_IC, rng, 0.05);
  obs[0].R_CP = obs[0].R_CP * rotY(deg2rad(3.0));
  obs[3].R_CP = obs[3].R_CP * rotZ(deg2rad(-4.0));
  ExtrinsicCalibrationResult r;
  ASSERT_EQ(solveExtrinsicCalibration(obs, {}, r), CalibrationSolveStatus::kDisagreement);
  EXPECT_EQ(r.disagreeing, 2u);
  EXPECT_TRUE(r.placements[0].disagrees);
  EXPECT_TRUE(r.placements[3].disagrees);
  EXPECT_LT(rad2deg(rotationAngleBetween(r.R_IC, R_IC)), 0.15);
}

TEST(ExtrinsicCalibration, TooFewPlacementsAndBadInputAreRefused) {
  std::mt19937 rng(6);
  auto obs = sixSlots(trueCameraAttitude(), rng, 0.0);
  ExtrinsicCalibrationResult r;
  EXPECT_EQ(solveExtrinsicCalibration(std::span(obs).first(2), {}, r),
            CalibrationSolveStatus::kTooFewPlacements);
  EXPECT_EQ(solveExtrinsicCalibration({}, {}, r), CalibrationSolveStatus::kTooFewPlacements);
  obs[2].R_CP(0, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(solveExtrinsicCalibration(obs, {}, r), CalibrationSolveStatus::kDegenerate);
}
