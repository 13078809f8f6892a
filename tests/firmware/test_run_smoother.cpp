// The replay smoother's sigma (firmware::smoothRun): measurement errors correlated in
// time do not average, and the smoother's own carried fraction, learnt from its residuals,
// keeps its sigma honest; for white errors it adds next to nothing. Synthetic recorded
// runs (no rendering, tests/support/ar1_attitude_run.hpp): a smooth slew and wobble at
// 30 Hz, each run's R fixed and correlated, the error AR(1) in time with lag-one
// correlation rho and covariance R, or two such parts together.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "../support/ar1_attitude_run.hpp"
#include "smoothing/run_smoother.hpp"
#include "tagtruth/core/estimation/attitude_ekf.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace {

using namespace tagtruth;
using core::Mat3;
using core::Vec3;

struct SmoothedFigures {
  double nees = 0.0;      // mean attitude NEES of the smoothed estimate
  double within2 = 0.0;   // fraction of axis errors within 2 sigma
  double fraction = 0.0;  // mean SmoothedEstimate::carried_fraction
};

// The runs' error: AR(1) of lag-one correlation rho, plus a slow part (slow_rho) holding
// slow_share of R.
struct ErrorModel {
  double rho = 0.0;
  double slow_rho = 0.0;
  double slow_share = 0.0;
};

// The smoothed estimates' NEES and 2-sigma coverage against a run's truth, summed over
// runs (the start's few frames left out).
struct NeesTally {
  double nees = 0.0, within2 = 0.0, frames = 0.0, axes = 0.0;
  void add(const std::vector<firmware::SmoothedEstimate>& out,
           const std::vector<firmware::RecordedFrame>& recorded,
           const tagtruth::testing::Ar1AttitudeRun& r) {
    for (std::size_t k = 0; k < recorded.size(); ++k) {
      if (!out[k].valid || recorded[k].t_s < 1.0) continue;
      const Vec3 e = tagtruth::testing::ar1RunError(out[k].attitude, r.truth[k]);
      const Mat3& P = out[k].attitude_covariance;
      nees += e.dot(P.ldlt().solve(e));
      for (int i = 0; i < 3; ++i) {
        if (std::abs(e[i]) <= 2.0 * std::sqrt(P(i, i))) within2 += 1.0;
        axes += 1.0;
      }
      frames += 1.0;
    }
  }
  [[nodiscard]] double meanNees() const { return nees / frames; }
  [[nodiscard]] double fractionWithin2() const { return within2 / axes; }
};

SmoothedFigures smoothRuns(const ErrorModel& model, firmware::SmoothingOptions options,
                           std::uint32_t seed) {
  constexpr int kRuns = 20;
  constexpr int kFrames = 240;
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  SmoothedFigures f;
  NeesTally tally;
  double n = 0.0;
  for (int run = 0; run < kRuns; ++run) {
    const tagtruth::testing::Ar1AttitudeRun r = tagtruth::testing::makeTwoPartAttitudeRun(
        rng, n01, u01, model.rho, model.slow_rho, model.slow_share, kFrames);
    std::vector<firmware::RecordedFrame> frames(r.t_s.size());
    for (std::size_t k = 0; k < frames.size(); ++k) {
      firmware::RecordedFrame& frame = frames[k];
      frame.t_s = r.t_s[k];
      frame.sample.has_measurement = true;
      frame.sample.measured = r.measured[k];
      frame.sample.meas_covariance = r.R;
      frame.sample.carried_reference = r.R;
      frame.sample.meas_strong = true;
    }
    firmware::SmoothingStats stats;
    const std::vector<firmware::SmoothedEstimate> out =
        firmware::smoothRun(frames, core::EkfConfig{}, stats, options);
    tally.add(out, frames, r);
    for (std::size_t k = 0; k < frames.size(); ++k) {
      if (!out[k].valid || frames[k].t_s < 1.0) continue;  // the start's few frames
      f.fraction += out[k].carried_fraction;
      n += 1.0;
    }
  }
  f.nees = tally.meanNees();
  f.within2 = tally.fractionWithin2();
  f.fraction /= n;
  return f;
}

constexpr firmware::SmoothingOptions kOff{false, false};
constexpr firmware::SmoothingOptions kWhiteTwin{true, false};
constexpr firmware::SmoothingOptions kTwins{true, true};

}  // namespace

// With the white twin's deficit taken whole, the shorter the correlation the more cautious
// the sigma (NEES 2.2-2.4 at rho 0.5 over four seeds): a short-lived shared error leaves
// the residuals faster than it enters the estimate. The correlated twins give 2.7-3.1 at
// every rho.
TEST(RunSmoother, CorrelatedErrorsNeedTheSmoothersOwnCarriedFraction) {
  for (const double rho : {0.5, 0.7, 0.9}) {
    const ErrorModel m{rho};
    const SmoothedFigures off = smoothRuns(m, kOff, 20261217u);
    const SmoothedFigures on = smoothRuns(m, kTwins, 20261217u);
    // The white twin's deficit whole, for comparison (asserted at the shortest rho).
    const SmoothedFigures white = smoothRuns(m, kWhiteTwin, 20261217u);
    std::printf(
        "AR(1) rho %.1f: smoothed mean NEES without the carried term %.2f (within 2 sigma "
        "%.3f), white twin %.2f (%.3f), correlated twins %.2f (%.3f); fraction %.2f\n",
        rho, off.nees, off.within2, white.nees, white.within2, on.nees, on.within2, on.fraction);
    EXPECT_GT(off.nees, 6.0);  // the smoother averages errors that do not average
    EXPECT_GT(on.nees, 2.55);
    EXPECT_LT(on.nees, 3.5);
    EXPECT_GT(on.within2, 0.9);
    EXPECT_GT(on.fraction, 0.1);
    EXPECT_EQ(off.fraction, 0.0);
    if (rho < 0.6) {
      EXPECT_GT(on.nees, white.nees + 0.3);
    }
  }
}

// Errors that are not one AR(1): a short-lived part and one that lasts longer than the
// smoother's span, together. The twins match one correlation to both and still give an
// honest sigma (NEES 2.8-3.2 over four seeds).
TEST(RunSmoother, AShortAndALongSharedPartTogetherKeepAnHonestSigma) {
  for (const ErrorModel m : {ErrorModel{0.5, 0.995, 0.5}, ErrorModel{0.0, 0.995, 0.5}}) {
    const SmoothedFigures off = smoothRuns(m, kOff, 20261219u);
    const SmoothedFigures on = smoothRuns(m, kTwins, 20261219u);
    std::printf(
        "rho %.2f + %.0f %% of R at %.3f: smoothed mean NEES without the carried term %.2f, "
        "with it %.2f (within 2 sigma %.3f); fraction %.2f\n",
        m.rho, 100.0 * m.slow_share, m.slow_rho, off.nees, on.nees, on.within2, on.fraction);
    EXPECT_GT(off.nees, 6.0);
    EXPECT_GT(on.nees, 2.5);
    EXPECT_LT(on.nees, 3.5);
    EXPECT_GT(on.within2, 0.9);
  }
}

TEST(RunSmoother, WhiteErrorsKeepTheirSigma) {
  const SmoothedFigures off = smoothRuns(ErrorModel{}, kOff, 20261218u);
  const SmoothedFigures on = smoothRuns(ErrorModel{}, kTwins, 20261218u);
  std::printf(
      "white: smoothed mean NEES without the carried term %.2f, with it %.2f; fraction %.3f\n",
      off.nees, on.nees, on.fraction);
  EXPECT_GT(off.nees, 2.2);
  EXPECT_LT(off.nees, 3.6);
  EXPECT_LT(on.fraction, 0.15);
  // A smoothed P is about R / 30 here, so a fraction of a few per cent of R is worth a
  // fifth of the NEES: a little more cautious, not more.
  EXPECT_GT(on.nees, 0.75 * off.nees);
}

namespace {

struct PriorFigures {
  double nees = 0.0;       // mean attitude NEES of the smoothed estimate
  double within2 = 0.0;    // fraction of axis errors within 2 sigma
  double added_deg = 0.0;  // mean SmoothingStats::prior_added_rad, in degrees
};

constexpr double kStatedPivotSigma = 0.005 * core::kPi / 180.0;  // rad

// One run's frames, every measurement turned by `turn` (a pivot prior that is off), with
// the pivot's stated systematic sigma kStatedPivotSigma; the image-only poses beside them
// unbiased and twice as noisy.
std::vector<firmware::RecordedFrame> priorRunFrames(const tagtruth::testing::Ar1AttitudeRun& r,
                                                    const Mat3& turn, std::mt19937& rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  const Eigen::LLT<Mat3> llt(r.R);
  std::vector<firmware::RecordedFrame> frames(r.t_s.size());
  for (std::size_t k = 0; k < frames.size(); ++k) {
    firmware::RecordedFrame& frame = frames[k];
    const Mat3 R_meas = turn * core::rotationFromEuler321(r.measured[k]);
    const Vec3 image_error = 2.0 * Vec3(llt.matrixL() * Vec3(n01(rng), n01(rng), n01(rng)));
    const Vec3 image = r.truth[k] + image_error;
    const Mat3 R_image =
        core::rotationFromEuler321(core::Euler321{image.x(), image.y(), image.z()});
    frame.t_s = r.t_s[k];
    frame.sample.has_measurement = true;
    frame.sample.measured = core::euler321FromRotation(R_meas);
    frame.sample.meas_covariance = r.R;
    frame.sample.carried_reference = r.R;
    frame.sample.meas_strong = true;
    frame.sample.systematic_covariance = kStatedPivotSigma * kStatedPivotSigma * Mat3::Identity();
    frame.prior_vs_image = true;
    frame.prior_rotation_C = core::logSO3(R_meas * R_image.transpose());
    frame.R_CB = R_meas;  // R_IC = I
  }
  return frames;
}

// Runs whose every measurement used a pivot prior that is off: each is turned by one
// rotation bias_I (rad, in I = C here) that its stated systematic sigma (0.005 deg) does
// not cover. The image-only poses beside them are unbiased and twice as noisy.
PriorFigures smoothPriorRuns(const Vec3& bias_I, firmware::SmoothingOptions options,
                             std::uint32_t seed) {
  constexpr int kRuns = 20;
  constexpr int kFrames = 240;
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const Mat3 turn = core::expSO3(bias_I);
  PriorFigures f;
  NeesTally tally;
  for (int run = 0; run < kRuns; ++run) {
    const tagtruth::testing::Ar1AttitudeRun r =
        tagtruth::testing::makeAr1AttitudeRun(rng, n01, u01, 0.0, kFrames);
    const std::vector<firmware::RecordedFrame> frames = priorRunFrames(r, turn, rng);
    firmware::SmoothingStats stats;
    const std::vector<firmware::SmoothedEstimate> out =
        firmware::smoothRun(frames, core::EkfConfig{}, stats, options);
    f.added_deg += core::rad2deg(stats.prior_added_rad) / kRuns;
    tally.add(out, frames, r);
  }
  f.nees = tally.meanNees();
  f.within2 = tally.fractionWithin2();
  return f;
}

constexpr firmware::SmoothingOptions kNoPriorTerm{true, true, false};

}  // namespace

// A wrong pivot turns every measurement alike. No residual shows it and the smoother
// cannot average it; the image-only poses are not turned, so the mean rotation from them
// to the measurements does show it, and the smoothed sigma counts it (NEES 8.5 -> 2.5).
TEST(RunSmoother, APivotPriorThatTurnsEveryMeasurementIsCounted) {
  const Vec3 bias = core::deg2rad(1.0) * Vec3(0.03, -0.05, 0.02);
  const PriorFigures without = smoothPriorRuns(bias, kNoPriorTerm, 20261220u);
  const PriorFigures with = smoothPriorRuns(bias, kTwins, 20261220u);
  std::printf(
      "pivot prior off by %.3f deg: smoothed mean NEES without the prior disagreement %.2f "
      "(within 2 sigma %.3f), with it %.2f (%.3f), adding %.4f deg\n",
      core::rad2deg(bias.norm()), without.nees, without.within2, with.nees, with.within2,
      with.added_deg);
  EXPECT_GT(without.nees, 8.0);
  EXPECT_GT(with.nees, 1.5);
  EXPECT_LT(with.nees, 4.2);
  EXPECT_GT(with.within2, 0.85);
  EXPECT_GT(with.added_deg, 0.7 * core::rad2deg(bias.norm()));
  EXPECT_LT(with.added_deg, 1.3 * core::rad2deg(bias.norm()));
}

// With a right pivot the mean rotation is noise about zero, and the term adds about the
// mean's own sigma: a little more cautious (NEES 2.02 -> 1.84 here), not more.
TEST(RunSmoother, ARightPivotPriorAddsLittle) {
  const PriorFigures without = smoothPriorRuns(Vec3::Zero(), kNoPriorTerm, 20261221u);
  const PriorFigures with = smoothPriorRuns(Vec3::Zero(), kTwins, 20261221u);
  std::printf(
      "pivot prior right: smoothed mean NEES without the prior disagreement %.2f, with it "
      "%.2f, adding %.4f deg\n",
      without.nees, with.nees, with.added_deg);
  EXPECT_GT(with.nees, 0.85 * without.nees);
  EXPECT_LE(with.nees, without.nees);
  EXPECT_LT(with.added_deg, 0.25 * core::rad2deg(0.062));
}

// The sigma budget replay prints: each part's RMS, whose squares add up to the mean of
// sigma^2 over the smoothed frames; a part that is switched off is zero, and the pivot's
// is the sigma the frames state for it.
TEST(RunSmoother, TheSigmaBudgetsPartsAddUpToTheSmoothedSigma) {
  std::mt19937 rng(20261222u);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const tagtruth::testing::Ar1AttitudeRun r =
      tagtruth::testing::makeAr1AttitudeRun(rng, n01, u01, 0.8, 240);
  const Vec3 bias = core::deg2rad(1.0) * Vec3(0.03, -0.05, 0.02);
  const std::vector<firmware::RecordedFrame> frames = priorRunFrames(r, core::expSO3(bias), rng);
  for (const firmware::SmoothingOptions options :
       {kTwins, kNoPriorTerm, firmware::SmoothingOptions{false, false, true}}) {
    firmware::SmoothingStats stats;
    const std::vector<firmware::SmoothedEstimate> out =
        firmware::smoothRun(frames, core::EkfConfig{}, stats, options);
    Vec3 mean_var = Vec3::Zero();
    for (const firmware::SmoothedEstimate& e : out)
      if (e.valid) mean_var += e.sigma_attitude.cwiseProduct(e.sigma_attitude);
    ASSERT_GT(stats.smoothed_frames, 200u);
    mean_var /= static_cast<double>(stats.smoothed_frames);
    const firmware::SmoothingStats::SigmaBudget& b = stats.budget;
    const Vec3 parts = b.smoothing.cwiseProduct(b.smoothing) + b.pivot.cwiseProduct(b.pivot) +
                       b.carried.cwiseProduct(b.carried) + b.prior.cwiseProduct(b.prior);
    for (int axis = 0; axis < 3; ++axis) {
      EXPECT_NEAR(parts(axis), mean_var(axis), 1e-9 * mean_var(axis)) << "axis " << axis;
      EXPECT_GT(b.smoothing(axis), 0.0);
      EXPECT_NEAR(b.pivot(axis), kStatedPivotSigma, 1e-9 * kStatedPivotSigma);
      EXPECT_EQ(b.carried(axis) > 0.0, options.carried_error) << "axis " << axis;
      EXPECT_EQ(b.prior(axis) > 0.0, options.prior_disagreement) << "axis " << axis;
    }
  }
}
