// The frame's time in the loop: [camera] time_offset_s is added to every frame's time (the
// filter's and the CSV's), on real files through the replay camera.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "app/system.hpp"
#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "smoothing/run_smoother.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"

namespace tagtruth::firmware {
namespace {

namespace fs = std::filesystem;

// Blank 64x48 PGM frames with their timestamps (and utc_s = kUtcBase + t_s when utc).
constexpr double kUtcBase = 1.8e9;
fs::path makeRecording(const std::vector<double>& times, bool utc = false) {
  const fs::path dir = fs::temp_directory_path() / ("tagtruth_time_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream ts(dir / "timestamps.csv");
  ts << (utc ? "frame,t_s,utc_s\n" : "frame,t_s\n");
  for (std::size_t i = 0; i < times.size(); ++i) {
    const std::string name = "f" + std::to_string(i) + ".pgm";
    std::ofstream img(dir / name, std::ios::binary);
    img << "P5\n64 48\n255\n" << std::string(64 * 48, '\x80');
    char line[64];
    if (utc)
      std::snprintf(line, sizeof(line), "%s,%.6f,%.6f\n", name.c_str(), times[i],
                    kUtcBase + times[i]);
    else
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

// The CSV's times of a replay; recorded: the times replay --smooth keeps for its CSV.
std::vector<double> replayTimes(const fs::path& dir, double offset_s,
                                std::vector<RecordedFrame>* recorded = nullptr) {
  const std::string text =
      "[camera]\nwidth = 64\nheight = 48\ntime_offset_s = " + std::to_string(offset_s) +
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
  RunRecorder recorder;
  p->addObserver(&recorder);
  EXPECT_TRUE(p->run(nullptr, 0, nullptr, 0.0, error)) << error;
  p->csv().close();
  if (recorded != nullptr) *recorded = recorder.frames();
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

// replay --smooth writes its CSV from the frames it recorded: their times carry the offset
// as the loop's own rows do (they once kept the bare capture times).
TEST(PipelineTime, TheSmoothedLogsTimesCarryTheOffsetToo) {
  const fs::path dir = makeRecording({1.0, 1.04, 1.07});
  std::vector<RecordedFrame> recorded;
  const std::vector<double> csv = replayTimes(dir, 0.25, &recorded);
  ASSERT_EQ(csv.size(), 3u);
  ASSERT_EQ(recorded.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(recorded[i].t_s, csv[i], 1e-9);
    EXPECT_TRUE(std::isnan(recorded[i].utc_s)) << "the recording has no utc_s";
  }
  EXPECT_NEAR(recorded[0].t_s, 1.25, 1e-9);
  fs::remove_all(dir);

  const fs::path with_utc = makeRecording({1.0, 1.04, 1.07}, true);
  replayTimes(with_utc, 0.25, &recorded);
  ASSERT_EQ(recorded.size(), 3u);
  EXPECT_NEAR(recorded[0].utc_s, kUtcBase + 1.25, 1e-6);
  EXPECT_NEAR(recorded[2].utc_s, kUtcBase + 1.32, 1e-6);
  fs::remove_all(with_utc);
}

// A clock the test moves: realtime = monotonic + offset, both set by hand.
class SteppedClock final : public hal::Clock {
 public:
  std::int64_t mono = 1'000'000'000;
  std::int64_t offset = 1'797'400'000'000'000'000;
  [[nodiscard]] std::int64_t monotonicNs() const override { return mono; }
  [[nodiscard]] std::int64_t wallNs() const override { return mono + offset; }
};

// A replay of the one-tag recording in dir whose frames' times are taken as the loop
// clock's, as a live camera's are, started on clock with its log on log (csv_path: the CSV,
// "" for none). replay_on_loop_clock: what the replay itself said before that. Null (and
// error) when it cannot be made.
std::unique_ptr<Pipeline> startOnLoopClock(const fs::path& dir, const std::string& csv_path,
                                           SteppedClock& clock, std::FILE* log,
                                           bool& replay_on_loop_clock, std::string& error) {
  const std::string text =
      "[camera]\nwidth = 64\nheight = 48\n[[tags]]\nid = 0\nsize_m = 0.1\n"
      "position_m = [0, 0, 0]\nrpy_deg = [180, 0, 0]\n[calibration]\n"
      "camera_frame = true\n";
  Config config;
  if (!parseConfig(text, "t.toml", config, error)) return nullptr;
  RunSetup setup;
  setup.realtime = false;
  setup.replay_directory = dir.string();
  setup.camera_frame = true;
  setup.csv_path = csv_path;
  PipelineParts parts;
  std::string banner;
  if (!makePipelineParts(config, setup, parts, banner, error)) return nullptr;
  replay_on_loop_clock = parts.capture_on_loop_clock;
  parts.capture_on_loop_clock = true;  // stand in for a live camera
  std::unique_ptr<Pipeline> p = Pipeline::create(std::move(parts), clock, error);
  if (!p) return nullptr;
  p->setLog(log);
  if (!p->start(error)) return nullptr;
  return p;
}

// The frames' times taken as the loop clock's (as a live camera's are): utc_s = t_s + the
// run's mapping; a 20 ms step of the realtime clock half way is reported and recorded,
// and the rows after it keep the start mapping.
TEST(PipelineTime, UtcFollowsTheLoopClocksMappingAndAStepIsReportedNotApplied) {
  const fs::path dir = makeRecording({1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0});
  SteppedClock clock;
  std::FILE* log = std::tmpfile();
  bool replay_on_loop_clock = true;
  std::string error;
  std::unique_ptr<Pipeline> p =
      startOnLoopClock(dir, (dir / "utc.csv").string(), clock, log, replay_on_loop_clock, error);
  EXPECT_FALSE(replay_on_loop_clock) << "a replay is not on the loop clock";
  ASSERT_NE(p, nullptr) << error;
  const std::int64_t start_offset = clock.offset;
  for (int k = 0; k < 7; ++k) {
    clock.mono += 500'000'000;
    if (k == 4) clock.offset += 20'000'000;  // NTP steps the realtime clock
    ASSERT_EQ(p->step(0), StepResult::kFrame);
  }
  p->stop();
  p->csv().close();
  EXPECT_EQ(p->wallClock().stepCount(), 1u);
  EXPECT_NEAR(static_cast<double>(p->wallClock().step(0).step_ns), 20e6, 1.0);
  EXPECT_EQ(p->wallClock().offsetNs(), start_offset);
  std::rewind(log);
  char buf[512] = "";
  const std::size_t n = std::fread(buf, 1, sizeof buf - 1, log);
  buf[n] = '\0';
  std::fclose(log);
  EXPECT_NE(std::string(buf).find("warning: the realtime clock stepped by +0.020000 s"),
            std::string::npos)
      << buf;
  std::ifstream in(dir / "utc.csv");
  std::string line;
  std::getline(in, line);
  ASSERT_EQ(line.rfind("frame,t_s,utc_s,", 0), 0u) << line;
  int rows = 0;
  while (std::getline(in, line)) {
    const std::size_t a = line.find(','), b = line.find(',', a + 1), c = line.find(',', b + 1);
    const double t = std::stod(line.substr(a + 1, b - a - 1));
    const double utc = std::stod(line.substr(b + 1, c - b - 1));
    EXPECT_NEAR(utc - t, static_cast<double>(start_offset) * 1e-9, 1e-6) << line;
    ++rows;
  }
  EXPECT_EQ(rows, 7);
  fs::remove_all(dir);
}

// A realtime clock that runs 0.5 % fast against the monotonic one (seen in a CI sandbox):
// every read is a step. The first kMaxRecordedSteps are printed, then one line says the
// rest are only counted; utc_s keeps the start mapping throughout.
TEST(PipelineTime, AClockThatKeepsSteppingIsReportedWithoutALineEverySecond) {
  std::vector<double> times;
  for (int k = 0; k < 60; ++k) times.push_back(1.0 + 0.5 * k);
  const fs::path dir = makeRecording(times);
  SteppedClock clock;
  std::FILE* log = std::tmpfile();
  bool replay_on_loop_clock = true;
  std::string error;
  std::unique_ptr<Pipeline> p =
      startOnLoopClock(dir, std::string(), clock, log, replay_on_loop_clock, error);
  ASSERT_NE(p, nullptr) << error;
  const std::int64_t start_offset = clock.offset;
  for (std::size_t k = 0; k < times.size(); ++k) {
    clock.mono += 500'000'000;
    clock.offset += 2'500'000;  // 5 ms a second
    ASSERT_EQ(p->step(0), StepResult::kFrame);
  }
  p->stop();
  const std::size_t steps = p->wallClock().stepCount();
  EXPECT_GT(steps, WallClockMapping::kMaxRecordedSteps + 5);
  EXPECT_EQ(p->wallClock().offsetNs(), start_offset);
  std::rewind(log);
  std::string printed;
  char buf[4096];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, log)) > 0;) printed.append(buf, n);
  std::fclose(log);
  std::size_t step_lines = 0;
  for (std::size_t at = 0;
       (at = printed.find("the realtime clock stepped by", at)) != std::string::npos; ++at)
    ++step_lines;
  EXPECT_EQ(step_lines, WallClockMapping::kMaxRecordedSteps) << printed;
  EXPECT_NE(printed.find("the realtime clock keeps stepping (17 steps"), std::string::npos)
      << printed;
  EXPECT_EQ(printed.find("keeps stepping", printed.find("keeps stepping") + 1), std::string::npos)
      << "said once";
  fs::remove_all(dir);
}

}  // namespace
}  // namespace tagtruth::firmware
