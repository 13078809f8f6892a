// `tagtruth cameras` against the simulated V4L2 driver (a UVC camera's capture node and
// its metadata node), the real /dev listing, and libcamera's camera manager.
#include <gtest/gtest.h>
#include <linux/videodev2.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <functional>
#include <string>

#include "app/system_devices.hpp"
#include "commands/cmd_cameras.hpp"
#include "tagtruth/platform/linux/device_list.hpp"
#include "tagtruth/platform/mock/sim_v4l2_driver.hpp"
#ifdef TAGTRUTH_HAVE_LIBCAMERA
#include "tagtruth/platform/libcamera/libcamera_camera.hpp"
#endif

namespace tagtruth::firmware {
namespace {

std::string captured(const std::function<void(std::FILE*)>& write) {
  std::FILE* f = std::tmpfile();
  write(f);
  std::fflush(f);
  std::rewind(f);
  std::string out;
  char buf[512];
  while (std::fgets(buf, sizeof(buf), f) != nullptr) out += buf;
  std::fclose(f);
  return out;
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(CamerasCommand, ListsFormatsSizesRatesAndControlsOfEachDevice) {
  platform::mock::SimV4l2DeviceConfig capture;
  capture.card = "HD Pro Webcam C920";
  platform::mock::SimV4l2DeviceConfig meta;
  meta.path = "/dev/video1";
  meta.card = "HD Pro Webcam C920";
  meta.capture_node = false;
  meta.controls.clear();
  platform::mock::SimV4l2Driver driver({capture, meta});
  int rc = -1;
  const std::string out = captured([&](std::FILE* f) {
    rc = listCameras(driver, {"/dev/video0", "/dev/video1"}, false, f);
  });
  EXPECT_EQ(rc, 0);
  EXPECT_TRUE(contains(out, "/dev/video0: HD Pro Webcam C920 (driver uvcvideo")) << out;
  EXPECT_TRUE(contains(out, "source = \"v4l2:/dev/video0\"")) << out;
  EXPECT_TRUE(contains(out, "[1]: 'YUYV' (YUYV 4:2:2)")) << out;
  EXPECT_TRUE(contains(out, "[2]: 'MJPG' (Motion-JPEG, compressed)")) << out;
  EXPECT_TRUE(contains(out, "Size: Discrete 1280x720")) << out;
  EXPECT_TRUE(contains(out, "Interval: Discrete 0.033s (30.000 fps)")) << out;
  EXPECT_TRUE(contains(out, "Interval: Discrete 0.067s (15.000 fps)")) << out;
  EXPECT_TRUE(contains(out, "focus_automatic_continuous 0x009a090c (bool) : default=1 value=1"))
      << out;
  EXPECT_TRUE(contains(out,
                       "exposure_time_absolute 0x009a0902 (int) : min=3 max=2047 step=1 "
                       "default=250 value=250"))
      << out;
  EXPECT_TRUE(contains(out, "auto_exposure 0x009a0901 (menu)")) << out;
  EXPECT_TRUE(contains(out, "1: Manual Mode")) << out;
  EXPECT_TRUE(contains(out, "3: Aperture Priority Mode")) << out;
  EXPECT_TRUE(contains(out, "/dev/video1: HD Pro Webcam C920")) << out;
  EXPECT_TRUE(contains(out, "not a video capture node")) << out;
  EXPECT_FALSE(contains(out, "source = \"v4l2:/dev/video1\"")) << out;
  EXPECT_EQ(driver.openFiles(), 0) << "every device is closed after listing";
}

TEST(CamerasCommand, CurrentControlValuesAreShown) {
  platform::mock::SimV4l2Driver driver;
  // Change a control through the seam as another program would.
  const int fd = driver.open("/dev/video0", 0);
  ASSERT_GE(fd, 0);
  v4l2_control c{};
  c.id = V4L2_CID_GAIN;
  c.value = 77;
  ASSERT_EQ(driver.ioctl(fd, VIDIOC_S_CTRL, &c), 0);
  driver.close(fd);
  const std::string out =
      captured([&](std::FILE* f) { (void)listCameras(driver, {"/dev/video0"}, false, f); });
  EXPECT_TRUE(contains(out, "gain 0x00980913 (int) : min=0 max=255 step=1 default=0 value=77"))
      << out;
}

TEST(CamerasCommand, NoDevicesIsSaidClearlyAndIsNotAnError) {
  platform::mock::SimV4l2Driver driver;
  int rc = -1;
  const std::string out = captured([&](std::FILE* f) { rc = listCameras(driver, {}, false, f); });
  EXPECT_EQ(rc, 0);
  EXPECT_TRUE(contains(out, "none: no /dev/video* device on this machine")) << out;
}

TEST(CamerasCommand, AMissingDeviceIsReportedWithTheReason) {
  platform::mock::SimV4l2Driver driver;
  const std::string out =
      captured([&](std::FILE* f) { (void)listCameras(driver, {"/dev/video9"}, false, f); });
  EXPECT_TRUE(contains(out, "/dev/video9: cannot open: No such file or directory")) << out;
}

TEST(DeviceList, VideoNodesAreListedInNumericOrder) {
  char dir[] = "/tmp/tagtruth-dev-XXXXXX";
  ASSERT_NE(mkdtemp(dir), nullptr);
  for (const char* name : {"video10", "video2", "video0", "videofoo", "media0", "vbi0"})
    std::ofstream(std::string(dir) + "/" + name).put('x');
  const std::vector<std::string> paths = platform::listVideoDevices(dir);
  ASSERT_EQ(paths.size(), 3u);
  EXPECT_EQ(paths[0], std::string(dir) + "/video0");
  EXPECT_EQ(paths[1], std::string(dir) + "/video2");
  EXPECT_EQ(paths[2], std::string(dir) + "/video10");
  for (const char* name : {"video10", "video2", "video0", "videofoo", "media0", "vbi0"})
    unlink((std::string(dir) + "/" + name).c_str());
  rmdir(dir);
  // A regular file is not a V4L2 device: the real seam says so.
  EXPECT_TRUE(contains(platform::describeV4l2Device(platform::systemV4l2Io(), "/dev/null").error,
                       "not a V4L2 device"));
}

TEST(DeviceList, ControlKeysFollowV4l2Ctl) {
  EXPECT_EQ(platform::v4l2ControlKey("Focus, Automatic Continuous"), "focus_automatic_continuous");
  EXPECT_EQ(platform::v4l2ControlKey("Exposure Time, Absolute"), "exposure_time_absolute");
  EXPECT_EQ(platform::v4l2ControlKey("White Balance Temperature"), "white_balance_temperature");
}

TEST(CamerasCommand, TheRealCommandRunsOnThisMachine) {
  // Whatever /dev holds here, the command lists it (or says there is nothing) and exits 0.
  char arg0[] = "cameras";
  char* argv[] = {arg0, nullptr};
  ::testing::internal::CaptureStdout();
  const int rc = camerasMain(1, argv);
  const std::string out = ::testing::internal::GetCapturedStdout();
  EXPECT_EQ(rc, 0);
  EXPECT_TRUE(contains(out, "V4L2 devices:")) << out;
  EXPECT_TRUE(contains(out, "none: no /dev/video*") || contains(out, "/dev/video")) << out;
  EXPECT_TRUE(contains(out, "libcamera")) << out;
  char bad[] = "--bogus";
  char* argv2[] = {arg0, bad, nullptr};
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(camerasMain(2, argv2), 2);
  EXPECT_TRUE(contains(::testing::internal::GetCapturedStderr(), "unknown option '--bogus'"));
}

#ifdef TAGTRUTH_HAVE_LIBCAMERA
TEST(Libcamera, TheCameraManagerStartsAndListsTheCamerasHere) {
  std::vector<std::string> ids;
  std::string error;
  ASSERT_TRUE(platform::listLibcameraCameras(ids, error)) << error;
  // No camera modules on these machines (DESIGN.md); on a Pi this lists them.
  if (access("/dev/media0", F_OK) != 0) {
    EXPECT_TRUE(ids.empty());
  }
}

TEST(Libcamera, OpeningAMissingCameraFailsWithAClearError) {
  platform::LibcameraCameraOptions o;
  o.index = 7;
  platform::LibcameraCamera cam(o);
  EXPECT_EQ(cam.start(), hal::Status::kIoError);
  EXPECT_TRUE(contains(cam.lastError(), "no camera 7 (libcamera found")) << cam.lastError();
  hal::Frame f;
  EXPECT_EQ(cam.acquire(f, 10), hal::Status::kInvalidArgument);
}
#endif

}  // namespace
}  // namespace tagtruth::firmware
