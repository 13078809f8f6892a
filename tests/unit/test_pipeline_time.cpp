// The frame's time in the loop: [camera] time_offset_s is added to every frame's time (the
// filter's and the CSV's), on real files through the replay camera.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "config.hpp"
#include "pipeline.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"

namespace tagtruth::firmware {
namespace {

namespace fs = std::filesystem;

// Three blank 64x48 PGM frames with their timestamps.
fs::path makeRecording(const std::vector<double>& times) {
  const fs::path dir = fs::temp_directory_path() / ("tagtruth_time_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream ts(dir / "timestamps.csv");
  ts << "frame,t_s\n";
  for (std::size_t i = 0; i < times.size(); ++i) {
    const std::string name = "f" + std::to_string(i) + ".pgm";
    std::ofstream img(dir / name, std::ios::binary);
    img << "P5\n64 48\n255\n" << std::string(64 * 48, '\x80');
    char line[64];
    std::snprintf(line, sizeof(line), "%s,%.6f\n", name.c_str(), times[i]);
    ts << line;
  }
  return dir;
}

std::vector<double> csvTimes(const fs::path& csv) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);  // header
  std::vector<double> t;
  while (std::getline(in, line)) t.push_back(std::stod(line.substr(line.find(',') + 1)));
  return t;
}

std::vector<double> replayTimes(const fs::path& dir, double offset_s) {
  const std::string text = "[camera]\nwidth = 64\nheight = 48\ntime_offset_s = " +
                           std::to_string(offset_s) +
                           "\n[[tags]]\nid = 0\nsize_m = 0.1\nposition_m = [0, 0, 0]\n"
                           "rpy_deg = [180, 0, 0]\n[calibration]\ncamera_frame = true\n";
  Config config;
  std::string error;
  EXPECT_TRUE(parseConfig(text, "t.toml", config, error)) << error;
  RunSetup setup;
  setup.realtime = false;
  setup.replay_directory = dir.string();
  setup.camera_frame = true;
  setup.csv_path = (dir / "out.csv").string();
  PipelineParts parts;
  std::string banner;
  EXPECT_TRUE(makePipelineParts(config, setup, parts, banner, error)) << error;
  platform::SystemClock clock;
  std::unique_ptr<Pipeline> p = Pipeline::create(std::move(parts), clock, error);
  EXPECT_NE(p, nullptr) << error;
  if (!p) return {};
  EXPECT_TRUE(p->run(nullptr, 0, nullptr, 0.0, error)) << error;
  p->csv().close();
  return csvTimes(dir / "out.csv");
}

TEST(PipelineTime, TimeOffsetIsAddedToEveryFramesTime) {
  const fs::path dir = makeRecording({1.0, 1.04, 1.07});
  const std::vector<double> plain = replayTimes(dir, 0.0);
  const std::vector<double> shifted = replayTimes(dir, -0.0125);
  ASSERT_EQ(plain.size(), 3u);
  ASSERT_EQ(shifted.size(), 3u);
  EXPECT_NEAR(plain[0], 1.0, 1e-6);
  EXPECT_NEAR(plain[2], 1.07, 1e-6);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(shifted[i] - plain[i], -0.0125, 1e-6);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace tagtruth::firmware
