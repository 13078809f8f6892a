// Per-stage latency statistics of the loop and the loop listener: the
// whole pipeline runs on the simulated camera, every processed frame is counted in every
// stage, the percentiles are ordered, the periodic report names every stage, and the
// listener hears about every step. No wall-clock thresholds: only counts and ordering.
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <map>
#include <string>

#include "app/system.hpp"
#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "stream_text.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"

namespace tagtruth::firmware {
namespace {

using testing::readAll;

class CountingListener final : public LoopListener {
 public:
  void onStep(StepResult result, std::int64_t now_ns) override {
    ++calls;
    ++by_result[static_cast<int>(result)];
    if (now_ns < last_now_ns) ++clock_went_back;
    last_now_ns = now_ns;
    last_result = result;
  }
  int count(StepResult r) const {
    const auto it = by_result.find(static_cast<int>(r));
    return it == by_result.end() ? 0 : it->second;
  }
  int calls = 0;
  std::map<int, int> by_result;
  std::int64_t last_now_ns = 0;
  int clock_went_back = 0;
  StepResult last_result = StepResult::kError;
};

std::unique_ptr<Pipeline> makeLoop(bool realtime, std::uint64_t max_frames,
                                   const hal::Clock& clock) {
  Config config = defaultConfig();
  RunSetup setup;
  setup.realtime = realtime;
  setup.max_frames = max_frames;
  PipelineParts parts;
  std::string banner, error;
  if (!makePipelineParts(config, setup, parts, banner, error)) {
    ADD_FAILURE() << error;
    return nullptr;
  }
  std::unique_ptr<Pipeline> p = Pipeline::create(std::move(parts), clock, error);
  if (!p) ADD_FAILURE() << error;
  return p;
}

struct ParsedLine {
  unsigned long long n = 0;
  double p50 = -1, p99 = -1, max = -1;
};

// Parses the "latency NAME n N  p50 A  p99 B  max C ms" lines; counts how many there were.
std::map<std::string, ParsedLine> parseLatency(const std::string& text, int& lines) {
  std::map<std::string, ParsedLine> out;
  lines = 0;
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    const std::string line = text.substr(pos, end - pos);
    pos = end + 1;
    if (line.rfind("latency ", 0) != 0) continue;
    char name[32] = "";
    ParsedLine p;
    char unit[8] = "";
    if (std::sscanf(line.c_str(), "latency %31s n %llu p50 %lf p99 %lf max %lf %7s", name, &p.n,
                    &p.p50, &p.p99, &p.max, unit) == 6 &&
        std::string(unit) == "ms") {
      out[name] = p;
      ++lines;
    } else {
      ADD_FAILURE() << "unparsable latency line: " << line;
    }
  }
  return out;
}

constexpr std::array<LatencyStage, kLatencyStageCount> kStages = {
    LatencyStage::kCapture, LatencyStage::kDetect, LatencyStage::kPose,
    LatencyStage::kFilter,  LatencyStage::kSend,   LatencyStage::kTotal};

TEST(PipelineLatency, EveryStageCountsEveryFrameOfARealTimeRun) {
  platform::SystemClock clock;
  std::unique_ptr<Pipeline> p = makeLoop(true, 0, clock);
  ASSERT_TRUE(p);
  CountingListener listener;
  p->setLoopListener(&listener);
  p->setLatencyReportPeriod(1e-6);  // a report after every step
  std::FILE* readout = std::tmpfile();
  ASSERT_NE(readout, nullptr);
  std::string error;
  constexpr std::uint64_t kFrames = 12;
  ASSERT_TRUE(p->run(nullptr, kFrames, readout, 0.0, error)) << error;

  const PipelineStats& st = p->stats();
  ASSERT_EQ(st.frames, kFrames);
  const StageLatency& lat = p->latency();
  for (LatencyStage s : kStages) {
    const core::LatencyHistogram& h = lat[s];
    SCOPED_TRACE(latencyStageName(s));
    EXPECT_EQ(h.count(), st.frames) << "the real-time simulator stamps frames on the loop clock";
    EXPECT_LE(h.minNs(), h.percentileNs(0.50));
    EXPECT_LE(h.percentileNs(0.50), h.percentileNs(0.99));
    EXPECT_LE(h.percentileNs(0.99), h.maxNs());
  }
  EXPECT_GT(lat[LatencyStage::kDetect].minNs(), 0) << "AprilTag on 1280x720 takes time";
  // Frame by frame, total = capture + the processing stages: so it bounds each of them.
  EXPECT_GE(lat[LatencyStage::kTotal].minNs(), lat[LatencyStage::kCapture].minNs());
  EXPECT_GE(lat[LatencyStage::kTotal].maxNs(), lat[LatencyStage::kCapture].maxNs());
  EXPECT_GE(lat[LatencyStage::kTotal].maxNs(), lat[LatencyStage::kDetect].maxNs());
  EXPECT_GE(lat[LatencyStage::kTotal].minNs(), lat[LatencyStage::kDetect].minNs());

  // One listener call per step, whatever the step gave.
  EXPECT_EQ(listener.count(StepResult::kFrame), static_cast<int>(st.frames));
  EXPECT_EQ(listener.count(StepResult::kTimeout), static_cast<int>(st.timeouts));
  EXPECT_EQ(listener.count(StepResult::kSkipped), static_cast<int>(st.skipped));
  EXPECT_EQ(listener.count(StepResult::kDeviceLost), static_cast<int>(st.device_lost));
  EXPECT_EQ(listener.calls,
            listener.count(StepResult::kFrame) + listener.count(StepResult::kTimeout) +
                listener.count(StepResult::kSkipped) + listener.count(StepResult::kDeviceLost));
  EXPECT_EQ(listener.clock_went_back, 0);
  EXPECT_GE(listener.last_now_ns, p->lastSample().capture_time_ns);

  // The periodic report went to the readout stream: whole blocks naming every stage.
  int lines = 0;
  const std::string text = readAll(readout);
  std::fclose(readout);
  const std::map<std::string, ParsedLine> periodic = parseLatency(text, lines);
  EXPECT_GE(lines, kLatencyStageCount) << text;
  EXPECT_EQ(lines % kLatencyStageCount, 0) << text;
  for (LatencyStage s : kStages) EXPECT_EQ(periodic.count(latencyStageName(s)), 1u) << text;

  // printLatency: one line per stage with the histogram's figures.
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  p->printLatency(out);
  const std::string report = readAll(out);
  std::fclose(out);
  std::printf("%s", report.c_str());  // the figures, for the test log
  const std::map<std::string, ParsedLine> parsed = parseLatency(report, lines);
  EXPECT_EQ(lines, kLatencyStageCount) << report;
  for (LatencyStage s : kStages) {
    const auto it = parsed.find(latencyStageName(s));
    ASSERT_NE(it, parsed.end()) << latencyStageName(s) << " missing in\n" << report;
    const core::LatencyHistogram& h = lat[s];
    EXPECT_EQ(it->second.n, h.count());
    EXPECT_NEAR(it->second.p50, static_cast<double>(h.percentileNs(0.50)) * 1e-6, 0.0006);
    EXPECT_NEAR(it->second.p99, static_cast<double>(h.percentileNs(0.99)) * 1e-6, 0.0006);
    EXPECT_NEAR(it->second.max, static_cast<double>(h.maxNs()) * 1e-6, 0.0006);
    EXPECT_LE(it->second.p50, it->second.p99);
    EXPECT_LE(it->second.p99, it->second.max);
  }
  // The final periodic block is the state at the end: printLatency's figures.
  EXPECT_EQ(periodic.at("detect").n, parsed.at("detect").n);
}

// The simulator not in real time has its own time base (frame k at k/fps): capture and
// total are left out rather than reported as nonsense; the processing stages still count
// every frame. With the report period 0 nothing is printed; the end of the stream reaches
// the listener too.
TEST(PipelineLatency, ASourceWithItsOwnTimeBaseHasNoCaptureAgeAndPeriodZeroPrintsNothing) {
  platform::SystemClock clock;
  constexpr std::uint64_t kFrames = 8;
  std::unique_ptr<Pipeline> p = makeLoop(false, kFrames, clock);
  ASSERT_TRUE(p);
  CountingListener listener;
  p->setLoopListener(&listener);
  p->setLatencyReportPeriod(0.0);
  std::FILE* readout = std::tmpfile();
  ASSERT_NE(readout, nullptr);
  std::string error;
  ASSERT_TRUE(p->run(nullptr, 0, readout, 0.0, error)) << error;
  const std::string text = readAll(readout);
  std::fclose(readout);
  EXPECT_EQ(text.find("latency"), std::string::npos) << text;

  ASSERT_EQ(p->stats().frames, kFrames);
  const StageLatency& lat = p->latency();
  EXPECT_EQ(lat[LatencyStage::kCapture].count(), 0u);
  EXPECT_EQ(lat[LatencyStage::kTotal].count(), 0u);
  for (LatencyStage s :
       {LatencyStage::kDetect, LatencyStage::kPose, LatencyStage::kFilter, LatencyStage::kSend})
    EXPECT_EQ(lat[s].count(), kFrames) << latencyStageName(s);
  EXPECT_EQ(listener.count(StepResult::kFrame), static_cast<int>(kFrames));
  EXPECT_EQ(listener.count(StepResult::kEndOfStream), 1);
  EXPECT_EQ(listener.last_result, StepResult::kEndOfStream);

  // printLatency still names every stage, with n 0 where nothing was recorded.
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  p->printLatency(out);
  const std::string report = readAll(out);
  std::fclose(out);
  int lines = 0;
  const std::map<std::string, ParsedLine> parsed = parseLatency(report, lines);
  EXPECT_EQ(lines, kLatencyStageCount) << report;
  ASSERT_EQ(parsed.count("capture"), 1u) << report;
  EXPECT_EQ(parsed.at("capture").n, 0u);
  EXPECT_EQ(parsed.at("detect").n, kFrames);
}

}  // namespace
}  // namespace tagtruth::firmware
