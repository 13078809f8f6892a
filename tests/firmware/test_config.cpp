// The configuration file: every key read, every error naming file, line, section and key.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "app/system.hpp"
#include "config/config.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/platform/sim/scenario.hpp"

namespace tagtruth::firmware {
namespace {

Config parseOk(const std::string& text) {
  Config c;
  std::string error;
  EXPECT_TRUE(parseConfig(text, "t.toml", c, error)) << error;
  return c;
}

std::string parseError(const std::string& text) {
  Config c;
  std::string error;
  EXPECT_FALSE(parseConfig(text, "t.toml", c, error)) << "accepted:\n" << text;
  return error;
}

TEST(Config, EveryKeyIsRead) {
  const Config c = parseOk(R"(
[camera]
source = "replay:/data/run1"
width = 640
height = 480
fps = 60
fx = 600.5
fy = 601.5
cx = 319.0
cy = 241.0
distortion = [0.1, -0.2, 0.001, 0.002, 0.05]

[detector]
family = "tag25h9"
decimate = 1.5
threads = 3
sigma = 0.8
refine_edges = false
sharpening = 0.5
max_hamming = 1
edge_search_px = 6
max_view_deg = 60
min_width_px = 5
upsample_below_px = 48

[[tags]]
id = 7
size_m = 0.12
position_m = [0.1, -0.2, -0.3]
rpy_deg = [180, 0, 90]

[[tags]]
id = 8
size_m = 0.1
position_m = [0, 0, 0]
R_body_tag = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]

[filter]
inertia_kgm2 = [1, 2, 3]
rate_psd = [4, 5, 6]
angle_psd = 0.5
meas_sigma_deg = [0.5, 0.6, 0.7]
gate_sigma = 3
tower_limit_deg = 20
reinit_gap_s = 1.5
max_consecutive_rejections = 7
max_substep_s = 0.02
init_sigma_angle_deg = 1
init_sigma_rate_dps = [3, 3, 4]

[[outputs]]
kind = "udp"
format = "mavlink"
destination = "239.1.2.3:14550"
rate_divider = 2
ttl = 4
interface = "eth0"
system_id = 9
component_id = 42

[[outputs]]
kind = "serial"
destination = "/dev/ttyUSB0"
baud = 921600

[calibration]
store = "cal.img"
R_inertial_camera = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]
camera_frame = true

[[calibration.plate]]
id = 200
size_m = 0.15
position_m = [0.1, 0.1, 0]
R_plate_tag = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]
)");
  EXPECT_EQ(c.camera.kind, SourceKind::kReplay);
  EXPECT_EQ(c.camera.location, "/data/run1");
  EXPECT_EQ(*c.camera.width, 640);
  EXPECT_EQ(*c.camera.height, 480);
  EXPECT_DOUBLE_EQ(*c.camera.fps, 60.0);
  const core::CameraIntrinsics K = cameraIntrinsics(c);
  EXPECT_DOUBLE_EQ(K.fx, 600.5);
  EXPECT_DOUBLE_EQ(K.fy, 601.5);
  EXPECT_DOUBLE_EQ(K.cx, 319.0);
  EXPECT_DOUBLE_EQ(K.cy, 241.0);
  EXPECT_DOUBLE_EQ(K.distortion[4], 0.05);
  EXPECT_TRUE(intrinsicsKnown(c));
  EXPECT_EQ(c.detector.family, "tag25h9");
  EXPECT_DOUBLE_EQ(c.detector.decimate, 1.5);
  EXPECT_EQ(c.detector.threads, 3);
  EXPECT_DOUBLE_EQ(c.detector.sigma, 0.8);
  EXPECT_FALSE(c.detector.refine_edges);
  EXPECT_DOUBLE_EQ(c.detector.sharpening, 0.5);
  EXPECT_EQ(c.detector.max_hamming, 1);
  EXPECT_EQ(c.detector.edge_search_px, 6.0);
  EXPECT_EQ(c.detector.max_view_deg, 60.0);
  EXPECT_EQ(c.detector.min_width_px, 5.0);
  EXPECT_EQ(c.detector.upsample_below_px, 48.0);
  ASSERT_EQ(c.tags.size(), 2u);
  const core::TagPlacement* t7 = c.tags.find(7);
  ASSERT_NE(t7, nullptr);
  EXPECT_DOUBLE_EQ(t7->size_m, 0.12);
  EXPECT_DOUBLE_EQ(t7->p_B.z(), -0.3);
  EXPECT_LT(core::rotationAngleBetween(t7->R_BT,
                                       core::rotationFromEuler321({core::kPi, 0.0, core::kPi / 2})),
            1e-9);
  EXPECT_DOUBLE_EQ(c.tags.find(8)->R_BT(2, 2), -1.0);
  EXPECT_DOUBLE_EQ(c.filter.inertia_kgm2.z(), 3.0);
  EXPECT_NEAR(c.filter.rate_psd.y(), 5.0 * core::kRadPerDeg * core::kRadPerDeg, 1e-15);
  EXPECT_NEAR(c.filter.angle_psd.x(), 0.5 * core::kRadPerDeg * core::kRadPerDeg, 1e-15);
  EXPECT_NEAR(c.filter.meas_sigma_rad.z(), core::deg2rad(0.7), 1e-15);
  EXPECT_DOUBLE_EQ(c.filter.gate_sigma, 3.0);
  EXPECT_NEAR(c.filter.tower_limit_rad, core::deg2rad(20), 1e-15);
  EXPECT_DOUBLE_EQ(c.filter.reinit_gap_s, 1.5);
  EXPECT_EQ(c.filter.max_consecutive_innovation_rejections, 7u);
  EXPECT_DOUBLE_EQ(c.filter.max_substep_s, 0.02);
  EXPECT_NEAR(c.filter.init_sigma_angle_rad.y(), core::deg2rad(1), 1e-15);
  EXPECT_NEAR(c.filter.init_sigma_rate_radps.z(), core::deg2rad(4), 1e-15);
  ASSERT_EQ(c.outputs.size(), 2u);
  EXPECT_EQ(c.outputs[0].format, "mavlink");
  EXPECT_EQ(c.outputs[0].destination, "239.1.2.3:14550");
  EXPECT_EQ(c.outputs[0].rate_divider, 2);
  EXPECT_EQ(c.outputs[0].ttl, 4);
  EXPECT_EQ(c.outputs[0].interface, "eth0");
  EXPECT_EQ(c.outputs[0].system_id, 9);
  EXPECT_EQ(c.outputs[0].component_id, 42);
  EXPECT_EQ(c.outputs[0].line, 51);
  EXPECT_EQ(c.outputs[0].messages, kDefaultMavlinkMessages);
  EXPECT_EQ(c.outputs[1].packet_version, 1);
  EXPECT_EQ(c.outputs[1].kind, "serial");
  EXPECT_EQ(c.outputs[1].format, "native");
  EXPECT_EQ(c.outputs[1].baud, 921600);
  EXPECT_EQ(c.calibration.store, "cal.img");
  ASSERT_TRUE(c.calibration.R_inertial_camera.has_value());
  EXPECT_DOUBLE_EQ((*c.calibration.R_inertial_camera)(1, 0), 1.0);
  EXPECT_TRUE(c.calibration.camera_frame);
  ASSERT_TRUE(c.calibration.plate_given);
  EXPECT_NE(c.calibration.plate.find(200), nullptr);
}

TEST(Config, SimOnlyUsesTheSimulatorsOwnCameraAndLayout) {
  const Config c = parseOk("[camera]\nsource = \"sim\"\n");
  const platform::sim::TestbedScenario s = platform::sim::defaultScenario();
  EXPECT_DOUBLE_EQ(cameraIntrinsics(c).fx, s.intrinsics.fx);
  EXPECT_EQ(tagLayout(c).size(), s.layout.size());
  EXPECT_EQ(c.calibration.plate.size(), 4u);  // core::defaultCalibrationPlate()
  std::string error;
  EXPECT_TRUE(checkTagLayout(c, error));
}

TEST(Config, ExplicitValuesOverrideTheSimPreset) {
  const Config c = parseOk("[camera]\nsource = \"sim\"\npreset = \"hard\"\nfx = 700\nfps = 15\n");
  const platform::sim::TestbedScenario s = simScenario(c);
  EXPECT_EQ(s.intrinsics.width, platform::sim::hardScenario().intrinsics.width);
  EXPECT_DOUBLE_EQ(s.intrinsics.fx, 700.0);
  EXPECT_DOUBLE_EQ(s.fps, 15.0);
}

TEST(Config, NonSimSourceNeedsTags) {
  const Config c = parseOk("[camera]\nsource = \"v4l2:/dev/video2\"\n");
  EXPECT_EQ(c.camera.location, "/dev/video2");
  std::string error;
  EXPECT_FALSE(checkTagLayout(c, error));
  EXPECT_NE(error.find("[[tags]]"), std::string::npos) << error;
}

struct BadCase {
  const char* text;
  const char* expected;  // substring of the message, which must start with t.toml:LINE:
  int line;
};

TEST(Config, EveryErrorNamesFileLineSectionAndKey) {
  const BadCase cases[] = {
      {"[detector]\ndecimate = \"two\"\n",
       "t.toml:2: [detector] decimate: expected a number in 1..16 or \"auto\", got \"two\"", 2},
      {"[detector]\ndecimate = 0.5\n",
       "[detector] decimate: expected a number in 1..16 or \"auto\", got 0.5", 2},
      {"[detector]\nthreads = 1.5\n", "[detector] threads: expected an integer", 2},
      {"[detector]\nfamily = \"tag99h1\"\n", "[detector] family: expected one of tag36h11", 2},
      {"[detector]\nrefine_edges = 1\n", "[detector] refine_edges: expected true or false, got 1",
       2},
      {"[detector]\nmax_hamming = 3\n",
       "[detector] max_hamming: expected an integer in 0..2, got 3", 2},
      {"[detector]\nsharpening = -1\n", "[detector] sharpening", 2},
      {"[detector]\nsigma = \"x\"\n", "[detector] sigma", 2},
      {"[detector]\nedge_search_px = -1\n", "[detector] edge_search_px: expected a number in 0..20",
       2},
      {"[detector]\nedge_search_px = 25\n", "[detector] edge_search_px: expected a number in 0..20",
       2},
      {"[detector]\nupsample_below_px = -1\n",
       "[detector] upsample_below_px: expected a number in 0..1000 (px; 0: never upsample)", 2},
      {"[detector]\nmax_view_deg = 0\n",
       "[detector] max_view_deg: expected a number in (0, 90] (degrees; 90 keeps every tag)", 2},
      {"[detector]\nmax_view_deg = 91\n", "[detector] max_view_deg: expected a number in (0, 90]",
       2},
      {"[detector]\nmin_width_px = -2\n",
       "[detector] min_width_px: expected a number in 0..1000 (px; 0 keeps every tag)", 2},
      {"[detector]\n\nspeed = 3\n", "[detector]: unknown key 'speed'", 3},
      {"[camera]\nsource = \"usb\"\n", "[camera] source: expected \"sim\", \"replay:DIR\"", 2},
      {"[camera]\nsource = \"replay:\"\n", "[camera] source", 2},
      {"[camera]\nsource = \"libcamera:x\"\n", "[camera] source", 2},
      {"[camera]\nsource = \"v4l2:/dev/video0\"\npreset = \"hard\"\n",
       "[camera] preset: only applies", 3},
      {"[camera]\npreset = \"easy\"\n",
       "[camera] preset: expected \"default\", \"hard\" or \"fast\"", 2},
      {"[camera]\nwidth = 0\n", "[camera] width: expected an integer in 1..16384, got 0", 2},
      {"[camera]\nheight = \"480\"\n", "[camera] height", 2},
      {"[camera]\nfps = 0\n", "[camera] fps", 2},
      {"[camera]\nfx = -5\n", "[camera] fx: expected a number in 1..1e+06", 2},
      {"[[outputs]]\nkind = \"udp\"\ndestination = \"127.0.0.1:0\"\n", "[[outputs]] destination",
       3},
      {"[[outputs]]\nkind = \"udp\"\ndestination = \"127.0.0.1:99999\"\n",
       "[[outputs]] destination", 3},
      {"[[outputs]]\nkind = \"serial\"\ndestination = \"/dev/ttyUSB0\"\nbaud = 12345\n",
       "[[outputs]] baud: expected a baud rate the serial port supports", 4},
      {"[camera]\nfx = 1e-300\n", "[camera] fx: expected a number in 1..1e+06, got 1e-300", 2},
      {"[camera]\nfy = 1e300\n", "[camera] fy: expected a number in 1..1e+06, got 1e+300", 2},
      {"[camera]\ncx = 1e300\n", "[camera] cx: expected a number in -1e+06..1e+06", 2},
      {"[camera]\nfy = true\n", "[camera] fy", 2},
      {"[camera]\ncx = \"a\"\n", "[camera] cx", 2},
      {"[camera]\ncy = [1]\n", "[camera] cy", 2},
      {"[camera]\ndistortion = [0, 0, 0]\n", "[camera] distortion: expected an array of 5 numbers",
       2},
      {"[camera]\nfov = 60\n", "[camera]: unknown key 'fov'", 2},
      {"[camera]\nreadout_s = -0.01\n", "[camera] readout_s", 2},
      {"[camera]\ntime_offset_s = \"late\"\n", "[camera] time_offset_s", 2},
      {"[pivot]\nbody_m = [0, 0, 0]\n",
       "[pivot] body_m: a known pivot needs both body_m and camera_m", 2},
      {"[pivot]\nmoved_frames = 0\n", "[pivot] moved_frames", 2},
      {"[pivot]\nrefine = true\n", "[pivot] refine: refines a given pivot: give body_m", 2},
      {"[pivot]\nlock_sigma_m = 0\n", "[pivot] lock_sigma_m", 2},
      {"[pivot]\ncentre = 1\n", "[pivot]: unknown key 'centre'", 2},
      {"[pivot]\ncovariance_m2 = [[1e-6,0,0,0,0,0],[0,1e-6,0,0,0,0],[0,0,1e-6,0,0,0],"
       "[0,0,0,1e-6,0,0],[0,0,0,0,1e-6,0],[0,0,0,0,0,1e-6]]\n",
       "[pivot] covariance_m2: the covariance of a known pivot: give body_m and camera_m too", 2},
      {"[pivot]\nbody_m = [0,0,0]\ncamera_m = [0,0,2]\ncovariance_m2 = [[1,0],[0,1]]\n",
       "[pivot] covariance_m2: expected six rows of six numbers", 4},
      {"[pivot]\nbody_m = [0,0,0]\ncamera_m = [0,0,2]\ncovariance_m2 = [[1e-6,0,0,0,0,0],"
       "[0,1e-6,0,0,0,0],[0,0,1e-6,0,0,0],[0,0,0,1e-6,0,0],[0,0,0,0,1e-6,0],[0,0,0,0,1e-6]]\n",
       "[pivot] covariance_m2: expected six rows of six numbers, got an array as row 5", 4},
      {"[pivot]\nbody_m = [0,0,0]\ncamera_m = [0,0,2]\ncovariance_m2 = [[1e-6,2e-7,0,0,0,0],"
       "[0,1e-6,0,0,0,0],[0,0,1e-6,0,0,0],[0,0,0,1e-6,0,0],[0,0,0,0,1e-6,0],[0,0,0,0,0,1e-6]]\n",
       "[pivot] covariance_m2: not symmetric", 4},
      {"[pivot]\nbody_m = [0,0,0]\ncamera_m = [0,0,2]\ncovariance_m2 = [[1e-6,0,0,0,0,0],"
       "[0,1e-6,0,0,0,0],[0,0,-1e-6,0,0,0],[0,0,0,1e-6,0,0],[0,0,0,0,1e-6,0],[0,0,0,0,0,1e-6]]\n",
       "[pivot] covariance_m2: not positive definite", 4},
      {"[pivot]\nbody_m = [0,0,0]\ncamera_m = [0,0,2]\nsigma_m = 0.001\ncovariance_m2 = "
       "[[1e-6,0,0,0,0,0],[0,1e-6,0,0,0,0],[0,0,1e-6,0,0,0],[0,0,0,1e-6,0,0],[0,0,0,0,1e-6,0],"
       "[0,0,0,0,0,1e-6]]\n",
       "[pivot] covariance_m2: give sigma_m or covariance_m2, not both", 5},
      {"[[tags]]\nid = 1\nsize_m = 0.1\nposition_m = [0,0,0]\nrpy_deg = [0,0,0]\n[[tags]]\nid = "
       "1\nsize_m = 0.1\nposition_m = [0,0,0]\nrpy_deg = [0,0,0]\n",
       "[[tags]] id: duplicate tag id 1", 7},
      {"[[tags]]\nid = 1\nsize_m = 0.1\nposition_m = [0,0,0]\nR_body_tag = "
       "[[1,0,0],[0,1,0],[0,0.5,1]]\n",
       "[[tags]] R_body_tag: not a rotation matrix", 5},
      {"[[tags]]\nid = 1\nsize_m = 0.1\nposition_m = [0,0,0]\nR_body_tag = "
       "[[1,0,0],[0,1,0],[0,0,-1]]\n",
       "[[tags]] R_body_tag: not a rotation matrix", 5},
      {"[[tags]]\nid = 1\nsize_m = 0.1\nposition_m = [0,0,0]\nR_body_tag = [[1,0,0],[0,1,0]]\n",
       "[[tags]] R_body_tag: expected three rows of three numbers", 5},
      {"[[tags]]\nid = 1\nsize_m = 0.1\nposition_m = [0,0,0]\nrpy_deg = [0,0,0]\nR_body_tag = "
       "[[1,0,0],[0,1,0],[0,0,1]]\n",
       "[[tags]]: give either R_body_tag or rpy_deg, not both", 5},
      {"[[tags]]\nid = 1\nsize_m = 0.1\nposition_m = [0,0,0]\n",
       "[[tags]]: missing the tag's orientation", 1},
      {"[[tags]]\nid = -1\n", "[[tags]] id", 2},
      {"[[tags]]\nid = 1\nsize_m = 0\n", "[[tags]] size_m", 3},
      {"[[tags]]\nid = 1\nsize_m = 0.1\nposition_m = [0,\"a\",0]\n", "[[tags]] position_m", 4},
      {"[[tags]]\nid = 1\nsize_m = 0.1\nposition_m = [0,0,0]\nrpy_deg = [0,0]\n",
       "[[tags]] rpy_deg", 5},
      {"[[tags]]\nid = 1\ncolour = 1\n", "[[tags]]: unknown key 'colour'", 3},
      {"[filter]\ninertia_kgm2 = [1, 0, 1]\n", "[filter] inertia_kgm2", 2},
      {"[filter]\nrate_psd = -1\n", "[filter] rate_psd", 2},
      {"[filter]\nangle_psd = \"big\"\n", "[filter] angle_psd", 2},
      {"[filter]\nmeas_sigma_deg = 0\n", "[filter] meas_sigma_deg", 2},
      {"[filter]\ngate_sigma = 0\n", "[filter] gate_sigma", 2},
      {"[filter]\ntower_limit_deg = 100\n", "[filter] tower_limit_deg", 2},
      {"[filter]\nreinit_gap_s = -1\n", "[filter] reinit_gap_s", 2},
      {"[filter]\nmax_consecutive_rejections = 0\n", "[filter] max_consecutive_rejections", 2},
      {"[filter]\nmax_substep_s = 2\n", "[filter] max_substep_s", 2},
      {"[filter]\ninit_sigma_angle_deg = [1,2]\n", "[filter] init_sigma_angle_deg", 2},
      {"[filter]\ninit_sigma_rate_dps = false\n", "[filter] init_sigma_rate_dps", 2},
      {"[filter]\nQ = 1\n", "[filter]: unknown key 'Q'", 2},
      {"[filter]\nmodel = \"imm\"\n", "[filter] model", 2},
      {"[filter]\ngate = \"3sigma\"\n", "[filter] gate", 2},
      {"[filter]\ngate_probability = 1\n", "[filter] gate_probability", 2},
      {"[filter]\nrecovery_frames = 99\n", "[filter] recovery_frames", 2},
      {"[filter]\ninit_frames = 1\n", "[filter] init_frames", 2},
      {"[filter]\nquiet_accel_ratio = 2\n", "[filter] quiet_accel_ratio", 2},
      {"[filter]\nquiet_angle_ratio = -1\n", "[filter] quiet_angle_ratio", 2},
      {"[[outputs]]\nkind = \"tcp\"\n",
       "[[outputs]] kind: expected \"udp\" or \"serial\", got \"tcp\"", 2},
      {"[[outputs]]\nformat = \"native\"\n", "[[outputs]]: missing key 'kind'", 1},
      {"[[outputs]]\nkind = \"udp\"\nformat = \"json\"\n", "[[outputs]] format", 3},
      {"[[outputs]]\nkind = \"udp\"\ndestination = 5\n", "[[outputs]] destination", 3},
      {"[[outputs]]\nkind = \"serial\"\ndestination = \"/dev/ttyS0\"\nbaud = 0\n",
       "[[outputs]] baud", 4},
      {"[[outputs]]\nkind = \"udp\"\nrate_divider = 0\n", "[[outputs]] rate_divider", 3},
      {"[[outputs]]\nkind = \"udp\"\nttl = 300\n", "[[outputs]] ttl", 3},
      {"[[outputs]]\nkind = \"udp\"\ninterface = 1\n", "[[outputs]] interface", 3},
      {"[[outputs]]\nkind = \"udp\"\nsystem_id = 0\n", "[[outputs]] system_id", 3},
      {"[[outputs]]\nkind = \"udp\"\ncomponent_id = 256\n", "[[outputs]] component_id", 3},
      {"[[outputs]]\nkind = \"serial\"\n", "needs a destination", 1},
      {"[[outputs]]\nkind = \"udp\"\nport = 1\n", "[[outputs]]: unknown key 'port'", 3},
      {"[[outputs]]\nkind = \"udp\"\nformat = \"mavlink\"\nmessages = [\"attitude\",\n  "
       "\"odometri\"]\n",
       "[[outputs]] messages: expected one of heartbeat, system_time, attitude, "
       "attitude_quaternion, odometry, timesync, got \"odometri\" at index 1",
       5},
      {"[[outputs]]\nkind = \"udp\"\nformat = \"mavlink\"\nmessages = []\n",
       "[[outputs]] messages: expected a non-empty array", 4},
      {"[[outputs]]\nkind = \"udp\"\nmessages = [\"odometry\"]\n",
       "[[outputs]] messages: only applies to format = \"mavlink\"", 3},
      {"[[outputs]]\nkind = \"udp\"\npacket_version = 3\n",
       "[[outputs]] packet_version: expected an integer in 1..2, got 3", 3},
      {"[[outputs]]\nkind = \"udp\"\nformat = \"mavlink\"\npacket_version = 2\n",
       "[[outputs]] packet_version: only applies to format = \"native\"", 4},
      {"[calibration]\nstore = 3\n", "[calibration] store", 2},
      {"[calibration]\nR_inertial_camera = [[2,0,0],[0,1,0],[0,0,1]]\n",
       "[calibration] R_inertial_camera: not a rotation", 2},
      {"[calibration]\ncamera_frame = \"yes\"\n",
       "[calibration] camera_frame: expected true or false", 2},
      {"[calibration]\nslot = 1\n", "[calibration]: unknown key 'slot'", 2},
      {"[[calibration.plate]]\nid = 1\nsize_m = 0.2\nposition_m = [0,0,0]\nR_body_tag = "
       "[[1,0,0],[0,1,0],[0,0,1]]\n",
       "[[calibration.plate]]: unknown key 'R_body_tag'", 5},
      {"[[calibration.plate]]\nid = 1\nsize_m = 0.2\nposition_m = [0,0,0]\nR_plate_tag = "
       "[[1,0,0],[0,1,0],[0,0,1]]\n[[calibration.plate]]\nid = 1\nsize_m = 0.2\nposition_m = "
       "[0,0,0]\nrpy_deg = [0,0,0]\n",
       "[[calibration.plate]] id: duplicate tag id 1", 7},
      {"[camera]\npixel_format = \"MJPG\"\n", "[camera] pixel_format: only applies to source", 2},
      {"[camera]\nsource = \"v4l2:/dev/video0\"\npixel_format = \"RGB3\"\n",
       "[camera] pixel_format: expected \"auto\", \"GREY\", \"YUYV\" or \"MJPG\", got \"RGB3\"", 3},
      {"[camera]\nsource = \"v4l2:/dev/video0\"\nexposure_100us = 0\n",
       "[camera] exposure_100us: expected an integer >= 1, got 0", 3},
      {"[camera]\nsource = \"v4l2:/dev/video0\"\nfocus_absolute = -3\n", "[camera] focus_absolute",
       3},
      {"[camera]\nsource = \"v4l2:/dev/video0\"\ngain = 1.5\n", "[camera] gain", 3},
      {"[camera]\nsource = \"replay:/x\"\ngain = 3\n", "[camera] gain: only applies", 3},
      {"[camera]\nthreaded = \"yes\"\n", "[camera] threaded: expected true or false", 2},
      {"[filter]\nmax_init_rate_dps = 0\n", "[filter] max_init_rate_dps: expected a number > 0", 2},
      {"[filter]\nmeasurement_noise = \"adaptive\"\n",
       "[filter] measurement_noise: expected \"pose_fit\" or \"fixed\", got \"adaptive\"", 2},
      {"[filter]\n\ncorner_sigma_px = -1\n", "[filter] corner_sigma_px: expected a number >= 0", 3},
      {"[filter]\ncorner_noise = \"white\"\n",
       "[filter] corner_noise: expected \"per_tag\" or \"uniform\", got \"white\"", 2},
      {"[realtime]\nfifo_priority = 100\n",
       "[realtime] fifo_priority: expected an integer in 0..99, got 100", 2},
      {"[realtime]\nlock_memory = 1\n", "[realtime] lock_memory: expected true or false", 2},
      {"[realtime]\ncpu = -2\n", "[realtime] cpu", 2},
      {"[realtime]\ncapture_priority = -1\n", "[realtime] capture_priority", 2},
      {"[realtime]\ncapture_cpu = \"0\"\n", "[realtime] capture_cpu", 2},
      {"[realtime]\nnice = 5\n", "[realtime]: unknown key 'nice'", 2},
      {"[liveview]\nport = 70000\n", "[liveview] port: expected an integer in 0..65535", 2},
      {"[liveview]\nbind = \"\"\n", "[liveview] bind: expected a non-empty string", 2},
      {"[liveview]\nenabled = \"no\"\n", "[liveview] enabled", 2},
      {"[liveview]\nstream_fps = 0\n", "[liveview] stream_fps", 2},
      {"[liveview]\njpeg_quality = 101\n", "[liveview] jpeg_quality", 2},
      {"[liveview]\nmax_streams = 0\n", "[liveview] max_streams", 2},
      {"[liveview]\ntoken = \"abc\"\n", "[liveview] token: at least 8 characters", 2},
      {"[liveview]\ncapture_dir = \"\"\n", "[liveview] capture_dir", 2},
      {"[liveview]\nhttps = true\n", "[liveview]: unknown key 'https'", 2},
      {"[cameras]\nsource = \"sim\"\n", "top level: unknown key 'cameras'", 1},
      {"camera = 3\n", "[camera]: expected a table", 1},
      {"tags = 3\n", "[[tags]]: expected an array of tables", 1},
      {"[camera\nsource = \"sim\"\n", "t.toml:1: malformed TOML", 1},
      {"[detector]\ndecimate = 1\ndecimate = 2\n", "t.toml:3: malformed TOML", 3},
  };
  for (const BadCase& c : cases) {
    const std::string error = parseError(c.text);
    EXPECT_NE(error.find(c.expected), std::string::npos)
        << "config:\n"
        << c.text << "\nmessage: " << error << "\nexpected: " << c.expected;
    const std::string prefix = "t.toml:" + std::to_string(c.line) + ":";
    EXPECT_EQ(error.rfind(prefix, 0), 0u) << "message: " << error << "\nexpected prefix " << prefix;
    EXPECT_EQ(error.find('\n'), std::string::npos) << "one line: " << error;
  }
}

TEST(Config, V4l2RealtimeAndLiveViewKeysAreRead) {
  const std::string text = R"(
[camera]
source = "v4l2:/dev/video2"
pixel_format = "YUYV"
focus_absolute = 30
exposure_100us = 80
gain = 12
threaded = false

[filter]
max_init_rate_dps = 45
measurement_noise = "fixed"
corner_sigma_px = 0.8
corner_noise = "per_tag"
edge_bias = true
carried_error = false
corner_modes = false

[realtime]
fifo_priority = 50
lock_memory = true
cpu = 3
capture_priority = 60
capture_cpu = 2

[liveview]
enabled = false
bind = "127.0.0.1"
port = 9090
stream_fps = 5
stream_width = 320
jpeg_quality = 60
overlay = false
max_streams = 2
max_event_clients = 3
events_hz = 4
write_timeout_s = 7
token = "s3cret-token"
capture_dir = "/var/lib/tagtruth/captures"
video_fps = 12
video_quality = 70
control_socket = "/run/tagtruth.sock"
)";
  const Config c = parseOk(text);
  EXPECT_EQ(c.recording_toml.find("s3cret-token"), std::string::npos) << c.recording_toml;
  EXPECT_EQ(c.camera.location, "/dev/video2");
  EXPECT_EQ(c.camera.pixel_format, "YUYV");
  EXPECT_EQ(c.camera.focus_absolute, 30);
  EXPECT_EQ(c.camera.exposure_100us, 80);
  EXPECT_EQ(c.camera.gain, 12);
  ASSERT_TRUE(c.camera.threaded.has_value());
  EXPECT_FALSE(*c.camera.threaded);
  EXPECT_NEAR(c.filter.max_init_rate_radps, core::deg2rad(45.0), 1e-15);
  EXPECT_EQ(c.realtime.loop.fifo_priority, 50);
  EXPECT_TRUE(c.realtime.loop.lock_memory);
  EXPECT_EQ(c.realtime.loop.cpu, 3);
  EXPECT_EQ(c.realtime.capture.fifo_priority, 60);
  EXPECT_EQ(c.realtime.capture.cpu, 2);
  EXPECT_FALSE(c.realtime.capture.lock_memory);
  const LiveViewConfig& v = c.liveview;
  EXPECT_FALSE(v.enabled);
  EXPECT_EQ(v.bind_address, "127.0.0.1");
  EXPECT_EQ(v.port, 9090);
  EXPECT_DOUBLE_EQ(v.stream_fps, 5.0);
  EXPECT_EQ(v.stream_width, 320);
  EXPECT_EQ(v.jpeg_quality, 60);
  EXPECT_FALSE(v.stream_overlay);
  EXPECT_EQ(v.max_streams, 2);
  EXPECT_EQ(v.max_event_clients, 3);
  EXPECT_DOUBLE_EQ(v.events_hz, 4.0);
  EXPECT_EQ(v.write_timeout_s, 7);
  EXPECT_EQ(v.token, "s3cret-token");
  EXPECT_EQ(v.capture_dir, "/var/lib/tagtruth/captures");
  EXPECT_DOUBLE_EQ(v.video_fps, 12.0);
  EXPECT_EQ(v.video_quality, 70);
  EXPECT_EQ(v.control_socket, "/run/tagtruth.sock");
  EXPECT_FALSE(c.measurement_noise.from_pose_fit);
  EXPECT_DOUBLE_EQ(c.measurement_noise.corner_sigma_px, 0.8);
  EXPECT_TRUE(c.measurement_noise.per_tag);
  EXPECT_TRUE(c.measurement_noise.edge_bias);
  EXPECT_FALSE(c.measurement_noise.carried_error);
  EXPECT_FALSE(c.measurement_noise.corner_modes);
}

TEST(Config, DefaultsForTheNewSections) {
  const Config c = parseOk("[camera]\nsource = \"v4l2:/dev/video0\"\n");
  EXPECT_EQ(c.camera.pixel_format, "auto");
  EXPECT_FALSE(c.camera.focus_absolute.has_value());
  EXPECT_FALSE(c.camera.threaded.has_value());  // the factory threads V4L2 by default
  EXPECT_EQ(c.realtime.loop.fifo_priority, 0);
  EXPECT_FALSE(c.realtime.loop.lock_memory);
  EXPECT_EQ(c.realtime.loop.cpu, -1);
  EXPECT_TRUE(c.liveview.enabled);
  EXPECT_EQ(c.liveview.port, 8080);
  EXPECT_EQ(c.liveview.bind_address, "0.0.0.0");
  EXPECT_TRUE(c.liveview.token.empty());
  EXPECT_NEAR(c.filter.max_init_rate_radps, core::deg2rad(120.0), 1e-15);
  EXPECT_TRUE(c.measurement_noise.from_pose_fit);
  EXPECT_DOUBLE_EQ(c.measurement_noise.corner_sigma_px, 0.0);  // estimated from the fit
  EXPECT_FALSE(c.measurement_noise.per_tag);                   // one noise figure for every corner
  EXPECT_FALSE(c.measurement_noise.edge_bias);
  EXPECT_TRUE(c.measurement_noise.carried_error);  // the sigma holds the error carried over
  EXPECT_TRUE(c.measurement_noise.corner_modes);   // a variance per kind of corner error
}

// Time and the pivot: [camera] time_offset_s and readout_s (any source; the simulator
// then renders the rolling shutter), [pivot] (on by default, learnt unless given).
TEST(Config, TimeAndPivotKeysAreRead) {
  const Config d = parseOk("[camera]\nsource = \"sim\"\n");
  EXPECT_EQ(d.camera.time_offset_s, 0.0);
  EXPECT_EQ(d.camera.readout_s, 0.0);
  EXPECT_TRUE(d.pivot.enabled);
  EXPECT_FALSE(d.pivot.body_m.has_value());
  const Config c = parseOk(
      "[camera]\nsource = \"sim\"\ntime_offset_s = -0.0125\nreadout_s = 0.025\n"
      "[pivot]\nenabled = true\nlock_sigma_m = 0.004\nmoved_frames = 8\n"
      "body_m = [0, 0, 0.1]\ncamera_m = [0.1, 0.2, 2.0]\nsigma_m = 0.001\n");
  EXPECT_DOUBLE_EQ(c.camera.time_offset_s, -0.0125);
  EXPECT_DOUBLE_EQ(c.camera.readout_s, 0.025);
  EXPECT_DOUBLE_EQ(simScenario(c).imaging.readout_s, 0.025);
  EXPECT_DOUBLE_EQ(c.pivot.lock_sigma_m, 0.004);
  EXPECT_EQ(c.pivot.moved_frames, 8);
  ASSERT_TRUE(c.pivot.body_m && c.pivot.camera_m);
  EXPECT_EQ(*c.pivot.body_m, core::Vec3(0, 0, 0.1));
  EXPECT_EQ(*c.pivot.camera_m, core::Vec3(0.1, 0.2, 2.0));
  EXPECT_DOUBLE_EQ(c.pivot.sigma_m, 0.001);
  EXPECT_TRUE(c.pivot.covariance.isZero());
  EXPECT_FALSE(parseOk("[pivot]\nenabled = false\n").pivot.enabled);
  EXPECT_TRUE(d.pivot.use_store);
  EXPECT_FALSE(parseOk("[pivot]\nuse_store = false\n").pivot.use_store);
  EXPECT_FALSE(c.pivot.refine);
  EXPECT_TRUE(
      parseOk("[pivot]\nbody_m = [0, 0, 0]\ncamera_m = [0, 0, 2]\nrefine = true\n").pivot.refine);
  // A learnt pivot's whole covariance, as a run's metadata gives it (pivot.covariance_m2).
  const Config l = parseOk(
      "[pivot]\nbody_m = [0, 0, 0.1]\ncamera_m = [0.1, 0.2, 2.0]\ncovariance_m2 = [\n"
      "  [4e-6, 1e-6, 0, 0, 0, 0],\n  [1e-6, 9e-6, 0, 0, 0, 2e-6],\n  [0, 0, 2.5e-5, 0, 0, 0],\n"
      "  [0, 0, 0, 1e-6, 0, 0],\n  [0, 0, 0, 0, 1e-6, 0],\n  [0, 2e-6, 0, 0, 0, 4e-6]]\n");
  EXPECT_DOUBLE_EQ(l.pivot.covariance(0, 1), 1e-6);
  EXPECT_DOUBLE_EQ(l.pivot.covariance(1, 0), 1e-6);
  EXPECT_DOUBLE_EQ(l.pivot.covariance(5, 1), 2e-6);
  EXPECT_DOUBLE_EQ(l.pivot.covariance(2, 2), 2.5e-5);
  EXPECT_DOUBLE_EQ(l.pivot.covariance(4, 4), 1e-6);
}

TEST(Config, MissingFileIsAnError) {
  Config c;
  std::string error;
  EXPECT_FALSE(loadConfig("/nonexistent/dir/x.toml", c, error));
  EXPECT_NE(error.find("/nonexistent/dir/x.toml"), std::string::npos);
}

TEST(Config, LoadsFromAFile) {
  const auto path = std::filesystem::temp_directory_path() / "tagtruth_test_config.toml";
  {
    std::ofstream f(path);
    f << "[detector]\ndecimate = 1\n";
  }
  Config c;
  std::string error;
  ASSERT_TRUE(loadConfig(path.string(), c, error)) << error;
  EXPECT_DOUBLE_EQ(c.detector.decimate, 1.0);
  EXPECT_EQ(c.path, path.string());
  std::filesystem::remove(path);
}

TEST(Config, FilterModelPaperAndTheNewKeys) {
  Config c;
  std::string error;
  ASSERT_TRUE(parseConfig("[filter]\nmodel = \"paper\"\ngate_sigma = 3\n", "t.toml", c, error))
      << error;
  EXPECT_FALSE(c.filter.acceleration_state);
  EXPECT_FALSE(c.filter.model_mixture);
  EXPECT_TRUE(c.filter.torque_free);
  EXPECT_EQ(c.filter.gate, core::GateKind::kPaper);
  EXPECT_EQ(c.filter.init_frames, 2u);
  EXPECT_DOUBLE_EQ(c.filter.gate_sigma, 3.0);  // a key beside model overrides it
  ASSERT_TRUE(parseConfig(
      "[filter]\ngate = \"paper\"\naccel_psd = 200\ntwo_models = false\ntorque_free = true\n"
      "gate_probability = 0.99\nrecovery_frames = 0\ninit_frames = 5\ninit_sigma_accel_dps2 = 30\n"
      "corner_sigma_px = 0.2\n",
      "t.toml", c, error))
      << error;
  EXPECT_EQ(c.filter.gate, core::GateKind::kPaper);
  EXPECT_TRUE(c.filter.acceleration_state);
  EXPECT_NEAR(c.filter.accel_psd.x(), 200.0 * core::kRadPerDeg * core::kRadPerDeg, 1e-15);
  EXPECT_FALSE(c.filter.model_mixture);
  EXPECT_TRUE(c.filter.torque_free);
  EXPECT_DOUBLE_EQ(c.filter.gate_probability, 0.99);
  EXPECT_EQ(c.filter.recovery_frames, 0u);
  EXPECT_EQ(c.filter.init_frames, 5u);
  EXPECT_NEAR(c.filter.init_sigma_accel_radps2.y(), core::deg2rad(30.0), 1e-15);
  EXPECT_DOUBLE_EQ(c.measurement_noise.corner_sigma_px, 0.2);
  // model_mixture is the switch's name; two_models (above), its older one, still reads.
  ASSERT_TRUE(parseConfig("[filter]\nmodel_mixture = false\n", "t.toml", c, error)) << error;
  EXPECT_FALSE(c.filter.model_mixture);
  EXPECT_FALSE(
      parseConfig("[filter]\nmodel_mixture = false\ntwo_models = false\n", "t.toml", c, error));
  EXPECT_NE(error.find("two_models: the older name of model_mixture"), std::string::npos) << error;
  // The defaults: the acceleration model, chi-square gate, corner noise estimated.
  ASSERT_TRUE(parseConfig("", "t.toml", c, error)) << error;
  EXPECT_TRUE(c.filter.acceleration_state);
  EXPECT_TRUE(c.filter.model_mixture);
  EXPECT_EQ(c.filter.gate, core::GateKind::kChiSquare);
  EXPECT_DOUBLE_EQ(c.measurement_noise.corner_sigma_px, 0.0);
}

// A raw recording's config.toml comes from the parsed tree: the token is gone however it
// was spelled, and what is left parses back to the same configuration.
TEST(Config, RecordingTomlHasNoTokenInAnySpellingAndParsesBack) {
  const char* const forms[] = {
      "[liveview]\ntoken = \"s3cr3t-s3cr3t\"\nport = 9091\n",
      "[liveview]\n\"token\" = \"s3cr3t-s3cr3t\"\nport = 9091\n",
      "[liveview]\n'token' = 's3cr3t-s3cr3t'\nport = 9091\n",
      "liveview = { token = \"s3cr3t-s3cr3t\", port = 9091 }\n",
      "[liveview]\ntoken = \"\"\"\ns3cr3t-s3cr3t\"\"\"\nport = 9091\n",
      "[liveview]\n  token   =   '''s3cr3t-s3cr3t'''  # the secret\nport = 9091\n",
  };
  for (const char* text : forms) {
    Config c;
    std::string error;
    ASSERT_TRUE(parseConfig(std::string(text) + "[camera]\nsource = \"sim\"\nfx = 812.5\n",
                            "rec.toml", c, error))
        << text << ": " << error;
    EXPECT_EQ(c.liveview.token, "s3cr3t-s3cr3t") << text;
    EXPECT_EQ(c.recording_toml.find("s3cr3t"), std::string::npos) << text << c.recording_toml;
    Config back;
    ASSERT_TRUE(parseConfig(c.recording_toml, "config.toml", back, error))
        << text << ": " << error << "\n"
        << c.recording_toml;
    EXPECT_EQ(back.liveview.token, "");
    EXPECT_EQ(back.liveview.port, 9091);
    ASSERT_TRUE(back.camera.fx.has_value());
    EXPECT_EQ(*back.camera.fx, 812.5);
  }
}

// A recording of a run that started with the calibration store's pivot carries it in
// [pivot], bit for bit, whatever [pivot] the file had (recordingTomlWithPivot).
TEST(Config, RecordingTomlWithThePivotParsesBackToTheSamePivot) {
  Config c;
  std::string error;
  ASSERT_TRUE(
      parseConfig("[camera]\nsource = \"sim\"\n[pivot]\nlock_sigma_m = 0.003\n"
                  "[calibration]\nstore = \"lab.img\"\n",
                  "lab.toml", c, error))
      << error;
  const core::Vec3 p_B(0.0012345678901234567, -3.3e-4, 0.15);
  const core::Vec3 p_C(0.0074, 0.21252736900045571, 2.1327475252751658);
  core::PoseCovariance cov = core::PoseCovariance::Identity() * 2.0290555443489207e-06;
  cov(0, 5) = cov(5, 0) = 3.1119673387965761e-07;
  const std::string text = recordingTomlWithPivot(c.recording_toml, p_B, p_C, cov);
  Config back;
  ASSERT_TRUE(parseConfig(text, "config.toml", back, error)) << error << "\n" << text;
  ASSERT_TRUE(back.pivot.body_m && back.pivot.camera_m) << text;
  EXPECT_EQ(*back.pivot.body_m, p_B);
  EXPECT_EQ(*back.pivot.camera_m, p_C);
  EXPECT_EQ(back.pivot.covariance, cov);
  EXPECT_TRUE(back.pivot.refine);
  EXPECT_FALSE(back.pivot.use_store);
  EXPECT_DOUBLE_EQ(back.pivot.lock_sigma_m, 0.003);  // the file's own keys stay
  EXPECT_EQ(back.calibration.store, "lab.img");
  EXPECT_EQ(text.rfind("# the configuration of this recording: lab.toml", 0), 0u) << text;
}

TEST(Config, OutputsNameTheirMavlinkMessagesAndNativeVersion) {
  const Config c = parseOk(R"(
[[outputs]]
kind = "udp"
format = "mavlink"
messages = ["odometry", "timesync", "system_time"]

[[outputs]]
kind = "udp"
packet_version = 2
)");
  ASSERT_EQ(c.outputs.size(), 2u);
  EXPECT_EQ(c.outputs[0].messages, kSendOdometry | kAnswerTimesync | kSendSystemTime);
  EXPECT_EQ(c.outputs[1].packet_version, 2);
  EXPECT_EQ(c.outputs[1].messages, kDefaultMavlinkMessages);  // untouched for native
}

}  // namespace
}  // namespace tagtruth::firmware
