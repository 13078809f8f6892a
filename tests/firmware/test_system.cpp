// The composition root (app/system.hpp): it builds the camera each [camera] source names
// ([camera] threaded wraps it in a capture thread for `run`, never for replay), says
// clearly why when it cannot, hands `calibrate` the simulator's plate, and builds the
// loop's parts with the one intrinsics precedence.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "app/system.hpp"
#include "calibration/calibration_store_access.hpp"
#include "config/config.hpp"
#include "tagtruth/core/storage/calibration_record.hpp"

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

TEST(SystemCamera, ThreadedSimDeliversEveryFrameThroughTheCaptureThread) {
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

TEST(SystemCamera, SimIsNotThreadedByDefaultAndReplayNever) {
  std::string error;
  CameraFactoryOptions run;
  run.realtime = true;
  run.max_frames = 1;
  CameraHandle plain = makeCamera(parse("[camera]\nsource = \"sim\"\n"), run, error);
  ASSERT_TRUE(plain.camera) << error;
  EXPECT_EQ(plain.description.find("own thread"), std::string::npos) << plain.description;
  EXPECT_TRUE(plain.seat_calibration_plate) << "the simulator can seat the plate";

  CameraFactoryOptions replay;  // what `tagtruth replay` and `calibrate` pass
  replay.realtime = false;
  replay.max_frames = 1;
  CameraHandle h =
      makeCamera(parse("[camera]\nsource = \"sim\"\nthreaded = true\n"), replay, error);
  ASSERT_TRUE(h.camera) << error;
  EXPECT_EQ(h.description.find("own thread"), std::string::npos) << h.description;
}

TEST(SystemCamera, V4l2IsThreadedByDefaultAndCarriesTheFormat) {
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

TEST(SystemCamera, LibcameraBuildsOrSaysWhyNot) {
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

// A folder with `count` grey PGM images of w x h, removed at the end of the test.
class TempFolder {
 public:
  TempFolder() {
    path_ =
        (std::filesystem::temp_directory_path() /
         ("tagtruth-system-test-" + std::to_string(::getpid()) + "-" + std::to_string(counter_++)))
            .string();
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempFolder() { std::filesystem::remove_all(path_); }
  TempFolder(const TempFolder&) = delete;
  TempFolder& operator=(const TempFolder&) = delete;
  const std::string& path() const { return path_; }
  void writeImages(int count, int w, int h) const {
    for (int i = 0; i < count; ++i) {
      char name[64];
      std::snprintf(name, sizeof(name), "/frame_%08d.pgm", i);
      std::ofstream f(path_ + name, std::ios::binary);
      f << "P5\n" << w << " " << h << "\n255\n";
      f << std::string(static_cast<std::size_t>(w * h), static_cast<char>(40 + i));
    }
  }

 private:
  static inline int counter_ = 0;
  std::string path_;
};

const char* kOneTag = "[[tags]]\nid = 0\nsize_m = 0.1\nposition_m = [0,0,0]\nrpy_deg = [0,0,0]\n";

TEST(SystemCamera, ReplaySourceReplaysTheFolderInOrder) {
  TempFolder dir;
  dir.writeImages(3, 32, 24);
  const Config config =
      parse("[camera]\nsource = \"replay:" + dir.path() + "\"\n" + std::string(kOneTag));
  std::string error;
  CameraHandle h = makeCamera(config, CameraFactoryOptions{}, error);
  ASSERT_TRUE(h.camera) << error;
  EXPECT_FALSE(h.seat_calibration_plate) << "only the simulator has a plate to move";
  EXPECT_NE(h.description.find("replay of " + dir.path() + " (3 files, 32x24"), std::string::npos)
      << h.description;
  EXPECT_EQ(h.description.find("own thread"), std::string::npos) << h.description;
  ASSERT_EQ(h.camera->start(), hal::Status::kOk) << h.camera->lastError();
  for (int i = 0; i < 3; ++i) {
    hal::Frame f{};
    ASSERT_EQ(h.camera->acquire(f, 1000), hal::Status::kOk) << i;
    EXPECT_EQ(f.width, 32);
    EXPECT_EQ(f.pixels[0], 40 + i) << "frame " << i << " is the folder's image " << i;
    h.camera->release(f);
  }
  hal::Frame f{};
  EXPECT_EQ(h.camera->acquire(f, 1000), hal::Status::kEndOfStream);
}

TEST(SystemCamera, ReplayDirectoryOverridesTheConfiguredSource) {
  TempFolder dir;
  dir.writeImages(2, 16, 16);
  CameraFactoryOptions o;  // `tagtruth replay DIR` of a recording made with the simulator
  o.realtime = false;
  o.replay_directory = dir.path();
  std::string error;
  // The recording's sim intrinsics are 1280x720: the 16x16 images are skipped, not used
  // with the wrong intrinsics.
  CameraHandle h = makeCamera(parse("[camera]\nsource = \"sim\"\n"), o, error);
  ASSERT_TRUE(h.camera) << error;
  EXPECT_FALSE(h.seat_calibration_plate) << "a replay, not the simulator";
  EXPECT_NE(h.description.find("replay of " + dir.path()), std::string::npos) << h.description;
}

TEST(SystemCamera, AMissingReplayFolderIsAClearError) {
  const Config config =
      parse("[camera]\nsource = \"replay:/tmp/tagtruth-no-such-folder\"\n" + std::string(kOneTag));
  std::string error;
  CameraHandle h = makeCamera(config, CameraFactoryOptions{}, error);
  EXPECT_FALSE(h.camera);
  EXPECT_EQ(error, "replay: folder '/tmp/tagtruth-no-such-folder' does not exist");
}

TEST(SystemCamera, AnUnknownPixelFormatIsRefusedByName) {
  // The parser refuses it first (with file and line); a config built in code still gets
  // a clear message instead of a camera in some other format.
  Config config = parse("[camera]\nsource = \"v4l2:/dev/video0\"\n" + std::string(kOneTag));
  config.camera.pixel_format = "RGB3";
  std::string error;
  CameraHandle h = makeCamera(config, CameraFactoryOptions{}, error);
  EXPECT_FALSE(h.camera);
  EXPECT_EQ(error, "[camera] pixel_format \"RGB3\" is not known");
}

TEST(SystemCamera, SimDescribesThePresetAndItsPacing) {
  std::string error;
  CameraFactoryOptions o;
  o.realtime = false;
  CameraHandle h = makeCamera(parse("[camera]\nsource = \"sim\"\npreset = \"hard\"\n"), o, error);
  ASSERT_TRUE(h.camera) << error;
  EXPECT_NE(h.description.find("simulated testbed (preset \"hard\""), std::string::npos)
      << h.description;
  EXPECT_NE(h.description.find("as fast as possible"), std::string::npos) << h.description;
}

// What `tagtruth calibrate` needs from the simulator: seating the plate changes what the
// camera sees, and each slot is a different view.
TEST(SystemCamera, SeatingTheCalibrationPlateChangesTheSimulatedImage) {
  CameraFactoryOptions o;
  o.realtime = false;
  std::string error;
  CameraHandle h = makeCamera(parse("[camera]\nsource = \"sim\"\n"), o, error);
  ASSERT_TRUE(h.camera) << error;
  ASSERT_TRUE(h.seat_calibration_plate);
  ASSERT_EQ(h.camera->start(), hal::Status::kOk) << h.camera->lastError();
  auto grab = [&] {
    hal::Frame f{};
    EXPECT_EQ(h.camera->acquire(f, 1000), hal::Status::kOk);
    std::vector<std::uint8_t> image(f.pixels,
                                    f.pixels + static_cast<std::size_t>(f.stride) * f.height);
    h.camera->release(f);
    return image;
  };
  const std::vector<std::uint8_t> testbed = grab();
  h.seat_calibration_plate(0);
  const std::vector<std::uint8_t> slot0 = grab();
  h.seat_calibration_plate(3);
  const std::vector<std::uint8_t> slot3 = grab();
  EXPECT_NE(slot0, testbed);
  EXPECT_NE(slot3, slot0);
  h.camera->stop();
}

// The loop's parts take the intrinsics through chooseIntrinsics: a camera without fx, fy,
// cx, cy in [camera] uses the calibration store's record; [camera] values beat it.
class StoreFixture : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_.writeImages(2, 64, 48);
    store_ = dir_.path() + "/store.img";
    core::CalibrationRecord r;
    r.has_extrinsics = true;
    r.R_IC = core::Mat3::Identity();
    r.has_intrinsics = true;
    r.intrinsics.width = 64;
    r.intrinsics.height = 48;
    r.intrinsics.fx = r.intrinsics.fy = 777.0;
    r.intrinsics.cx = 31.5;
    r.intrinsics.cy = 23.5;
    std::string message;
    ASSERT_TRUE(writeCalibrationRecord(store_, r, message)) << message;
  }
  std::string config(const std::string& camera_extra) const {
    return "[camera]\nsource = \"replay:" + dir_.path() + "\"\nwidth = 64\nheight = 48\n" +
           camera_extra + "[calibration]\nstore = \"" + store_ + "\"\n" + kOneTag;
  }
  TempFolder dir_;
  std::string store_;
};

TEST_F(StoreFixture, PipelinePartsTakeTheStoredIntrinsicsWhenTheConfigHasNone) {
  RunSetup setup;
  setup.realtime = false;
  PipelineParts parts;
  std::string banner, error;
  ASSERT_TRUE(makePipelineParts(parse(config("")), setup, parts, banner, error)) << error;
  EXPECT_EQ(parts.intrinsics.fx, 777.0);
  EXPECT_EQ(parts.description.intrinsics_origin, "the stored calibration record");
  EXPECT_NE(banner.find("fx 777.0"), std::string::npos) << banner;
}

TEST_F(StoreFixture, PipelinePartsPreferCompleteConfigValuesOverTheStore) {
  RunSetup setup;
  setup.realtime = false;
  PipelineParts parts;
  std::string banner, error;
  ASSERT_TRUE(makePipelineParts(parse(config("fx = 500\nfy = 501\ncx = 30\ncy = 20\n")), setup,
                                parts, banner, error))
      << error;
  EXPECT_EQ(parts.intrinsics.fx, 500.0);
  EXPECT_EQ(parts.intrinsics.cy, 20.0);
  EXPECT_EQ(parts.description.intrinsics_origin, "the configuration");
}

TEST(System, OwnsARunningClock) {
  const Config config = defaultConfig();
  System system(config);
  const std::int64_t a = system.clock().monotonicNs();
  const std::int64_t b = system.clock().monotonicNs();
  EXPECT_GT(a, 0);
  EXPECT_GE(b, a);
  EXPECT_GT(system.clock().wallNs(), 1'600'000'000LL * 1'000'000'000LL) << "after 2020";
}

TEST(System, SimulatorPlacementAndIntrinsicsOnlyForTheSimulator) {
  EXPECT_TRUE(simulatorCameraPlacement(parse("[camera]\nsource = \"sim\"\n")));
  EXPECT_TRUE(simulatorIntrinsics(parse("[camera]\nsource = \"sim\"\n")));
  const Config v4l2 = parse("[camera]\nsource = \"v4l2:/dev/video0\"\n" + std::string(kOneTag));
  EXPECT_FALSE(simulatorCameraPlacement(v4l2));
  EXPECT_FALSE(simulatorIntrinsics(v4l2));
}

}  // namespace
}  // namespace tagtruth::firmware
