// Monte-Carlo consistency of the attitude filter and the Rauch-Tung-Striebel smoother
// (DESIGN.md "Honest sigma"; Bar-Shalom, Li and Kirubarajan 2001, sec. 5.4): trajectories
// drawn from the filter's own process model (white angular jerk at accel_psd, small rate
// and angle noise; kept gentle so that roll and pitch stay within the tower's range, far
// from the 3-2-1 singularity at pitch +-90 deg), measured at about 30 Hz with jittered times,
// dropped frames and a full, correlated R that changes every frame, as the pose fit's does. No
// rendering: it runs in well under a second.
//
// For a consistent estimator the attitude NEES e^T P^-1 e (3 dof) averaged over M runs at
// one time lies in the chi-square 95 % band [chi2_3M(0.025), chi2_3M(0.975)] / M at about
// 95 % of times, and so does its grand mean. The same holds for the body rates, and for
// the smoother. A filter whose sigma is too large or too small by 20 % leaves the band
// (the negative controls below).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

#include "tagtruth/core/estimation/attitude_ekf.hpp"
#include "tagtruth/core/estimation/outlier_gate.hpp"
#include "tagtruth/core/estimation/rigid_body_model.hpp"
#include "tagtruth/core/estimation/rts_smoother.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

using namespace tagtruth::core;

namespace {

constexpr int kRuns = 60;
constexpr double kDuration_s = 3.0;
constexpr double kFrame_s = 1.0 / 30.0;
constexpr double kWarmUp_s = 0.5;  // the initialising fit's first frames
constexpr int kTruthSubsteps = 20;

EkfConfig testConfig() {
  EkfConfig c;
  c.accel_psd = Vec3::Constant(30.0 * kRadPerDeg * kRadPerDeg);
  c.rate_psd = Vec3::Constant(1.0 * kRadPerDeg * kRadPerDeg);
  c.angle_psd = Vec3::Constant(0.001 * kRadPerDeg * kRadPerDeg);
  c.init_sigma_accel_radps2 = Vec3::Constant(deg2rad(3.0));
  c.init_sigma_rate_radps = Vec3::Zero();
  c.tower_limit_rad = deg2rad(80.0);  // free motion: no tower in this test
  return c;
}

struct Sample {
  double t = 0.0;
  ekf::StateVector truth = ekf::StateVector::Zero();
  bool measured = false;
  AttitudeMeasurement m;
};

// One trajectory of the process model (Euler-Maruyama at kFrame_s / kTruthSubsteps) and its
// measurements.
std::vector<Sample> makeRun(const EkfConfig& c, std::mt19937& rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  ekf::StateVector x = ekf::StateVector::Zero();
  x(ekf::kRoll) = deg2rad(10.0 * (u01(rng) - 0.5));
  x(ekf::kPitch) = deg2rad(10.0 * (u01(rng) - 0.5));
  x(ekf::kYaw) = deg2rad(360.0 * (u01(rng) - 0.5));
  for (int i = 0; i < 3; ++i) {
    x(ekf::kRateIndex + i) = deg2rad(3.0) * n01(rng);
    x(ekf::kAccelIndex + i) = c.init_sigma_accel_radps2[i] * n01(rng);
  }
  const RigidBodyModel model(c.inertia_kgm2, c.torque_free);
  std::vector<Sample> run;
  double t = 0.0;
  while (t < kDuration_s) {
    const double dt = kFrame_s * (1.0 + 0.1 * (u01(rng) - 0.5));  // +-5 % jitter
    const double h = dt / kTruthSubsteps;
    for (int s = 0; s < kTruthSubsteps; ++s) {
      x = model.integrateRk4(x, h);
      for (int i = 0; i < 3; ++i) {
        x(ekf::kAngleIndex + i) += std::sqrt(c.angle_psd[i] * h) * n01(rng);
        x(ekf::kRateIndex + i) += std::sqrt(c.rate_psd[i] * h) * n01(rng);
        x(ekf::kAccelIndex + i) += std::sqrt(c.accel_psd[i] * h) * n01(rng);
      }
    }
    t += dt;
    x(ekf::kRoll) = wrapAngle(x(ekf::kRoll));
    x(ekf::kYaw) = wrapAngle(x(ekf::kYaw));
    Sample smp;
    smp.t = t;
    smp.truth = x;
    smp.measured = u01(rng) > 0.05;  // 5 % of frames without tags
    if (smp.measured) {
      // R = Q diag(s^2) Q^T with a random rotation Q: correlations up to about +-0.8.
      const Vec3 s(deg2rad(0.02 + 0.2 * u01(rng)), deg2rad(0.02 + 0.2 * u01(rng)),
                   deg2rad(0.02 + 0.2 * u01(rng)));
      const Mat3 Q = rotationFromEuler321(
          Euler321{2.0 * kPi * u01(rng), 0.5 * kPi * (u01(rng) - 0.5), 2.0 * kPi * u01(rng)});
      smp.m.R = Q * s.cwiseProduct(s).asDiagonal() * Q.transpose();
      const Eigen::LLT<Mat3> llt(smp.m.R);
      const Vec3 v = llt.matrixL() * Vec3(n01(rng), n01(rng), n01(rng));
      const Vec3 y = x.segment<3>(ekf::kAngleIndex) + v;
      smp.m.angles = Euler321{wrapAngle(y.x()), y.y(), wrapAngle(y.z())};
      smp.m.strong = true;
    }
    run.push_back(smp);
  }
  return run;
}

struct NeesSeries {
  // Per frame index: the sum over runs of the attitude and rate NEES, and the count.
  std::vector<double> angle, rate;
  std::vector<int> count;
  void add(std::size_t k, double a, double r) {
    if (angle.size() <= k) {
      angle.resize(k + 1, 0.0);
      rate.resize(k + 1, 0.0);
      count.resize(k + 1, 0);
    }
    angle[k] += a;
    rate[k] += r;
    ++count[k];
  }
};

ekf::StateVector stateError(const ekf::StateVector& est, const ekf::StateVector& truth) {
  ekf::StateVector e = est - truth;
  e(ekf::kRoll) = wrapAngle(e(ekf::kRoll));
  e(ekf::kYaw) = wrapAngle(e(ekf::kYaw));
  return e;
}

void addNees(NeesSeries& series, std::size_t k, const ekf::StateVector& e,
             const ekf::StateMatrix& P) {
  const Vec3 ea = e.segment<3>(ekf::kAngleIndex), er = e.segment<3>(ekf::kRateIndex);
  const Mat3 Pa = P.block<3, 3>(ekf::kAngleIndex, ekf::kAngleIndex);
  const Mat3 Pr = P.block<3, 3>(ekf::kRateIndex, ekf::kRateIndex);
  series.add(k, ea.dot(Pa.ldlt().solve(ea)), er.dot(Pr.ldlt().solve(er)));
}

// Runs the filter and the smoother over kRuns trajectories. sigma_scale scales every R the
// filter is given (not the noise drawn): 1 is the honest filter, others the controls.
void monteCarlo(double sigma_scale, NeesSeries& filter, NeesSeries& smoother) {
  const EkfConfig c = testConfig();
  std::mt19937 rng(20261216u);
  for (int run = 0; run < kRuns; ++run) {
    const std::vector<Sample> samples = makeRun(c, rng);
    AttitudeEkf ekf(c);
    std::vector<EkfStepRecord> records;
    records.reserve(samples.size());
    for (const Sample& s : samples) {
      AttitudeMeasurement m = s.m;
      m.R *= sigma_scale * sigma_scale;
      ekf.step(s.t, s.measured ? &m : nullptr);
      records.push_back(ekf.lastRecord());
    }
    if (std::getenv("TAGTRUTH_MC_VERBOSE") != nullptr)
      std::printf("run %d: revoked %u recovered %u reinit %u\n", run, ekf.revocationCount(),
                  ekf.recoveryCount(), ekf.reinitialisationCount());
    std::vector<SmoothedState> smoothed(records.size());
    rtsSmooth(records.data(), records.size(), smoothed.data());
    double worst = 0.0;
    std::size_t worst_k = 0;
    for (std::size_t k = 0; k < samples.size(); ++k) {
      if (samples[k].t < kWarmUp_s || !records[k].valid) continue;
      const ekf::StateVector es = stateError(smoothed[k].x, samples[k].truth);
      const double ns =
          es.head<3>().dot(smoothed[k].P.topLeftCorner<3, 3>().ldlt().solve(es.head<3>()));
      if (ns > worst) {
        worst = ns;
        worst_k = k;
      }
      addNees(filter, k, stateError(records[k].x_post, samples[k].truth), records[k].P_post);
      addNees(smoother, k, stateError(smoothed[k].x, samples[k].truth), smoothed[k].P);
    }
    if (std::getenv("TAGTRUTH_MC_VERBOSE") != nullptr) {
      std::printf("  worst smoother NEES %.1f at %zu\n", worst, worst_k);
      if (worst > 50)
        for (std::size_t k = worst_k > 5 ? worst_k - 5 : 0; k < worst_k + 3 && k < records.size();
             ++k)
          std::printf(
              "    k %zu seg %d rev %d meas %d filt err %.4f sm err %.4f deg, truth pitch %.2f\n",
              k, records[k].segment_start, records[k].revokes_previous, samples[k].measured,
              rad2deg(stateError(records[k].x_post, samples[k].truth).head<3>().norm()),
              rad2deg(stateError(smoothed[k].x, samples[k].truth).head<3>().norm()),
              rad2deg(samples[k].truth(1)));
    }
  }
}

struct BandFigures {
  double mean = 0.0;            // grand mean of the NEES
  double fraction_in_band = 0;  // of frames whose run-average lies in the 95 % band
};

BandFigures band(const std::vector<double>& sums, const std::vector<int>& counts) {
  BandFigures b;
  double total = 0.0;
  int n = 0, frames = 0, inside = 0;
  for (std::size_t k = 0; k < sums.size(); ++k) {
    const int m = counts[k];
    if (m < kRuns * 9 / 10) continue;  // almost every run has this frame
    const double avg = sums[k] / m;
    const double lo = chiSquareQuantile(0.025, 3 * m) / m;
    const double hi = chiSquareQuantile(0.975, 3 * m) / m;
    ++frames;
    if (avg >= lo && avg <= hi) ++inside;
    total += sums[k];
    n += m;
  }
  b.mean = n > 0 ? total / n : NAN;
  if (std::getenv("TAGTRUTH_MC_VERBOSE") != nullptr)
    for (std::size_t k = 0; k < sums.size(); k += 10)
      std::printf("  frame %zu: mean NEES %.2f over %d runs\n", k,
                  counts[k] ? sums[k] / counts[k] : 0.0, counts[k]);
  b.fraction_in_band = frames > 0 ? static_cast<double>(inside) / frames : 0.0;
  return b;
}

// The grand mean's band: conservative (frames are correlated in time, so the grand mean
// spreads more than 3 * runs * frames independent dof would say; the per-frame band of
// kRuns runs is used instead).
double bandLow() {
  return chiSquareQuantile(0.025, 3 * kRuns) / kRuns;
}
double bandHigh() {
  return chiSquareQuantile(0.975, 3 * kRuns) / kRuns;
}

}  // namespace

TEST(FilterConsistency, FilterAndSmootherNeesInTheChiSquareBand) {
  NeesSeries filter, smoother;
  monteCarlo(1.0, filter, smoother);
  const BandFigures fa = band(filter.angle, filter.count), fr = band(filter.rate, filter.count);
  const BandFigures sa = band(smoother.angle, smoother.count),
                    sr = band(smoother.rate, smoother.count);
  std::printf(
      "%d runs: 95%% band [%.2f, %.2f]; mean NEES (fraction of frames in band): filter attitude "
      "%.2f (%.2f), rates %.2f (%.2f); smoother attitude %.2f (%.2f), rates %.2f (%.2f)\n",
      kRuns, bandLow(), bandHigh(), fa.mean, fa.fraction_in_band, fr.mean, fr.fraction_in_band,
      sa.mean, sa.fraction_in_band, sr.mean, sr.fraction_in_band);
  for (const BandFigures* b : {&fa, &fr, &sa, &sr}) {
    EXPECT_GE(b->mean, bandLow());
    EXPECT_LE(b->mean, bandHigh());
    EXPECT_GE(b->fraction_in_band, 0.85);
  }
}

// Negative controls: the same test must see a filter told that its measurements are 25 %
// worse (sigma too large) or 25 % better (too small) than they are.
TEST(FilterConsistency, MisstatedMeasurementNoiseLeavesTheBand) {
  NeesSeries pessimistic, pessimistic_s, optimistic, optimistic_s;
  monteCarlo(1.25, pessimistic, pessimistic_s);
  monteCarlo(0.75, optimistic, optimistic_s);
  const double low = band(pessimistic.angle, pessimistic.count).mean;
  const double high = band(optimistic.angle, optimistic.count).mean;
  std::printf("attitude NEES with R x 1.25^2: %.2f; with R x 0.75^2: %.2f\n", low, high);
  EXPECT_LT(low, bandLow());
  EXPECT_GT(high, bandHigh());
}
