// The live fixed-lag smoother ([filter] lag_frames): with a lag as long as the run it is
// the Rauch-Tung-Striebel smoother over the run; with a short lag it still beats the
// forward filter; frames whose time did not advance take the next frame's state.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

#include "smoothing/fixed_lag_smoother.hpp"
#include "tagtruth/core/estimation/multi_model_ekf.hpp"
#include "tagtruth/core/estimation/rts_smoother.hpp"

namespace tagtruth::firmware {
namespace {

using core::deg2rad;

core::Euler321 truthAt(double t) {
  return {deg2rad(3.0 * std::sin(2.0 * t)), deg2rad(2.0 * std::cos(1.3 * t)),
          core::wrapAngle(deg2rad(170.0 + 40.0 * t))};
}

struct MeasuredRun {
  std::vector<double> t;
  std::vector<core::AttitudeMeasurement> m;
};

MeasuredRun makeRun(int frames, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, deg2rad(0.05));
  MeasuredRun r;
  for (int k = 0; k < frames; ++k) {
    const double t = k / 30.0;
    core::AttitudeMeasurement m;
    const core::Euler321 e = truthAt(t);
    m.angles = {e.roll + n(rng), e.pitch + n(rng), core::wrapAngle(e.yaw + n(rng))};
    m.R = core::Mat3::Identity() * deg2rad(0.05) * deg2rad(0.05);
    r.t.push_back(t);
    r.m.push_back(m);
  }
  return r;
}

double angleError(const core::ekf::StateVector& x, double t) {
  const core::Euler321 e = truthAt(t);
  const core::Vec3 d(core::wrapAngle(x(0) - e.roll), x(1) - e.pitch, core::wrapAngle(x(2) - e.yaw));
  return d.norm();
}

TEST(FixedLagSmoother, LagAsLongAsTheRunIsTheRtsSmoother) {
  core::EkfConfig c;
  c.model_mixture = false;
  const MeasuredRun run = makeRun(60, 1);
  core::MultiModelEkf ekf(c);
  FixedLagSmoother lag;
  lag.configure(59);
  std::vector<core::EkfStepRecord> records;
  for (std::size_t k = 0; k < run.t.size(); ++k) {
    ekf.step(run.t[k], &run.m[k]);
    lag.push(ekf, false);
    records.push_back(ekf.model(core::MultiModelEkf::kManoeuvre).lastRecord());
  }
  std::vector<core::SmoothedState> full(records.size());
  core::rtsSmooth(records.data(), records.size(), full.data());
  ASSERT_EQ(lag.size(), 60);
  for (std::size_t k = 0; k < records.size(); ++k) {
    const core::SmoothedState s = lag.oldest();
    lag.pop();
    ASSERT_EQ(s.valid, full[k].valid) << k;
    if (!s.valid) continue;
    EXPECT_LT((s.x - full[k].x).cwiseAbs().maxCoeff(), 1e-12) << k;
    EXPECT_LT((s.P - full[k].P).cwiseAbs().maxCoeff(), 1e-15) << k;
  }
}

TEST(FixedLagSmoother, ShortLagBeatsTheForwardFilterAndStaleFramesRepeat) {
  core::EkfConfig c;  // two models, as the loop runs it
  const MeasuredRun run = makeRun(300, 2);
  core::MultiModelEkf ekf(c);
  FixedLagSmoother lag;
  lag.configure(8);
  std::vector<core::ekf::StateVector> forward;
  std::vector<double> times;
  double sq_forward = 0.0, sq_smoothed = 0.0;
  int n = 0;
  std::size_t written = 0;
  const auto drain = [&]() {
    while (lag.size() > lag.lag()) {
      const core::SmoothedState s = lag.oldest();
      lag.pop();
      const std::size_t i = written++;
      if (i == 101) {
        // The duplicate carries frame 100's time, and its smoothed state is of that time.
        ASSERT_TRUE(s.valid);
        EXPECT_LT(core::rad2deg(angleError(s.x, times[i])), 0.2) << "the duplicate frame";
      }
      if (!s.valid || times[i] < 1.0) continue;
      sq_forward += std::pow(angleError(forward[i], times[i]), 2);
      sq_smoothed += std::pow(angleError(s.x, times[i]), 2);
      ++n;
    }
  };
  for (std::size_t k = 0; k < run.t.size(); ++k) {
    ekf.step(run.t[k], &run.m[k]);
    lag.push(ekf, false);
    forward.push_back(ekf.state());
    times.push_back(run.t[k]);
    drain();
    if (k == 100) {
      // A duplicate frame: the estimator ignores it, the smoother gets an identity step.
      EXPECT_TRUE(ekf.step(run.t[k], &run.m[k]).stale_timestamp);
      lag.push(ekf, true);
      forward.push_back(ekf.state());
      times.push_back(run.t[k]);
      drain();
    }
  }
  ASSERT_GT(n, 250);
  std::printf("RMS forward %.4f deg, fixed-lag (8 frames) %.4f deg\n",
              core::rad2deg(std::sqrt(sq_forward / n)), core::rad2deg(std::sqrt(sq_smoothed / n)));
  EXPECT_LT(sq_smoothed, 0.8 * sq_forward);
}

}  // namespace
}  // namespace tagtruth::firmware
