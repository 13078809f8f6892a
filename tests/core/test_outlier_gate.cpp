// The outlier gate on its own: the paper's per-axis test of Algorithm 1, the chi-square
// test of the NIS (the default), the range checks, and the chi-square distribution.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "tagtruth/core/estimation/outlier_gate.hpp"

using namespace tagtruth::core;

namespace {

Mat3 diagS(double a, double b, double c) {
  return Vec3(a, b, c).asDiagonal();
}

const Euler321 kLevel{deg2rad(2.0), deg2rad(-3.0), deg2rad(45.0)};

OutlierGateConfig paperGate() {
  OutlierGateConfig cfg;
  cfg.kind = GateKind::kPaper;
  return cfg;
}

// The chi-square CDF in closed form for the dof the tests use (independent of the
// incomplete-gamma code under test).
double closedFormChiSquareCdf(double x, int dof) {
  const double h = 0.5 * x;
  switch (dof) {
    case 1:
      return std::erf(std::sqrt(h));
    case 2:
      return 1.0 - std::exp(-h);
    case 3:
      return std::erf(std::sqrt(h)) - std::sqrt(2.0 * x / kPi) * std::exp(-h);
    case 10: {
      double sum = 0.0, term = 1.0;
      for (int i = 0; i < 5; ++i) {
        sum += term;
        term *= h / (i + 1);
      }
      return 1.0 - std::exp(-h) * sum;
    }
    default:
      return std::numeric_limits<double>::quiet_NaN();
  }
}

}  // namespace

TEST(OutlierGate, InnovationGateIsTwoSigmaPerAxis) {
  const OutlierGateConfig cfg = paperGate();  // k = 2
  EXPECT_DOUBLE_EQ(cfg.gate_sigma, 2.0);
  const Mat3 S = diagS(0.01 * 0.01, 0.02 * 0.02, 0.04 * 0.04);  // sigmas 0.01, 0.02, 0.04
  EXPECT_EQ(checkMeasurement(kLevel, Vec3(0.0199, -0.0399, 0.0799), S, cfg), OutlierReason::kNone);
  EXPECT_EQ(checkMeasurement(kLevel, Vec3(0.0201, 0, 0), S, cfg), OutlierReason::kInnovation);
  EXPECT_EQ(checkMeasurement(kLevel, Vec3(0, -0.0401, 0), S, cfg), OutlierReason::kInnovation);
  EXPECT_EQ(checkMeasurement(kLevel, Vec3(0, 0, 0.0801), S, cfg), OutlierReason::kInnovation);
  // Off-diagonal terms of S do not enter (the paper's diag).
  Mat3 S_corr = S;
  S_corr(0, 1) = S_corr(1, 0) = 1.0;
  EXPECT_EQ(checkMeasurement(kLevel, Vec3(0.0201, 0, 0), S_corr, cfg), OutlierReason::kInnovation);
  // k is configurable.
  OutlierGateConfig wide = paperGate();
  wide.gate_sigma = 3.0;
  EXPECT_EQ(checkMeasurement(kLevel, Vec3(0.0299, 0, 0), S, wide), OutlierReason::kNone);
  EXPECT_EQ(checkMeasurement(kLevel, Vec3(0.0301, 0, 0), S, wide), OutlierReason::kInnovation);
}

TEST(OutlierGate, TowerLimitOnRollAndPitch) {
  const OutlierGateConfig cfg;  // 15 deg
  const Mat3 S = Mat3::Identity();
  const Vec3 r = Vec3::Zero();
  EXPECT_EQ(checkMeasurement({deg2rad(14.99), deg2rad(-14.99), 0.0}, r, S, cfg),
            OutlierReason::kNone);
  EXPECT_EQ(checkMeasurement({deg2rad(15.0), 0.0, 0.0}, r, S, cfg), OutlierReason::kTowerLimit);
  EXPECT_EQ(checkMeasurement({deg2rad(-15.0), 0.0, 0.0}, r, S, cfg), OutlierReason::kTowerLimit);
  EXPECT_EQ(checkMeasurement({0.0, deg2rad(15.0), 0.0}, r, S, cfg), OutlierReason::kTowerLimit);
  EXPECT_EQ(checkMeasurement({0.0, deg2rad(-20.0), 0.0}, r, S, cfg), OutlierReason::kTowerLimit);
  // A pose flipped by 180 deg in roll is far outside.
  EXPECT_EQ(checkMeasurement({deg2rad(178.0), 0.0, 0.0}, r, S, cfg), OutlierReason::kTowerLimit);
  OutlierGateConfig tall;
  tall.tower_limit_rad = deg2rad(30.0);
  EXPECT_EQ(checkMeasurement({deg2rad(20.0), deg2rad(-25.0), 0.0}, r, S, tall),
            OutlierReason::kNone);
  // The range checks come before the innovation check and need no filter state.
  EXPECT_EQ(checkMeasurementRange({deg2rad(16.0), 0.0, 0.0}, cfg), OutlierReason::kTowerLimit);
}

TEST(OutlierGate, YawRangeAcceptsTheWrappedIntervalOnly) {
  const OutlierGateConfig cfg;
  EXPECT_EQ(checkMeasurementRange({0.0, 0.0, kPi}, cfg), OutlierReason::kNone);  // +180 legal
  EXPECT_EQ(checkMeasurementRange({0.0, 0.0, -kPi + 1e-12}, cfg), OutlierReason::kNone);
  EXPECT_EQ(checkMeasurementRange({0.0, 0.0, kPi + 1e-9}, cfg), OutlierReason::kYawRange);
  EXPECT_EQ(checkMeasurementRange({0.0, 0.0, -4.0}, cfg), OutlierReason::kYawRange);
  EXPECT_EQ(checkMeasurementRange({0.0, 0.0, 7.0}, cfg), OutlierReason::kYawRange);
}

TEST(OutlierGate, NonFiniteIsRejected) {
  const OutlierGateConfig cfg;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(checkMeasurementRange({nan, 0.0, 0.0}, cfg), OutlierReason::kNotFinite);
  EXPECT_EQ(checkMeasurementRange({0.0, inf, 0.0}, cfg), OutlierReason::kNotFinite);
  EXPECT_EQ(checkMeasurementRange({0.0, 0.0, -inf}, cfg), OutlierReason::kNotFinite);
  // A NaN residual or spread (a broken filter) rejects rather than accepts, with either
  // innovation test.
  for (const OutlierGateConfig& c : {cfg, paperGate()}) {
    SCOPED_TRACE(c.kind == GateKind::kPaper ? "paper" : "chi-square");
    EXPECT_EQ(checkMeasurement(kLevel, Vec3(nan, 0, 0), Mat3::Identity(), c),
              OutlierReason::kInnovation);
    EXPECT_EQ(checkMeasurement(kLevel, Vec3::Zero(), diagS(nan, 1, 1), c),
              OutlierReason::kInnovation);
  }
  // A NaN NIS handed in by the caller rejects too.
  EXPECT_EQ(checkMeasurement(kLevel, Vec3::Zero(), Mat3::Identity(), nan, cfg),
            OutlierReason::kInnovation);
}

// ---- the chi-square gate (the default) ----------------------------------------------

TEST(OutlierGate, DefaultIsTheChiSquareGateAtOneInAThousand) {
  const OutlierGateConfig cfg;
  EXPECT_EQ(cfg.kind, GateKind::kChiSquare);
  EXPECT_NEAR(cfg.nis_threshold, chiSquareQuantile(0.999, 3), 1e-3);
}

TEST(OutlierGate, NormalisedInnovationSquaredByHand) {
  // Diagonal S: the sum of squared per-axis z-scores.
  EXPECT_NEAR(normalisedInnovationSquared(Vec3(0.02, -0.06, 0.04), diagS(1e-4, 4e-4, 16e-4)),
              4.0 + 9.0 + 1.0, 1e-12);
  // A correlated 2x2 block: S = [[1, c], [c, 1]] has S^-1 = [[1, -c], [-c, 1]] / (1 - c^2),
  // so r = (a, b) gives (a^2 - 2 c a b + b^2) / (1 - c^2).
  const double c = 0.8;
  Mat3 S = Mat3::Identity();
  S(0, 1) = S(1, 0) = c;
  const double a = 0.7, b = -0.4;
  EXPECT_NEAR(normalisedInnovationSquared(Vec3(a, b, 0.5), S),
              (a * a - 2.0 * c * a * b + b * b) / (1.0 - c * c) + 0.25, 1e-12);
  // Not positive definite: infinite, so the gate rejects.
  Mat3 bad = Mat3::Identity();
  bad(2, 2) = -1.0;
  EXPECT_EQ(normalisedInnovationSquared(Vec3(0.1, 0, 0), bad),
            std::numeric_limits<double>::infinity());
  EXPECT_EQ(checkMeasurement(kLevel, Vec3(0.1, 0, 0), bad, OutlierGateConfig{}),
            OutlierReason::kInnovation);
}

TEST(OutlierGate, NisGateRejectsAboveTheThresholdOnly) {
  OutlierGateConfig cfg;
  cfg.nis_threshold = 16.266;
  const Mat3 S = diagS(1e-4, 1e-4, 1e-4);
  // The gate compares the NIS it is given, and <= the threshold accepts.
  EXPECT_EQ(checkMeasurement(kLevel, Vec3::Zero(), S, 16.265, cfg), OutlierReason::kNone);
  EXPECT_EQ(checkMeasurement(kLevel, Vec3::Zero(), S, 16.266, cfg), OutlierReason::kNone);
  EXPECT_EQ(checkMeasurement(kLevel, Vec3::Zero(), S, 16.267, cfg), OutlierReason::kInnovation);
  // Computing it: sigma 0.01 on each axis, a residual along (1, 1, 1) of length L has
  // NIS (L / 0.01)^2; sqrt(16.266) * 0.01 = 0.040331...
  const Vec3 dir = Vec3::Ones().normalized();
  EXPECT_EQ(checkMeasurement(kLevel, 0.0403 * dir, S, cfg), OutlierReason::kNone);
  EXPECT_EQ(checkMeasurement(kLevel, 0.0404 * dir, S, cfg), OutlierReason::kInnovation);
  // A tighter threshold rejects what the looser one accepted.
  cfg.nis_threshold = chiSquareQuantile(0.99, 3);  // 11.34
  EXPECT_EQ(checkMeasurement(kLevel, 0.0340 * dir, S, cfg), OutlierReason::kInnovation);
  EXPECT_EQ(checkMeasurement(kLevel, 0.0336 * dir, S, cfg), OutlierReason::kNone);
  // The range checks still come first.
  EXPECT_EQ(checkMeasurement({deg2rad(15.0), 0.0, 0.0}, Vec3::Zero(), S, 0.0, cfg),
            OutlierReason::kTowerLimit);
}

TEST(OutlierGate, ChiSquareGateUsesTheFullCovariance) {
  // Roll and pitch innovations strongly correlated (rho = 0.95, sigma 0.01 each): the joint
  // ellipse is long along (1, 1) and thin along (1, -1).
  const double s = 0.01, rho = 0.95;
  Mat3 S = diagS(s * s, s * s, s * s);
  S(0, 1) = S(1, 0) = rho * s * s;
  const OutlierGateConfig chi2;
  const OutlierGateConfig paper = paperGate();
  // 1.5 sigma on each axis, in opposite directions: inside the per-axis 2-sigma box, far
  // outside the ellipse (NIS = 2 * 1.5^2 / (1 - rho) = 90).
  const Vec3 across(1.5 * s, -1.5 * s, 0.0);
  EXPECT_NEAR(normalisedInnovationSquared(across, S), 90.0, 1e-9);
  EXPECT_EQ(checkMeasurement(kLevel, across, S, paper), OutlierReason::kNone);
  EXPECT_EQ(checkMeasurement(kLevel, across, S, chi2), OutlierReason::kInnovation);
  // 3 sigma on each axis, along the correlation: outside the box, inside the ellipse
  // (NIS = 2 * 3^2 / (1 + rho) = 9.23).
  const Vec3 along(3.0 * s, 3.0 * s, 0.0);
  EXPECT_NEAR(normalisedInnovationSquared(along, S), 18.0 / 1.95, 1e-9);
  EXPECT_EQ(checkMeasurement(kLevel, along, S, paper), OutlierReason::kInnovation);
  EXPECT_EQ(checkMeasurement(kLevel, along, S, chi2), OutlierReason::kNone);
}

// ---- the chi-square distribution ------------------------------------------------------

TEST(ChiSquare, QuantileOfTheGate) {
  // Table values (Abramowitz and Stegun 26.4; NIST/SEMATECH e-Handbook 1.3.6.7.4).
  EXPECT_NEAR(chiSquareQuantile(0.999, 3), 16.266, 5e-4);
  EXPECT_NEAR(chiSquareQuantile(0.999, 3), 16.2662361962, 1e-8);
  EXPECT_NEAR(chiSquareQuantile(0.95, 1), 3.841458820694, 1e-8);
  EXPECT_NEAR(chiSquareQuantile(0.95, 3), 7.814727903251, 1e-8);
  EXPECT_NEAR(chiSquareQuantile(0.95, 10), 18.307038053275, 1e-8);
  EXPECT_NEAR(chiSquareQuantile(0.5, 2), 2.0 * std::log(2.0), 1e-9);  // median of Exp(1/2)
}

TEST(ChiSquare, CdfAgainstClosedForms) {
  for (const int dof : {1, 2, 3, 10}) {
    for (const double x : {0.01, 0.1, 0.5, 1.0, 2.0, 3.0, 5.0, 7.8, 11.0, 16.266, 25.0, 40.0}) {
      EXPECT_NEAR(chiSquareCdf(x, dof), closedFormChiSquareCdf(x, dof), 1e-12)
          << "dof " << dof << " x " << x;
    }
  }
  // Known values: P(chi2_1 <= 1) = erf(1/sqrt2), P(chi2_2 <= 2) = 1 - 1/e, the 0.95 points.
  EXPECT_NEAR(chiSquareCdf(1.0, 1), 0.682689492137086, 1e-12);
  EXPECT_NEAR(chiSquareCdf(2.0, 2), 1.0 - std::exp(-1.0), 1e-12);
  EXPECT_NEAR(chiSquareCdf(7.814727903251, 3), 0.95, 1e-10);
  EXPECT_NEAR(chiSquareCdf(18.307038053275, 10), 0.95, 1e-10);
  EXPECT_NEAR(chiSquareCdf(16.2662361962, 3), 0.999, 1e-10);
  // Edges: nothing below zero, everything at infinity, no distribution without dof.
  EXPECT_EQ(chiSquareCdf(0.0, 3), 0.0);
  EXPECT_EQ(chiSquareCdf(-1.0, 3), 0.0);
  EXPECT_EQ(chiSquareCdf(std::numeric_limits<double>::infinity(), 3), 1.0);
  EXPECT_TRUE(std::isnan(chiSquareCdf(1.0, 0)));
}

TEST(ChiSquare, QuantileInvertsTheCdf) {
  for (const int dof : {1, 2, 3, 6, 10, 48}) {
    double previous = 0.0;
    for (const double p : {1e-4, 0.01, 0.3, 0.5, 0.9, 0.99, 0.999, 1.0 - 1e-9}) {
      const double x = chiSquareQuantile(p, dof);
      EXPECT_NEAR(chiSquareCdf(x, dof), p, 1e-9) << "dof " << dof << " p " << p;
      EXPECT_GT(x, previous);  // increasing in p
      previous = x;
    }
  }
  EXPECT_TRUE(std::isnan(chiSquareQuantile(0.0, 3)));
  EXPECT_TRUE(std::isnan(chiSquareQuantile(1.0, 3)));
  EXPECT_TRUE(std::isnan(chiSquareQuantile(0.5, 0)));
}

TEST(OutlierGate, ReasonNames) {
  EXPECT_STREQ(outlierReasonName(OutlierReason::kNone), "none");
  EXPECT_STREQ(outlierReasonName(OutlierReason::kInnovation), "innovation");
  EXPECT_STREQ(outlierReasonName(OutlierReason::kTowerLimit), "tower_limit");
  EXPECT_STREQ(outlierReasonName(OutlierReason::kYawRange), "yaw_range");
  EXPECT_STREQ(outlierReasonName(OutlierReason::kNotFinite), "not_finite");
}
