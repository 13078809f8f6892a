// The frames' time offset against a reference rate log (compare/time_offset.hpp): on
// synthetic runs (no rendering) of measured attitudes, against a gyro with
// white noise and a bias, the offset comes back within its sigma, and that sigma is honest
// over many runs, for white and for correlated measurement errors.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "compare/estimate_log.hpp"
#include "compare/time_offset.hpp"
#include "tagtruth/core/estimation/rigid_body_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace {

using namespace tagtruth;
using core::Vec3;

constexpr double kFrame = 1.0 / 30.0;
constexpr double kGyroInterval = 0.01;

// A testbed's motion: roll and pitch wobble, yaw slewing back and forth (up to 30 deg/s).
struct Motion {
  double phase = 0.0;
  [[nodiscard]] Vec3 angles(double t) const {
    return {core::deg2rad(5.0) * std::sin(1.3 * t + phase),
            core::deg2rad(4.0) * std::sin(1.7 * t + 2.0 * phase),
            core::deg2rad(60.0) * std::sin(0.5 * t + 3.0 * phase)};
  }
  [[nodiscard]] Vec3 eulerRates(double t) const {
    return {core::deg2rad(5.0) * 1.3 * std::cos(1.3 * t + phase),
            core::deg2rad(4.0) * 1.7 * std::cos(1.7 * t + 2.0 * phase),
            core::deg2rad(60.0) * 0.5 * std::cos(0.5 * t + 3.0 * phase)};
  }
  [[nodiscard]] Vec3 bodyRates(double t) const {
    return core::bodyRatesFromEulerRates(angles(t), eulerRates(t));
  }
};

struct SyntheticRun {
  std::vector<firmware::FrameAttitude> frames;
  std::vector<firmware::RateSample> gyro;
};

// frames frames of a run whose frames show the gyro's time t + tau; the measurement error
// AR(1) with lag-one correlation rho and a per-run R of 0.02-0.12 deg per axis; the gyro at
// 100 Hz with 0.05 deg/s of white noise and a bias of up to 0.2 deg/s.
// outliers: the fraction of frames whose pose is off by 1-3 deg about a random axis (a
// wrong hypothesis the loop's gate let through), drawn after the rest.
SyntheticRun makeRun(std::mt19937& rng, double tau, double rho, int frames, double outliers = 0.0) {
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  Motion motion;
  motion.phase = 2.0 * core::kPi * u01(rng);
  const Vec3 s(core::deg2rad(0.02 + 0.1 * u01(rng)), core::deg2rad(0.02 + 0.1 * u01(rng)),
               core::deg2rad(0.02 + 0.1 * u01(rng)));
  const core::Mat3 R = s.cwiseProduct(s).asDiagonal();
  const Eigen::LLT<core::Mat3> llt(R);
  Vec3 v = llt.matrixL() * Vec3(n01(rng), n01(rng), n01(rng));
  SyntheticRun run;
  for (int k = 0; k < frames; ++k) {
    const double true_t = 1.0 + k * kFrame;
    if (k > 0)
      v = rho * v +
          std::sqrt(1.0 - rho * rho) * (llt.matrixL() * Vec3(n01(rng), n01(rng), n01(rng))).eval();
    Vec3 y = motion.angles(true_t) + v;
    if (outliers > 0.0 && u01(rng) < outliers)
      y += core::deg2rad(1.0 + 2.0 * u01(rng)) * Vec3(n01(rng), n01(rng), n01(rng)).normalized();
    firmware::FrameAttitude f;
    f.t_s = true_t - tau;  // the frame's stamp: it shows the gyro's t_s + tau
    f.valid = true;
    f.measured = core::Euler321{core::wrapAngle(y.x()), y.y(), core::wrapAngle(y.z())};
    f.R = R;
    run.frames.push_back(f);
  }
  const Vec3 bias = core::deg2rad(0.2) * Vec3(u01(rng) - 0.5, u01(rng) - 0.5, u01(rng) - 0.5);
  const double end = 1.0 + frames * kFrame + 1.0;
  for (int j = 0; j * kGyroInterval < end; ++j) {
    const double t = j * kGyroInterval;
    run.gyro.push_back(
        {t, motion.bodyRates(t) + bias + core::deg2rad(0.05) * Vec3(n01(rng), n01(rng), n01(rng)),
         j + 2});
  }
  return run;
}

struct Figures {
  double mean_error = 0.0;        // s
  double mean_sigma = 0.0;        // s
  double normalised = 0.0;        // mean (error / sigma)^2
  double model_normalised = 0.0;  // the same with the model's sigma
  double within2 = 0.0;           // fraction with |error| <= 2 sigma
  double mean_nis = 0.0;
  int failed = 0;
};

Figures monteCarlo(double rho, std::uint32_t seed, int runs, double outliers = 0.0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  Figures f;
  int n = 0;
  for (int r = 0; r < runs; ++r) {
    const double tau = 0.1 * (u01(rng) - 0.5);
    const SyntheticRun run = makeRun(rng, tau, rho, 300, outliers);
    // A narrower, coarser scan than the default (the true tau is within +- 50 ms), so that
    // the sanitizer build runs the test in about a minute.
    firmware::TimeOffsetOptions options;
    options.search_s = 0.1;
    options.step_s = 0.01;
    const firmware::TimeOffsetResult o =
        firmware::estimateTimeOffset(run.frames, run.gyro, options);
    if (!o.ok) {
      ++f.failed;
      ADD_FAILURE() << "run " << r << ": " << o.error;
      continue;
    }
    const double e = o.offset_s - tau;
    f.mean_error += e;
    f.mean_sigma += o.sigma_s;
    f.normalised += (e / o.sigma_s) * (e / o.sigma_s);
    f.model_normalised += (e / o.model_sigma_s) * (e / o.model_sigma_s);
    f.mean_nis += o.mean_nis;
    if (std::abs(e) <= 2.0 * o.sigma_s) f.within2 += 1.0;
    ++n;
  }
  if (n > 0) {
    f.mean_error /= n;
    f.mean_sigma /= n;
    f.normalised /= n;
    f.model_normalised /= n;
    f.mean_nis /= n;
    f.within2 /= n;
  }
  return f;
}

}  // namespace

TEST(TimeOffset, ComesBackWithinAnHonestSigmaForWhiteAndCorrelatedErrors) {
  constexpr int kRuns = 30;
  // The chi-square 95 % band of a mean of 30 squares of standard normals: [0.56, 1.57].
  for (const double rho : {0.0, 0.8}) {
    const Figures f = monteCarlo(rho, 20261218u, kRuns);
    std::printf(
        "time offset, %d runs of 10 s, AR(1) rho %.1f: mean error %+.3f ms, mean sigma "
        "%.3f ms, mean (error/sigma)^2 %.2f (with the model's sigma %.2f), within 2 sigma "
        "%.2f, mean NIS %.2f\n",
        kRuns, rho, 1e3 * f.mean_error, 1e3 * f.mean_sigma, f.normalised, f.model_normalised,
        f.within2, f.mean_nis);
    EXPECT_EQ(f.failed, 0);
    EXPECT_LT(std::abs(f.mean_error), 3.0 * f.mean_sigma / std::sqrt(double(kRuns)));
    EXPECT_GT(f.normalised, 0.56);
    EXPECT_LT(f.normalised, 1.57);
    EXPECT_GT(f.within2, 0.85);
  }
}

// A few poses far off (3 % of the frames, 1-3 deg: twenty and more of their sigma) must
// not pull the estimate: its error and sigma stay as without them.
TEST(TimeOffset, AFewPosesFarOffDoNotPullIt) {
  constexpr int kRuns = 30;
  const Figures f = monteCarlo(0.0, 20261219u, kRuns, 0.03);
  std::printf(
      "time offset, %d runs with 3 %% of the poses 1-3 deg off: mean error %+.3f ms, mean sigma "
      "%.3f ms, mean (error/sigma)^2 %.2f, within 2 sigma %.2f\n",
      kRuns, 1e3 * f.mean_error, 1e3 * f.mean_sigma, f.normalised, f.within2);
  EXPECT_EQ(f.failed, 0);
  EXPECT_LT(std::abs(f.mean_error), 3.0 * f.mean_sigma / std::sqrt(double(kRuns)));
  EXPECT_GT(f.normalised, 0.56);
  EXPECT_LT(f.normalised, 1.57);
  EXPECT_LT(f.mean_sigma, 0.6e-3) << "about what the clean runs give (0.32 ms)";
}

// The check by halves: on a clean run they agree; when the offset changes half way (here
// by 5 ms, as a restarted camera's might) they lie far apart, which the whole run's sigma
// alone would not say.
TEST(TimeOffset, TheHalvesAgreeOnACleanRunAndNotWhenTheOffsetChanges) {
  std::mt19937 rng(9u);
  SyntheticRun run = makeRun(rng, 0.010, 0.0, 300);
  firmware::TimeOffsetOptions options;
  options.search_s = 0.1;
  options.step_s = 0.01;
  const firmware::TimeOffsetHalves clean =
      firmware::estimateTimeOffsetHalves(run.frames, run.gyro, options);
  ASSERT_TRUE(clean.ok) << clean.first.error << " / " << clean.second.error;
  EXPECT_LT(clean.difference_sigma, 3.0);
  EXPECT_NEAR(clean.first.offset_s, 0.010, 3.0 * clean.first.sigma_s);
  EXPECT_NEAR(clean.second.offset_s, 0.010, 3.0 * clean.second.sigma_s);
  EXPECT_LT(clean.first.frames + clean.second.frames, run.frames.size() + 1);
  // The second half's frames stamped 5 ms early: they show the gyro's t + 15 ms.
  for (std::size_t k = run.frames.size() / 2; k < run.frames.size(); ++k)
    run.frames[k].t_s -= 0.005;
  const firmware::TimeOffsetHalves changed =
      firmware::estimateTimeOffsetHalves(run.frames, run.gyro, options);
  ASSERT_TRUE(changed.ok);
  EXPECT_GT(changed.difference_sigma, 3.0);
  EXPECT_NEAR(changed.second.offset_s - changed.first.offset_s, 0.005, 0.002);
}

// Frames near a gap in the rate log are left out and the filter starts again after it; the
// estimate is the same as without the gap, to within its sigma.
TEST(TimeOffset, AGapInTheRateLogIsLeftOutNotBridged) {
  std::mt19937 rng(7u);
  const SyntheticRun run = makeRun(rng, 0.015, 0.0, 300);
  firmware::TimeOffsetOptions options;
  options.search_s = 0.2;
  const firmware::TimeOffsetResult whole =
      firmware::estimateTimeOffset(run.frames, run.gyro, options);
  ASSERT_TRUE(whole.ok) << whole.error;
  std::vector<firmware::RateSample> gapped;
  for (const firmware::RateSample& r : run.gyro)
    if (r.t_s < 5.0 || r.t_s > 6.0) gapped.push_back(r);
  const firmware::TimeOffsetResult gap = firmware::estimateTimeOffset(run.frames, gapped, options);
  ASSERT_TRUE(gap.ok) << gap.error;
  // The frames whose window t +- (0.2 s + 10 ms) reaches into [5, 6] s are out.
  EXPECT_LT(gap.frames, whole.frames - 30);
  EXPECT_GT(gap.frames, whole.frames - 60);
  EXPECT_NEAR(gap.offset_s, 0.015, 3.0 * gap.sigma_s);
  EXPECT_NEAR(gap.offset_s, whole.offset_s, 2.0 * gap.sigma_s);
  EXPECT_GT(gap.sigma_s, whole.sigma_s * 0.9) << "fewer frames inform it less";
}

// What cannot be estimated is said so: a rate log that misses the frames, and a motion
// whose rate never changes (a time shift is then a constant attitude offset).
TEST(TimeOffset, SaysWhenItCannotBeEstimated) {
  std::mt19937 rng(8u);
  const SyntheticRun run = makeRun(rng, 0.0, 0.0, 120);
  std::vector<firmware::RateSample> late;
  for (const firmware::RateSample& r : run.gyro)
    if (r.t_s > 100.0) late.push_back(r);
  for (int k = 0; k < 10; ++k) late.push_back({100.0 + k, Vec3::Zero(), k + 2});
  firmware::TimeOffsetResult r = firmware::estimateTimeOffset(run.frames, late);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.error.find("only 0 measured frames lie inside the rate log"), std::string::npos)
      << r.error;

  // A steady 20 deg/s yaw: frames and gyro agree at every offset up to a bias.
  std::vector<firmware::FrameAttitude> steady;
  std::vector<firmware::RateSample> gyro;
  const double rate = core::deg2rad(20.0);
  for (int k = 0; k < 300; ++k) {
    firmware::FrameAttitude f;
    f.t_s = 1.0 + k * kFrame;
    f.valid = true;
    f.measured = core::Euler321{0.0, 0.0, core::wrapAngle(rate * f.t_s)};
    f.R = core::Mat3::Identity() * core::deg2rad(0.05) * core::deg2rad(0.05);
    steady.push_back(f);
  }
  for (int j = 0; j < 1200; ++j) gyro.push_back({j * kGyroInterval, Vec3(0.0, 0.0, rate), j + 2});
  r = firmware::estimateTimeOffset(steady, gyro);
  EXPECT_FALSE(r.ok);
  EXPECT_TRUE(r.error.find("cannot be told from a bias") != std::string::npos ||
              r.error.find("edge of the search") != std::string::npos ||
              r.error.find("not curved") != std::string::npos)
      << r.error;
}

// The rate log's reader: columns by name, units, and every bad cell named by its line.
TEST(TimeOffset, TheRateLogIsReadByNameAndBadRowsAreNamed) {
  firmware::RateFormat format;
  std::string error;
  ASSERT_TRUE(firmware::parseRateFormat("dps:gx,gy,gz", format, error)) << error;
  std::vector<firmware::RateSample> samples;
  ASSERT_TRUE(firmware::parseRateLog("time,gz,gx,gy\n0.0,3,1,2\n0.01,6,4,5\n", "g.csv", "time",
                                     format, samples, error))
      << error;
  ASSERT_EQ(samples.size(), 2u);
  EXPECT_NEAR(samples[1].rate.x(), core::deg2rad(4.0), 1e-12);
  EXPECT_NEAR(samples[1].rate.z(), core::deg2rad(6.0), 1e-12);
  EXPECT_EQ(samples[1].line, 3);
  firmware::RateFormat rad;
  ASSERT_TRUE(firmware::parseRateFormat("radps:gx,gy,gz", rad, error)) << error;
  ASSERT_TRUE(
      firmware::parseRateLog("time,gx,gy,gz\n0,0.5,0,0\n", "g.csv", "time", rad, samples, error));
  EXPECT_DOUBLE_EQ(samples[0].rate.x(), 0.5);

  EXPECT_FALSE(firmware::parseRateFormat("degps:a,b,c", format, error));
  EXPECT_NE(error.find("unknown unit 'degps'"), std::string::npos) << error;
  EXPECT_FALSE(firmware::parseRateFormat("dps:a,b", format, error));
  EXPECT_NE(error.find("needs 3 columns"), std::string::npos) << error;
  ASSERT_TRUE(firmware::parseRateFormat("dps:gx,gy,gz", format, error));
  EXPECT_FALSE(
      firmware::parseRateLog("t,gx,gy,gz\n0,1,2,3\n", "g.csv", "time", format, samples, error));
  EXPECT_NE(error.find("g.csv:1: no column 'time'"), std::string::npos) << error;
  EXPECT_FALSE(firmware::parseRateLog("time,gx,gy,gz\n0,1,2,3\n0.01,1,x,3\n", "g.csv", "time",
                                      format, samples, error));
  EXPECT_NE(error.find("g.csv:3: column 'gy': 'x' is not a finite number"), std::string::npos)
      << error;
  EXPECT_FALSE(firmware::parseRateLog("time,gx,gy,gz\n0.02,1,2,3\n0.01,1,2,3\n", "g.csv", "time",
                                      format, samples, error));
  EXPECT_NE(error.find("g.csv:3: column 'time': 0.010000 is before the time of line 2"),
            std::string::npos)
      << error;
}
