// The pivot prior's own error in the loop's output (docs/filter.md "Error budget"): once
// the pivot is learnt, each sample's attitude covariance is the filter's own plus the
// pivot's systematic part, and the filter's R is not. Real AttitudeSample values from the
// simulated testbed through the whole pipeline (real AprilTag detection on rendered
// frames). Beside them, the error carried from frame to frame (core::CarriedErrorEstimator)
// and the corner noise by mode (core::CornerModePool).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "app/system.hpp"
#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "smoothing/run_smoother.hpp"
#include "tagtruth/core/estimation/carried_error.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"

namespace tagtruth::firmware {
namespace {

// The default pipeline over kFrames rendered frames of the simulated testbed, started;
// null (and error) when it cannot be. clock must outlive it.
std::unique_ptr<Pipeline> startSimPipeline(const Config& config, std::uint64_t frames,
                                           const platform::SystemClock& clock, std::string& error) {
  RunSetup setup;
  setup.realtime = false;
  setup.max_frames = frames;
  PipelineParts parts;
  std::string banner;
  if (!makePipelineParts(config, setup, parts, banner, error)) return nullptr;
  platform::sim::SimCameraOptions options;
  options.max_frames = frames;
  parts.camera = std::make_unique<platform::sim::SimCamera>(simScenario(config), options);
  std::unique_ptr<Pipeline> p = Pipeline::create(std::move(parts), clock, error);
  if (!p) return nullptr;
  p->setLog(nullptr);
  if (!p->start(error)) return nullptr;
  return p;
}

TEST(PipelinePivot, TheReportedSigmaCarriesThePivotsOwnErrorBesideTheFilters) {
  constexpr std::uint64_t kFrames = 120;  // the pivot is learnt after about 60
  platform::SystemClock clock;
  std::string error;
  std::unique_ptr<Pipeline> p = startSimPipeline(defaultConfig(), kFrames, clock, error);
  ASSERT_NE(p, nullptr) << error;
  int with_prior = 0, without_prior = 0, carried_frames = 0;
  core::Vec3 mean_var = core::Vec3::Zero();  // of the reported sigma, over every estimate
  std::uint64_t estimates = 0;
  for (;;) {
    const StepResult r = p->step(1000);
    if (r == StepResult::kEndOfStream) break;
    if (r != StepResult::kFrame) continue;
    const core::AttitudeSample& s = p->lastSample();
    if ((s.flags & core::kFlagFilterInitialised) != 0) {
      mean_var += s.sigma_attitude.cwiseProduct(s.sigma_attitude);
      ++estimates;
    }
    if (!s.has_measurement || (s.flags & core::kFlagFilterInitialised) == 0) continue;
    const core::Mat3 filter = p->ekf().attitudeCovariance();
    // Reported = the filter's own + the systematic part + the error carried over, whatever
    // they are; the carried part's R is this frame's measurement's.
    EXPECT_EQ(s.carried_reference, s.meas_covariance);
    const core::Mat3 carried =
        core::carriedCovariance(s.carried_fraction, s.carried_reference, filter);
    EXPECT_LT((s.attitude_covariance - filter - s.systematic_covariance - carried).norm(),
              1e-9 * filter.norm());
    if (s.carried_fraction > 0.0) ++carried_frames;
    for (int i = 0; i < 3; ++i)
      EXPECT_NEAR(s.sigma_attitude[i] * s.sigma_attitude[i], s.attitude_covariance(i, i),
                  1e-12 * s.attitude_covariance(i, i));
    if (p->pivot().prior() != nullptr && p->lastPose().pivot_used) {
      ++with_prior;
      // A real share: positive definite, and not lost beside the filter's own.
      EXPECT_GT(s.systematic_covariance.ldlt().vectorD().minCoeff(), 0.0);
      EXPECT_GT(s.systematic_covariance.trace(), 0.01 * filter.trace());
    } else {
      ++without_prior;
      EXPECT_EQ(s.systematic_covariance.norm(), 0.0);  // no pivot, no systematic part
    }
  }
  p->stop();
  EXPECT_GT(with_prior, 20);
  EXPECT_GT(without_prior, 20);
  // The simulator's pose errors carry over from frame to frame (the mean NIS is well
  // below 3), so the carried part is there for most of the run.
  EXPECT_GT(carried_frames, 60);
  // The budget run and replay print: its parts' squares add up to the mean sigma^2, and
  // each part is there.
  const SigmaBudget b = p->sigmaBudget();
  ASSERT_EQ(b.frames, estimates);
  mean_var /= static_cast<double>(estimates);
  const core::Vec3 parts = b.filter.cwiseProduct(b.filter) + b.pivot.cwiseProduct(b.pivot) +
                           b.carried.cwiseProduct(b.carried);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(parts(i), mean_var(i), 1e-9 * mean_var(i)) << "axis " << i;
    EXPECT_GT(b.filter(i), 0.0);
    EXPECT_GT(b.pivot(i), 0.0);
    EXPECT_GT(b.carried(i), 0.0);
  }
}

// [filter] carried_error = false: the reported sigma is the filter's and the pivot's
// alone, and the estimate is the same as with it (only the sigma differs).
TEST(PipelinePivot, WithoutTheCarriedErrorTheSigmaIsTheFiltersAndTheEstimateTheSame) {
  std::vector<core::AttitudeSample> with, without;
  for (const bool carried : {true, false}) {
    Config config = defaultConfig();
    config.measurement_noise.carried_error = carried;
    platform::SystemClock clock;
    std::string error;
    std::unique_ptr<Pipeline> p = startSimPipeline(config, 90, clock, error);
    ASSERT_NE(p, nullptr) << error;
    for (;;) {
      const StepResult r = p->step(1000);
      if (r == StepResult::kEndOfStream) break;
      if (r != StepResult::kFrame) continue;
      const core::AttitudeSample& s = p->lastSample();
      if ((s.flags & core::kFlagFilterInitialised) == 0) continue;
      (carried ? with : without).push_back(s);
      if (!carried) {
        EXPECT_EQ(s.carried_fraction, 0.0);
        EXPECT_LT((s.attitude_covariance - p->ekf().attitudeCovariance() - s.systematic_covariance)
                      .norm(),
                  1e-12 * s.attitude_covariance.norm());
      }
    }
    p->stop();
  }
  ASSERT_EQ(with.size(), without.size());
  ASSERT_GT(with.size(), 60u);
  int larger = 0;
  for (std::size_t i = 0; i < with.size(); ++i) {
    EXPECT_EQ(with[i].attitude.asVector(), without[i].attitude.asVector()) << "frame " << i;
    EXPECT_EQ(with[i].body_rates, without[i].body_rates) << "frame " << i;
    if (with[i].sigma_attitude.sum() > 1.05 * without[i].sigma_attitude.sum()) ++larger;
  }
  EXPECT_GT(larger, 30) << "the carried part should widen the sigma of most frames";
}

// [filter] corner_modes on rendered frames (default preset): the same poses, and an R whose
// size follows the corners' kinds of error. The detector's corners err mostly in a tag's
// growth, which the rotation hardly sees (docs/filter.md "Corner noise by mode"), so by mode
// the R of most frames is smaller than with one variance for every coordinate.
TEST(PipelinePivot, CornerModesChangeTheMeasurementsRAndNotTheirPoses) {
  std::vector<core::AttitudeSample> by_mode, uniform;
  for (const bool modes : {true, false}) {
    Config config = defaultConfig();
    config.measurement_noise.corner_modes = modes;
    platform::SystemClock clock;
    std::string error;
    std::unique_ptr<Pipeline> p = startSimPipeline(config, 90, clock, error);
    ASSERT_NE(p, nullptr) << error;
    int with_modes = 0, measured = 0;
    for (;;) {
      const StepResult r = p->step(1000);
      if (r == StepResult::kEndOfStream) break;
      if (r != StepResult::kFrame) continue;
      const core::AttitudeSample& s = p->lastSample();
      (modes ? by_mode : uniform).push_back(s);
      if (!s.has_measurement) continue;
      ++measured;
      if (p->lastPose().modes.valid) ++with_modes;
    }
    p->stop();
    EXPECT_GT(with_modes, measured * 9 / 10) << "modes " << modes;
  }
  ASSERT_EQ(by_mode.size(), uniform.size());
  std::vector<double> ratio;
  double max_pose_change = 0.0;
  int changed_frames = 0;
  for (std::size_t i = 0; i < by_mode.size(); ++i) {
    ASSERT_EQ(by_mode[i].has_measurement, uniform[i].has_measurement) << "frame " << i;
    if (!by_mode[i].has_measurement) continue;
    // The same poses: the filter's prediction steers the tracking detector's search and the
    // rolling-shutter correction only, so they may differ in the last digits. Where the two
    // predictions place a tag's region a threshold tile apart, the library's corners for it
    // move by hundredths of a pixel, and that frame's pose by about a thousandth of a degree
    // (one frame of 90 here, 0.0013 deg).
    const double change = (by_mode[i].measured.asVector() - uniform[i].measured.asVector()).norm();
    max_pose_change = std::max(max_pose_change, change);
    if (change > core::deg2rad(1e-4)) ++changed_frames;
    ratio.push_back(by_mode[i].meas_covariance.trace() / uniform[i].meas_covariance.trace());
  }
  ASSERT_GT(ratio.size(), 60u);
  std::sort(ratio.begin(), ratio.end());
  const double median = ratio[ratio.size() / 2];
  std::printf(
      "[ corner modes ] default preset: R by mode / one variance, median %.2f (%.2f-%.2f); "
      "poses apart by at most %.2g deg\n",
      median, ratio.front(), ratio.back(), core::rad2deg(max_pose_change));
  EXPECT_LE(changed_frames * 50, static_cast<int>(ratio.size())) << "frames beyond 1e-4 deg";
  EXPECT_LT(max_pose_change, core::deg2rad(0.005));
  EXPECT_LT(median, 0.9);
  EXPECT_GT(median, 0.3);
}

// replay --smooth's second pass (run_smoother.hpp, step 2): the pivot the loop learnt over
// the run, held as given from the first frame. The frames before the first pass locked had
// only the image; in the second pass the same frames are solved about the pivot, and their
// error against the simulator's truth is smaller.
TEST(PipelinePivot, ASecondPassHoldsTheLearntPivotFromTheFirstFrame) {
  constexpr std::uint64_t kFrames = 150;
  const Config config = defaultConfig();
  platform::sim::SimCameraOptions truth_options;
  truth_options.max_frames = kFrames;
  const platform::sim::SimCamera truth_of(simScenario(config), truth_options);
  PivotConfig held;
  std::vector<core::AttitudeSample> first, second;
  for (int pass = 0; pass < 2; ++pass) {
    Config c = config;
    if (pass == 1) c.pivot = held;
    platform::SystemClock clock;
    std::string error;
    std::unique_ptr<Pipeline> p = startSimPipeline(c, kFrames, clock, error);
    ASSERT_NE(p, nullptr) << error;
    RunRecorder recorder;
    p->addObserver(&recorder);
    for (;;) {
      const StepResult r = p->step(1000);
      if (r == StepResult::kEndOfStream) break;
      if (r == StepResult::kFrame) (pass == 0 ? first : second).push_back(p->lastSample());
    }
    p->stop();
    // The recorder keeps, for the prior disagreement, the rotation from each prior-using
    // measurement's image-only pose: small (the held pivot is good), never exactly none.
    int with_prior = 0;
    for (const RecordedFrame& f : recorder.frames()) {
      const bool prior = (f.sample.flags & core::kFlagPivotPrior) != 0;
      EXPECT_EQ(f.prior_vs_image, prior);
      if (!prior) continue;
      ++with_prior;
      EXPECT_LT(f.prior_rotation_C.norm(), core::deg2rad(0.2));
      EXPECT_GT(f.prior_rotation_C.norm(), 0.0);
    }
    EXPECT_GT(with_prior, pass == 0 ? 0 : static_cast<int>(kFrames) * 9 / 10);
    if (pass == 0) {
      ASSERT_TRUE(wholeRunPivot(p->pivot(), held)) << "the default preset learns its pivot";
      EXPECT_EQ(*held.body_m, p->pivot().pivotInBody());
      EXPECT_EQ(held.covariance, p->pivot().covariance());
    } else {
      EXPECT_TRUE(p->pivot().known());
      EXPECT_EQ(p->pivot().pivotInBody(), *held.body_m) << "held, not refitted";
      EXPECT_FALSE(wholeRunPivot(p->pivot(), held)) << "a given pivot is not learnt again";
    }
  }
  ASSERT_EQ(first.size(), second.size());
  std::size_t locked = 0;
  while (locked < first.size() && (first[locked].flags & core::kFlagPivotPrior) == 0) ++locked;
  ASSERT_GT(locked, 20u);
  ASSERT_LT(locked, first.size());
  double sq[2] = {0.0, 0.0};
  int compared = 0, held_from_start = 0;
  for (std::size_t i = 0; i < locked; ++i) {
    if (!first[i].has_measurement || !second[i].has_measurement) continue;
    if ((second[i].flags & core::kFlagPivotPrior) != 0) ++held_from_start;
    const core::Euler321 tr = truth_of.truthForSequence(first[i].sequence).attitude;
    for (int pass = 0; pass < 2; ++pass) {
      const core::Euler321& m = (pass == 0 ? first : second)[i].measured;
      const double e[3] = {core::wrapAngle(m.roll - tr.roll), core::wrapAngle(m.pitch - tr.pitch),
                           core::wrapAngle(m.yaw - tr.yaw)};
      for (const double v : e) sq[pass] += v * v;
    }
    ++compared;
  }
  ASSERT_GT(compared, 20);
  const double rms[2] = {core::rad2deg(std::sqrt(sq[0] / (3 * compared))),
                         core::rad2deg(std::sqrt(sq[1] / (3 * compared)))};
  std::printf(
      "[ second pass ] the %zu frames before the loop locked its pivot: %d of %d measured "
      "about the held pivot, RMS %.4f deg image only, %.4f deg about it\n",
      locked, held_from_start, compared, rms[0], rms[1]);
  EXPECT_GT(held_from_start, compared * 9 / 10);
  EXPECT_LT(rms[1], 0.8 * rms[0]);
}

TEST(PipelinePivot, OnlyAPivotLearntAndNeverMovedIsHeldForTheWholeRun) {
  PivotConfig held;
  core::PivotEstimator learning;
  EXPECT_FALSE(wholeRunPivot(learning, held)) << "nothing learnt yet";
  core::PivotEstimator given;
  given.setKnown(core::Vec3::Zero(), core::Vec3(0.0, 0.0, 2.0), core::PoseCovariance::Identity());
  EXPECT_FALSE(wholeRunPivot(given, held)) << "given, so not the run's";
  // Moved: poses that disagree with the pivot, moved_frames in a row.
  core::BodyPoseResult disagreeing;
  disagreeing.ok = true;
  disagreeing.pivot_checked = true;
  disagreeing.pivot_consistent = false;
  for (int k = 0; k < core::PivotEstimatorConfig{}.moved_frames; ++k)
    (void)given.addFrame(disagreeing);
  ASSERT_EQ(given.state(), core::PivotState::kMoved);
  EXPECT_FALSE(wholeRunPivot(given, held)) << "moved during the run";
  EXPECT_FALSE(held.body_m.has_value());
}

}  // namespace
}  // namespace tagtruth::firmware
