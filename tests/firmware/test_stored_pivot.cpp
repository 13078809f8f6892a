// The pivot kept in the calibration store (calibration/stored_pivot.hpp): a run learns it
// and writes it into the record it started with; the next start holds it from its first
// frame and uses its own fit once that is tighter. Real store image files, the simulated
// testbed rendered and detected by the real AprilTag library through the whole pipeline.
#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "app/system.hpp"
#include "calibration/calibration_store_access.hpp"
#include "calibration/stored_pivot.hpp"
#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"
#include "temp_dir.hpp"

namespace tagtruth::firmware {
namespace {

using tagtruth::testing::TempDir;

constexpr std::int64_t kNow = 1'797'000'000;  // the wall clock the run ended at

// The simulated testbed with its calibration from a store at path, as `tagtruth calibrate`
// on it would leave it (the simulator's own camera placement), without a pivot.
Config storeConfig(const std::string& path) {
  Config config = defaultConfig();
  config.calibration.store = path;
  config.calibration.line = 1;  // named in the file: the store, not the simulator's own
  core::CalibrationRecord record;
  record.has_extrinsics = true;
  record.R_IC = *simulatorCameraPlacement(config);
  record.time_unix_s = kNow - 3600;
  std::string message;
  EXPECT_TRUE(writeCalibrationRecord(path, record, message)) << message;
  return config;
}

// What makePipelineParts made of the configuration, and the pipeline it built.
struct LoopRun {
  PivotConfig pivot;  // PipelineParts::pivot
  PivotOrigin origin = PivotOrigin::kLearnt;
  bool learn_beside = false;  // PipelineParts::learn_beside_given_pivot
  std::string banner;
  ResolvedCalibration calibration;
  std::unique_ptr<Pipeline> pipeline;
  int first_prior_frame = -1;  // the first frame whose pose used the pivot prior
};

// Builds the pipeline as `tagtruth run` does (makePipelineParts) and steps it over frames
// rendered frames.
void runFrames(const Config& config, std::uint64_t frames, const platform::SystemClock& clock,
               LoopRun& run) {
  RunSetup setup;
  setup.realtime = false;
  setup.max_frames = frames;
  std::string error;
  PipelineParts parts;
  ASSERT_TRUE(makePipelineParts(config, setup, parts, run.banner, error)) << error;
  run.calibration = parts.description.calibration;
  run.pivot = parts.pivot;
  run.origin = parts.description.pivot_origin;
  run.learn_beside = parts.learn_beside_given_pivot;
  platform::sim::SimCameraOptions options;
  options.max_frames = frames;
  parts.camera = std::make_unique<platform::sim::SimCamera>(simScenario(config), options);
  run.pipeline = Pipeline::create(std::move(parts), clock, error);
  ASSERT_NE(run.pipeline, nullptr) << error;
  run.pipeline->setLog(nullptr);
  ASSERT_TRUE(run.pipeline->start(error)) << error;
  for (int frame = 0;; ++frame) {
    const StepResult r = run.pipeline->step(1000);
    if (r == StepResult::kEndOfStream) break;
    ASSERT_NE(r, StepResult::kError);
    if (r != StepResult::kFrame) continue;
    if (run.first_prior_frame < 0 &&
        (run.pipeline->lastSample().flags & core::kFlagPivotPrior) != 0)
      run.first_prior_frame = frame;
  }
  run.pipeline->stop();
}

TEST(StoredPivot, ARunKeepsItsPivotAndTheNextStartHoldsItFromTheFirstFrame) {
  TempDir dir;
  const Config config = storeConfig(dir / "store.img");
  platform::SystemClock clock;

  LoopRun first;
  runFrames(config, 120, clock, first);  // the pivot is learnt after about 60 frames
  EXPECT_EQ(first.origin, PivotOrigin::kLearnt);
  EXPECT_FALSE(first.pivot.body_m);
  const core::PivotEstimator& learnt = first.pipeline->pivot();
  ASSERT_EQ(learnt.state(), core::PivotState::kLocked);
  EXPECT_GT(first.first_prior_frame, 30);  // nothing to hold before it is learnt
  std::string message;
  ASSERT_EQ(keepLearntPivot(config, first.calibration, learnt, kNow, message), PivotKeep::kStored)
      << message;
  EXPECT_NE(message.find("kept in the calibration store"), std::string::npos) << message;

  core::CalibrationRecord record;
  std::uint64_t sequence = 0;
  ASSERT_EQ(readCalibrationRecord(config.calibration.store, record, message, &sequence),
            StoreReadResult::kOk)
      << message;
  EXPECT_EQ(sequence, 2u);  // a new record beside the calibration's
  ASSERT_TRUE(record.has_pivot);
  EXPECT_EQ(record.R_IC, *simulatorCameraPlacement(config));  // the calibration is kept
  EXPECT_EQ(record.time_unix_s, kNow - 3600);
  EXPECT_EQ(record.pivot.p_B, learnt.pivotInBody());
  EXPECT_EQ(record.pivot.p_C, learnt.pivotInCamera());
  EXPECT_TRUE(record.pivot.cov.isApprox(learnt.covariance()));
  EXPECT_EQ(record.pivot.learnt_unix_s, kNow);
  EXPECT_EQ(record.pivot.frames, learnt.framesInFit());

  LoopRun second;
  runFrames(config, 40, clock, second);
  EXPECT_EQ(second.origin, PivotOrigin::kStore);
  EXPECT_TRUE(second.learn_beside);
  ASSERT_TRUE(second.pivot.body_m);
  EXPECT_EQ(*second.pivot.body_m, record.pivot.p_B);
  EXPECT_EQ(*second.pivot.camera_m, record.pivot.p_C);
  EXPECT_NE(second.banner.find("pivot: from the calibration store"), std::string::npos)
      << second.banner;
  EXPECT_TRUE(second.pipeline->pivot().known());
  EXPECT_EQ(second.first_prior_frame, 0);  // held from the first frame
  // 40 frames learn nothing tighter: the store is left as it was.
  ASSERT_EQ(
      keepLearntPivot(config, second.calibration, second.pipeline->pivot(), kNow + 60, message),
      PivotKeep::kNothingNew);
  ASSERT_EQ(readCalibrationRecord(config.calibration.store, record, message, &sequence),
            StoreReadResult::kOk);
  EXPECT_EQ(sequence, 2u);
  EXPECT_EQ(record.pivot.learnt_unix_s, kNow);
}

TEST(StoredPivot, UseStoreOffTheSimulatorsOwnCalibrationAndReplayIgnoreIt) {
  TempDir dir;
  Config config = storeConfig(dir / "store.img");
  platform::SystemClock clock;
  LoopRun first;
  runFrames(config, 120, clock, first);
  std::string message;
  ASSERT_EQ(keepLearntPivot(config, first.calibration, first.pipeline->pivot(), kNow, message),
            PivotKeep::kStored);
  ASSERT_TRUE(first.calibration.stored);

  ResolvedCalibration with_pivot = first.calibration;
  with_pivot.stored->pivot = core::RecordPivot{};
  with_pivot.stored->pivot->cov = 1e-6 * core::PoseCovariance::Identity();
  EXPECT_TRUE(storedPivotApplies(config, with_pivot, false));
  EXPECT_FALSE(storedPivotApplies(config, with_pivot, true));  // replaying a recording

  Config off = config;
  off.pivot.use_store = false;
  EXPECT_FALSE(storedPivotApplies(off, with_pivot, false));
  EXPECT_EQ(keepLearntPivot(off, first.calibration, first.pipeline->pivot(), kNow, message),
            PivotKeep::kNotApplicable);
  LoopRun without;
  runFrames(off, 5, clock, without);
  EXPECT_EQ(without.origin, PivotOrigin::kLearnt);
  EXPECT_FALSE(without.pivot.body_m);

  Config given = config;  // [pivot] body_m, camera_m win over the store
  given.pivot.body_m = core::Vec3::Zero();
  given.pivot.camera_m = core::Vec3(0.0, 0.2, 2.1);
  EXPECT_FALSE(storedPivotApplies(given, with_pivot, false));

  Config simulator = defaultConfig();  // no store named: the simulator's own placement
  LoopRun own;
  runFrames(simulator, 5, clock, own);
  EXPECT_EQ(own.calibration.source, ResolvedCalibration::Source::kSimulator);
  EXPECT_EQ(keepLearntPivot(simulator, own.calibration, first.pipeline->pivot(), kNow, message),
            PivotKeep::kNotApplicable);
}

TEST(StoredPivot, ANewCalibrationDuringTheRunIsNotOverwritten) {
  TempDir dir;
  const Config config = storeConfig(dir / "store.img");
  platform::SystemClock clock;
  LoopRun run;
  runFrames(config, 120, clock, run);
  // `tagtruth calibrate` saved a new record while the run was going.
  core::CalibrationRecord recalibrated;
  recalibrated.has_extrinsics = true;
  recalibrated.R_IC = core::rotationFromEuler321({0.1, 0.2, 0.3});
  std::string message;
  ASSERT_TRUE(writeCalibrationRecord(config.calibration.store, recalibrated, message));
  EXPECT_EQ(keepLearntPivot(config, run.calibration, run.pipeline->pivot(), kNow, message),
            PivotKeep::kNothingNew);
  EXPECT_NE(message.find("no longer the one this run started with"), std::string::npos) << message;
  core::CalibrationRecord record;
  ASSERT_EQ(readCalibrationRecord(config.calibration.store, record, message), StoreReadResult::kOk);
  EXPECT_FALSE(record.has_pivot);
  EXPECT_TRUE(record.R_IC.isApprox(recalibrated.R_IC));
}

TEST(StoredPivot, ALooseGivenPivotGivesWayToTheRunsOwnFitOnlyWhenLearntBeside) {
  // A pivot known to 2 cm only: the run's own fit is tighter after its first seconds.
  Config config = defaultConfig();
  config.pivot.body_m = core::Vec3::Zero();
  const platform::sim::TestbedScenario scenario = simScenario(config);
  config.pivot.camera_m = core::Vec3(scenario.R_IC.transpose() * (-scenario.p_I_camera));
  config.pivot.sigma_m = 0.02;
  platform::SystemClock clock;
  for (const bool beside : {false, true}) {
    RunSetup setup;
    setup.realtime = false;
    setup.max_frames = 120;
    PipelineParts parts;
    std::string banner, error;
    ASSERT_TRUE(makePipelineParts(config, setup, parts, banner, error)) << error;
    EXPECT_FALSE(parts.learn_beside_given_pivot);  // only the store's pivot is learnt beside
    parts.learn_beside_given_pivot = beside;
    platform::sim::SimCameraOptions options;
    options.max_frames = 120;
    parts.camera = std::make_unique<platform::sim::SimCamera>(scenario, options);
    std::unique_ptr<Pipeline> p = Pipeline::create(std::move(parts), clock, error);
    ASSERT_NE(p, nullptr) << error;
    p->setLog(nullptr);
    ASSERT_TRUE(p->start(error)) << error;
    while (p->step(1000) != StepResult::kEndOfStream) {
    }
    EXPECT_EQ(p->pivot().state(), core::PivotState::kLocked) << beside;
    EXPECT_EQ(p->pivot().known(), !beside);
    if (beside) {
      EXPECT_LT(p->pivot().sigmaCamera().maxCoeff(), 0.02);
    }
  }
}

}  // namespace
}  // namespace tagtruth::firmware
