// The error carried from frame to frame (core::CarriedErrorEstimator, carriedCovariance):
// a filter fed measurements whose errors are correlated in time reports a P that is too
// small, and the carried term learnt from its NIS restores an honest sigma; for white
// errors it adds next to nothing. Synthetic: no rendering.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <random>

#include "../support/ar1_attitude_run.hpp"
#include "tagtruth/core/estimation/carried_error.hpp"
#include "tagtruth/core/estimation/multi_model_ekf.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

using namespace tagtruth::core;

namespace {

struct CarriedFigures {
  double nees_plain = 0.0;    // mean attitude NEES against the filter's own P
  double nees_carried = 0.0;  // against P + carriedCovariance
  double fraction = 0.0;      // mean learnt fraction
};

// kRunsCarried runs of 8 s at 30 Hz of a smooth slew and wobble; each run's R is fixed and
// correlated (a random rotation of random sigmas); the measurement error is AR(1) in time
// with lag-one correlation rho and covariance R at every frame.
CarriedFigures runCarried(double rho, std::uint32_t seed) {
  constexpr int kRunsCarried = 30;
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  CarriedFigures f;
  double n = 0.0;
  for (int run = 0; run < kRunsCarried; ++run) {
    MultiModelEkf ekf(EkfConfig{});  // the pipeline's filter, with its default configuration
    CarriedErrorEstimator carried;
    const tagtruth::testing::Ar1AttitudeRun r =
        tagtruth::testing::makeAr1AttitudeRun(rng, n01, u01, rho, 240);
    for (std::size_t k = 0; k < r.t_s.size(); ++k) {
      const double t = r.t_s[k];
      AttitudeMeasurement m;
      m.angles = r.measured[k];
      m.R = r.R;
      m.strong = true;
      const EkfStepResult step = ekf.step(t, &m);
      if (step.measurement_used && step.innovation_valid) carried.addInnovation(step.nis);
      if (t < 2.0 || !ekf.initialised()) continue;  // learning and convergence
      const Vec3 e = tagtruth::testing::ar1RunError(ekf.attitude(), r.truth[k]);
      const Mat3 P = ekf.attitudeCovariance();
      const Mat3 Pc = P + carriedCovariance(carried.fraction(), r.R, P);
      f.nees_plain += e.dot(P.ldlt().solve(e));
      f.nees_carried += e.dot(Pc.ldlt().solve(e));
      f.fraction += carried.fraction();
      n += 1.0;
    }
  }
  f.nees_plain /= n;
  f.nees_carried /= n;
  f.fraction /= n;
  return f;
}

}  // namespace

TEST(CarriedError, CorrelatedErrorsMakeThePlainSigmaOverConfidentAndTheCarriedTermHonest) {
  for (const double rho : {0.7, 0.9}) {
    const CarriedFigures f = runCarried(rho, 20261217u);
    std::printf("AR(1) rho %.1f: mean NEES plain %.2f, with the carried term %.2f; fraction %.2f\n",
                rho, f.nees_plain, f.nees_carried, f.fraction);
    EXPECT_GT(f.nees_plain, 5.0);  // the filter averages errors that do not average
    EXPECT_GT(f.nees_carried, 2.4);
    EXPECT_LT(f.nees_carried, 4.2);
    EXPECT_GT(f.fraction, 0.4);
  }
}

TEST(CarriedError, WhiteErrorsAddLittle) {
  const CarriedFigures f = runCarried(0.0, 20261218u);
  std::printf("white: mean NEES plain %.2f, with the carried term %.2f; fraction %.3f\n",
              f.nees_plain, f.nees_carried, f.fraction);
  // This gentle motion is well inside the filter's process noise, so its P- is cautious
  // and its NIS a little below 3 with white errors too: the fraction learnt is small, not
  // zero, and the sigma a little more cautious still.
  EXPECT_GT(f.nees_plain, 2.2);
  EXPECT_LT(f.nees_plain, 3.5);
  EXPECT_LT(f.fraction, 0.25);
  EXPECT_GT(f.nees_carried, 0.8 * f.nees_plain);
}

TEST(CarriedError, FractionFollowsTheMeanNis) {
  CarriedErrorEstimator e;
  EXPECT_EQ(e.fraction(), 0.0);                          // no evidence: white
  for (int i = 0; i < 2000; ++i) e.addInnovation(0.75);  // NIS a quarter of 3
  EXPECT_NEAR(e.fraction(), 0.75, 1e-3);
  for (int i = 0; i < 2000; ++i) e.addInnovation(4.0);  // larger than 3: nothing carried
  EXPECT_EQ(e.fraction(), 0.0);
  for (int i = 0; i < 2000; ++i) e.addInnovation(0.0);
  EXPECT_NEAR(e.fraction(), CarriedErrorConfig{}.max_fraction, 1e-12);
  e.addInnovation(std::nan(""));
  e.addInnovation(-1.0);
  EXPECT_NEAR(e.fraction(), CarriedErrorConfig{}.max_fraction, 1e-12);
  e.reset();
  EXPECT_EQ(e.fraction(), 0.0);
  // About 100 measurements of memory: halfway to a new NIS level after about 69.
  for (int i = 0; i < 2000; ++i) e.addInnovation(3.0);
  EXPECT_NEAR(e.fraction(), 0.0, 1e-9);
  for (int i = 0; i < 69; ++i) e.addInnovation(0.0);
  EXPECT_GT(e.fraction(), 0.4);
  EXPECT_LT(e.fraction(), 0.6);
}

TEST(CarriedError, CovarianceIsTheFractionOfWhatOneMeasurementExceedsTheEstimate) {
  const Mat3 R = Vec3(4.0, 1.0, 9.0).asDiagonal();
  const Mat3 P = Vec3(1.0, 2.0, 1.0).asDiagonal();
  const Mat3 C = carriedCovariance(0.5, R, P);
  // 0.5 (R - P) = diag(1.5, -0.5, 4): the negative direction dropped.
  EXPECT_NEAR(C(0, 0), 1.5, 1e-12);
  EXPECT_NEAR(C(1, 1), 0.0, 1e-12);
  EXPECT_NEAR(C(2, 2), 4.0, 1e-12);
  EXPECT_NEAR((C - C.transpose()).norm(), 0.0, 1e-15);
  EXPECT_EQ(carriedCovariance(0.0, R, P), Mat3::Zero());
  // A rotated frame: the same, rotated.
  const Mat3 Q = rotationFromEuler321(Euler321{0.3, -0.2, 1.1});
  const Mat3 Cq = carriedCovariance(0.5, Q * R * Q.transpose(), Q * P * Q.transpose());
  EXPECT_LT((Cq - Q * C * Q.transpose()).norm(), 1e-9);
  const Eigen::SelfAdjointEigenSolver<Mat3> es(Cq);
  EXPECT_GE(es.eigenvalues().minCoeff(), -1e-12);
}
