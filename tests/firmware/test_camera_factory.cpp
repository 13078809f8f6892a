// The camera factory: [camera] threaded wraps the source in a capture thread for `run`
// (never for replay), and the libcamera source either builds or says why not.
#include <gtest/gtest.h>

#include <string>

#include "app/camera_factory.hpp"
#include "config/config.hpp"

namespace tagtruth::firmware {
namespace {

Config parse(const std::string& text) {
  Config c;
  std::string error;
  EXPECT_TRUE(parseConfig(text, "t.toml", c, error)) << error;
  return c;
}

// Drains the camera to its end of stream; returns the frames seen (sequence strictly rising).
int drain(hal::Camera& camera) {
  int frames = 0;
  std::uint64_t last = 0;
  for (int guard = 0; guard < 1000; ++guard) {
    hal::Frame f{};
    const hal::Status s = camera.acquire(f, 2000);
    if (s == hal::Status::kEndOfStream) break;
    if (s != hal::Status::kOk) continue;
    if (frames > 0) {
      EXPECT_GT(f.sequence, last);
    }
    last = f.sequence;
    ++frames;
    camera.release(f);
  }
  return frames;
}

TEST(CameraFactory, ThreadedSimDeliversEveryFrameThroughTheCaptureThread) {
  const Config config = parse("[camera]\nsource = \"sim\"\nthreaded = true\n");
  CameraFactoryOptions o;
  o.realtime = true;  // run
  o.max_frames = 12;
  std::string error;
  CameraHandle h = makeCamera(config, o, error);
  ASSERT_TRUE(h.camera) << error;
  EXPECT_NE(h.description.find("capture on its own thread"), std::string::npos) << h.description;
  ASSERT_EQ(h.camera->start(), hal::Status::kOk) << h.camera->lastError();
  const int frames = drain(*h.camera);
  // Paced at 30 fps and consumed at once, so the newest-wins rule has (almost) nothing to
  // drop; a descheduled test thread may lose some, but every frame is seen or counted.
  EXPECT_EQ(static_cast<std::uint64_t>(frames) + h.camera->stats().dropped, 12u);
  EXPECT_GE(frames, 6);
  h.camera->stop();
}

TEST(CameraFactory, SimIsNotThreadedByDefaultAndReplayNever) {
  std::string error;
  CameraFactoryOptions run;
  run.realtime = true;
  run.max_frames = 1;
  CameraHandle plain = makeCamera(parse("[camera]\nsource = \"sim\"\n"), run, error);
  ASSERT_TRUE(plain.camera) << error;
  EXPECT_EQ(plain.description.find("own thread"), std::string::npos) << plain.description;
  EXPECT_NE(plain.sim, nullptr);

  CameraFactoryOptions replay;  // what `tagtruth replay` and `calibrate` pass
  replay.realtime = false;
  replay.max_frames = 1;
  CameraHandle h =
      makeCamera(parse("[camera]\nsource = \"sim\"\nthreaded = true\n"), replay, error);
  ASSERT_TRUE(h.camera) << error;
  EXPECT_EQ(h.description.find("own thread"), std::string::npos) << h.description;
}

TEST(CameraFactory, V4l2IsThreadedByDefaultAndCarriesTheFormat) {
  const Config config = parse(
      "[camera]\nsource = \"v4l2:/dev/tagtruth-no-such-video\"\npixel_format = \"YUYV\"\n"
      "[[tags]]\nid = 0\nsize_m = 0.1\nposition_m = [0,0,0]\nrpy_deg = [0,0,0]\n");
  CameraFactoryOptions o;
  o.realtime = true;
  std::string error;
  CameraHandle h = makeCamera(config, o, error);
  ASSERT_TRUE(h.camera) << error;
  EXPECT_NE(h.description.find("format YUYV"), std::string::npos) << h.description;
  EXPECT_NE(h.description.find("capture on its own thread"), std::string::npos) << h.description;
  // No such device: start fails through the thread wrapper with the device named.
  EXPECT_NE(h.camera->start(), hal::Status::kOk);
  EXPECT_NE(std::string(h.camera->lastError()).find("/dev/tagtruth-no-such-video"),
            std::string::npos)
      << h.camera->lastError();
}

TEST(CameraFactory, LibcameraBuildsOrSaysWhyNot) {
  const Config config = parse(
      "[camera]\nsource = \"libcamera:7\"\n"
      "[[tags]]\nid = 0\nsize_m = 0.1\nposition_m = [0,0,0]\nrpy_deg = [0,0,0]\n");
  CameraFactoryOptions o;
  std::string error;
  CameraHandle h = makeCamera(config, o, error);
#ifdef TAGTRUTH_HAVE_LIBCAMERA
  ASSERT_TRUE(h.camera) << error;
  EXPECT_NE(h.description.find("libcamera camera 7"), std::string::npos) << h.description;
  // No camera 7 on a machine without cameras: a clear error, no crash.
  EXPECT_NE(h.camera->start(), hal::Status::kOk);
  EXPECT_NE(std::string(h.camera->lastError()).find("no camera 7"), std::string::npos)
      << h.camera->lastError();
#else
  EXPECT_FALSE(h.camera);
  EXPECT_NE(error.find("built without libcamera-dev"), std::string::npos) << error;
#endif
}

}  // namespace
}  // namespace tagtruth::firmware
