// Where the intrinsics and R_IC come from (calibration/calibration_resolve.hpp): one
// order for every command. Each candidate carries a different fx so the test can tell
// which one won.
#include <gtest/gtest.h>

#include <optional>
#include <string>

#include "calibration/calibration_resolve.hpp"
#include "config/config.hpp"

namespace tagtruth::firmware {
namespace {

Config parse(const std::string& text) {
  Config c;
  std::string error;
  EXPECT_TRUE(parseConfig(text, "t.toml", c, error)) << error;
  return c;
}

core::CameraIntrinsics withFx(double fx) {
  core::CameraIntrinsics K;
  K.fx = K.fy = fx;
  return K;
}

const char* kOneTag = "[[tags]]\nid = 0\nsize_m = 0.1\nposition_m = [0,0,0]\nrpy_deg = [0,0,0]\n";

const std::string kComplete =
    "[camera]\nsource = \"v4l2:/dev/video0\"\nfx = 600\nfy = 601\ncx = 300\ncy = 200\n" +
    std::string(kOneTag);
const std::string kPartial =
    "[camera]\nsource = \"v4l2:/dev/video0\"\nfx = 600\nwidth = 800\n" + std::string(kOneTag);

IntrinsicsCandidates all() {
  IntrinsicsCandidates c;
  c.file = withFx(1000.0);
  c.simulator = withFx(930.0);
  c.stored = withFx(800.0);
  return c;
}

TEST(IntrinsicsPrecedence, FileFirst) {
  const ChosenIntrinsics k = chooseIntrinsics(parse(kComplete), all());
  EXPECT_EQ(k.source, IntrinsicsSource::kFile);
  EXPECT_EQ(k.K.fx, 1000.0);
}

TEST(IntrinsicsPrecedence, ThenAllFourCameraValues) {
  IntrinsicsCandidates c = all();
  c.file.reset();
  c.simulator.reset();  // a V4L2 camera has no simulator
  const ChosenIntrinsics k = chooseIntrinsics(parse(kComplete), c);
  EXPECT_EQ(k.source, IntrinsicsSource::kConfig);
  EXPECT_EQ(k.K.fx, 600.0);
  EXPECT_EQ(k.K.fy, 601.0);
  EXPECT_EQ(k.K.cx, 300.0);
  EXPECT_EQ(k.K.cy, 200.0);
}

TEST(IntrinsicsPrecedence, CameraValuesOnTheSimulatorAreTheSimulatorsCameraWithThem) {
  // The simulator candidate is already the preset with [camera] applied
  // (simulatorIntrinsics()); complete [camera] values name it "config".
  IntrinsicsCandidates c = all();
  c.file.reset();
  core::CameraIntrinsics sim = withFx(600.0);
  sim.distortion[0] = 0.06;
  c.simulator = sim;
  const Config config =
      parse("[camera]\nsource = \"sim\"\nfx = 600\nfy = 600\ncx = 640\ncy = 360\n");
  const ChosenIntrinsics k = chooseIntrinsics(config, c);
  EXPECT_EQ(k.source, IntrinsicsSource::kConfig);
  EXPECT_EQ(k.K.distortion[0], 0.06) << "the simulator's distortion stays";
}

TEST(IntrinsicsPrecedence, ThenTheSimulatorBeforeTheStore) {
  IntrinsicsCandidates c = all();
  c.file.reset();
  const ChosenIntrinsics k = chooseIntrinsics(parse("[camera]\nsource = \"sim\"\n"), c);
  EXPECT_EQ(k.source, IntrinsicsSource::kSimulator);
  EXPECT_EQ(k.K.fx, 930.0);
}

TEST(IntrinsicsPrecedence, ThenTheStoreOverPartialCameraValues) {
  IntrinsicsCandidates c = all();
  c.file.reset();
  c.simulator.reset();
  const ChosenIntrinsics k = chooseIntrinsics(parse(kPartial), c);
  EXPECT_EQ(k.source, IntrinsicsSource::kStore);
  EXPECT_EQ(k.K.fx, 800.0) << "the record is taken whole, not mixed with [camera] fx";
}

TEST(IntrinsicsPrecedence, LastTheDefaultsWithWhatCameraGives) {
  const ChosenIntrinsics k = chooseIntrinsics(parse(kPartial), IntrinsicsCandidates{});
  EXPECT_EQ(k.source, IntrinsicsSource::kDefaults);
  EXPECT_EQ(k.K.fx, 600.0);
  EXPECT_EQ(k.K.fy, core::CameraIntrinsics{}.fy);
  EXPECT_EQ(k.K.width, 800);
  EXPECT_EQ(k.K.cx, 0.5 * (800 - 1)) << "principal point at the centre of the given size";
}

TEST(CalibrationResolve, SimulatorPlacementUnlessAStoreIsNamed) {
  core::Mat3 sim;
  sim << 0, 1, 0, -1, 0, 0, 0, 0, 1;
  ResolvedCalibration out;
  std::string error;
  ASSERT_TRUE(resolveCalibration(parse("[camera]\nsource = \"sim\"\n"), sim, false, out, error))
      << error;
  EXPECT_EQ(out.source, ResolvedCalibration::Source::kSimulator);
  EXPECT_TRUE(out.R_IC.isApprox(sim));

  // A named store that does not exist: the simulator's placement is not used, and
  // without --camera-frame that is an error.
  const Config named = parse(
      "[camera]\nsource = \"sim\"\n[calibration]\nstore = \"/tmp/tagtruth-no-such-store.img\"\n");
  EXPECT_FALSE(resolveCalibration(named, sim, false, out, error));
  EXPECT_NE(error.find("no calibration"), std::string::npos) << error;
}

TEST(CalibrationResolve, ConfigRotationBeatsTheSimulator) {
  core::Mat3 sim;
  sim << 0, 1, 0, -1, 0, 0, 0, 0, 1;
  const Config config = parse(
      "[camera]\nsource = \"sim\"\n[calibration]\n"
      "R_inertial_camera = [[1,0,0],[0,1,0],[0,0,1]]\n");
  ResolvedCalibration out;
  std::string error;
  ASSERT_TRUE(resolveCalibration(config, sim, false, out, error)) << error;
  EXPECT_EQ(out.source, ResolvedCalibration::Source::kConfig);
  EXPECT_TRUE(out.R_IC.isApprox(core::Mat3::Identity()));
}

}  // namespace
}  // namespace tagtruth::firmware
