// The extrinsic calibration procedure (calibration/procedure.hpp) on the simulator, without
// the command line: frames through hal::Camera, the plate seated by a PlacementDriver, the
// recovered R_IC against the simulator's own camera attitude.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "calibration/calibration_store_access.hpp"
#include "calibration/procedure.hpp"
#include "config/config.hpp"
#include "tagtruth/core/calibration/calibration_plate.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"
#include "temp_dir.hpp"

using namespace tagtruth;
using firmware::CalibrationOutcome;
namespace fs = std::filesystem;

namespace {

using tagtruth::testing::TempDir;

// The recovered R_IC must match the simulator's within this. Why 0.05 deg: the plate's four
// 0.2 m tags at about 2 m give each frame's pose to a few hundredths of a degree (the
// capture's "steady to" spread), the chordal mean over 10 frames divides that by about 3,
// and the solve over six placements again by about 2.4; what remains is the renderer's
// and detector's small systematic corner bias. Measured here: about 0.01 deg. The
// e2e test (tests/e2e/test_calibrate_e2e.cpp) holds the whole command to 0.1 deg, which is
// what the filter's attitude budget needs; 0.05 keeps margin over the measured value while
// failing for any real mistake (a wrong frame convention, a transposed R_CP, a wrong slot
// yaw are all degrees off).
constexpr double kRecoveryToleranceDeg = 0.05;
constexpr int kFramesPerPlacement = 10;

class FixedClock final : public hal::Clock {
 public:
  explicit FixedClock(std::int64_t wall_s) : wall_ns_(wall_s * 1000000000) {}
  std::int64_t monotonicNs() const override { return 0; }
  std::int64_t wallNs() const override { return wall_ns_; }

 private:
  std::int64_t wall_ns_;
};

// Counts the frames asked for, to tell that a check came before any placement.
class CountingCamera final : public hal::Camera {
 public:
  explicit CountingCamera(hal::Camera& inner) : inner_(inner) {}
  hal::Status start() override { return inner_.start(); }
  void stop() override { inner_.stop(); }
  hal::Status acquire(hal::Frame& f, int timeout_ms) override {
    ++acquires;
    return inner_.acquire(f, timeout_ms);
  }
  void release(const hal::Frame& f) override { inner_.release(f); }
  hal::CameraStats stats() const override { return inner_.stats(); }
  const char* lastError() const override { return inner_.lastError(); }
  int acquires = 0;

 private:
  hal::Camera& inner_;
};

class CalibrationProcedure : public ::testing::Test {
 protected:
  void SetUp() override {
    scenario_ = platform::sim::defaultScenario();
    sim_ = std::make_unique<platform::sim::SimCamera>(scenario_, platform::sim::SimCameraOptions{});
    ASSERT_EQ(sim_->start(), hal::Status::kOk);
    camera_ = std::make_unique<CountingCamera>(*sim_);
    std::string error;
    detector_ = firmware::TagDetector::create(firmware::defaultConfig().detector, error);
    ASSERT_NE(detector_, nullptr) << error;
    detector_->reserveFrame(scenario_.intrinsics.width, scenario_.intrinsics.height);
    request_.placements = firmware::towerPlacements();
    request_.capture.frames = kFramesPerPlacement;
    request_.store = (dir_.path / "cal.img").string();
    request_.provenance = {"sim (preset default)", "simulator preset default", "test", 0};
  }

  // Seats the simulated plate in each nominal slot, and records which placements it saw.
  firmware::PlacementDriver seatingDriver() {
    return [this](std::size_t i, const firmware::PlacementSpec& nominal) {
      seated_.push_back(i);
      sim_->showCalibrationPlate(firmware::towerSlotOf(nominal), plate_);
    };
  }

  firmware::CalibrationRun run(const firmware::PlacementDriver& driver) {
    return firmware::runCalibration(request_, plate_, scenario_.intrinsics, *detector_, *camera_,
                                    driver, clock_);
  }

  TempDir dir_;
  platform::sim::TestbedScenario scenario_;
  std::unique_ptr<platform::sim::SimCamera> sim_;
  std::unique_ptr<CountingCamera> camera_;
  std::unique_ptr<firmware::TagDetector> detector_;
  core::TagLayout plate_ = core::defaultCalibrationPlate();
  FixedClock clock_{1797119078};
  firmware::CalibrationRequest request_;
  std::vector<std::size_t> seated_;
};

TEST_F(CalibrationProcedure, RecoversTheSimulatorsCameraAttitudeFromSixPlacementsAndStoresIt) {
  const firmware::CalibrationRun r = run(seatingDriver());
  ASSERT_EQ(r.outcome, CalibrationOutcome::kSaved)
      << firmware::calibrationOutcomeName(r.outcome) << ": " << r.message;
  EXPECT_EQ(seated_, (std::vector<std::size_t>{0, 1, 2, 3, 4, 5}));
  const double err_deg = core::rad2deg(core::rotationAngleBetween(r.record.R_IC, scenario_.R_IC));
  std::printf("R_IC recovered to %.4f deg, RMS residual %.4f deg\n", err_deg, r.record.rms_deg);
  EXPECT_LE(err_deg, kRecoveryToleranceDeg);
  EXPECT_TRUE(r.solve.disagreeing.empty());
  for (const firmware::PlateCapture& c : r.captures) {
    EXPECT_TRUE(c.ok) << c.problem;
    EXPECT_EQ(c.frames, kFramesPerPlacement);
    EXPECT_EQ(c.posed, kFramesPerPlacement);
    EXPECT_NEAR(c.mean_tags, 4.0, 1e-9);  // the plate's four tags in every frame
  }

  // What is in the store is the run's record, with the clock's time and the provenance.
  core::CalibrationRecord stored;
  std::string msg;
  ASSERT_EQ(firmware::readCalibrationRecord(request_.store, stored, msg),
            firmware::StoreReadResult::kOk)
      << msg;
  EXPECT_TRUE(stored.has_extrinsics);
  EXPECT_LE(core::rad2deg(core::rotationAngleBetween(stored.R_IC, r.record.R_IC)), 1e-9);
  EXPECT_EQ(stored.time_unix_s, 1797119078);
  EXPECT_EQ(std::string(stored.camera.c_str()), "sim (preset default)");
  EXPECT_TRUE(stored.has_intrinsics);
  EXPECT_EQ(stored.intrinsics.fx, scenario_.intrinsics.fx);
  ASSERT_EQ(stored.placement_count, 6u);
  for (std::size_t i = 0; i < 6; ++i) {
    EXPECT_EQ(stored.placements[i].plate_attitude_deg.yaw, 60.0 * static_cast<double>(i));
    EXPECT_EQ(stored.placements[i].frames, kFramesPerPlacement);
    EXPECT_EQ(stored.placements[i].tags, 4);
    EXPECT_LT(stored.placements[i].residual_deg, 0.1);
  }
}

TEST_F(CalibrationProcedure, TooFewPlacementsIsRefusedBeforeAnyFrame) {
  request_.placements.resize(2);
  const firmware::CalibrationRun r = run(seatingDriver());
  EXPECT_EQ(r.outcome, CalibrationOutcome::kTooFewPlacements);
  EXPECT_NE(r.message.find("2 placements given"), std::string::npos) << r.message;
  EXPECT_TRUE(seated_.empty());
  EXPECT_EQ(camera_->acquires, 0);
  EXPECT_FALSE(fs::exists(request_.store));
}

TEST_F(CalibrationProcedure, AnUnwritableStoreIsFoundBeforeThePlacementsStart) {
  // (A missing folder, not a read-only one: the tests may run as root, who can write it.)
  request_.store = (dir_.path / "no-such-folder" / "cal.img").string();
  const firmware::CalibrationRun r = run(seatingDriver());
  EXPECT_EQ(r.outcome, CalibrationOutcome::kStoreNotWritable);
  EXPECT_NE(r.message.find("cannot write the calibration store"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("no-such-folder"), std::string::npos) << r.message;
  EXPECT_TRUE(seated_.empty());
  EXPECT_EQ(camera_->acquires, 0);
}

TEST_F(CalibrationProcedure, APlacementWithoutThePlateInViewStoresNothing) {
  // Placement 4: nobody seats the plate; the camera sees the testbed (other tag ids).
  const firmware::PlacementDriver seat = seatingDriver();
  const firmware::CalibrationRun r = run([&](std::size_t i, const firmware::PlacementSpec& p) {
    if (i == 3)
      sim_->showTestbed();
    else
      seat(i, p);
  });
  EXPECT_EQ(r.outcome, CalibrationOutcome::kPlacementFailed);
  ASSERT_EQ(r.captures.size(), 6u);
  EXPECT_FALSE(r.captures[3].ok);
  EXPECT_NE(r.captures[3].problem.find("plate not seen"), std::string::npos)
      << r.captures[3].problem;
  EXPECT_EQ(r.solve.missing, (std::vector<std::size_t>{3}));
  EXPECT_NE(r.message.find("placement 4"), std::string::npos) << r.message;
  EXPECT_FALSE(fs::exists(request_.store));
}

TEST_F(CalibrationProcedure, AWrongClaimedAngleIsNamedAsDisagreeing) {
  // The plate sits in slot 2 (120 deg) but is claimed at 125 deg.
  request_.placements[2].yaw_deg = 125.0;
  const firmware::CalibrationRun r = run(seatingDriver());
  EXPECT_EQ(r.outcome, CalibrationOutcome::kDisagreement);
  EXPECT_EQ(r.solve.disagreeing, (std::vector<std::size_t>{2}));
  EXPECT_FALSE(fs::exists(request_.store));
}

TEST_F(CalibrationProcedure, ACameraThatEndsMidPlacementSaysSo) {
  platform::sim::SimCameraOptions o;
  o.max_frames = 4;
  platform::sim::SimCamera short_sim(scenario_, o);
  ASSERT_EQ(short_sim.start(), hal::Status::kOk);
  short_sim.showCalibrationPlate(0, plate_);
  firmware::PlateCapturer capturer(plate_, scenario_.intrinsics, *detector_);
  const firmware::PlateCapture c = capturer.capture(short_sim, {10, 0, false});
  EXPECT_FALSE(c.ok);
  EXPECT_NE(c.problem.find("the camera source ended after 4"), std::string::npos) << c.problem;
  // A replay subfolder ends its placement at the end of its frames instead.
  platform::sim::SimCamera run_sim(scenario_, o);
  ASSERT_EQ(run_sim.start(), hal::Status::kOk);
  run_sim.showCalibrationPlate(0, plate_);
  const firmware::PlateCapture d = capturer.capture(run_sim, {1000, 0, true});
  EXPECT_TRUE(d.ok) << d.problem;
  EXPECT_EQ(d.frames, 4);
}

TEST(CalibrationStoreCheck, AcceptsANewFileInAWritableFolderAndLeavesMtdToItsOpen) {
  TempDir dir;
  std::string error;
  EXPECT_TRUE(firmware::checkStoreWritable((dir.path / "new.img").string(), error)) << error;
  EXPECT_FALSE(fs::exists(dir.path / "new.img"));  // checking creates nothing
  EXPECT_TRUE(firmware::checkStoreWritable("mtd:/dev/mtd-none", error));
  EXPECT_FALSE(firmware::checkStoreWritable((dir.path / "a" / "b.img").string(), error));
}

}  // namespace
