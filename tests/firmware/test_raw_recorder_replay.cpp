// A raw recording, made by the recorder observing the real loop on
// the simulated testbed, replays through the replay camera to the same CSV as the live
// run (same frames, same times, same filtered attitude within floating-point tolerance).
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "app/system.hpp"
#include "config/config.hpp"
#include "liveview/live_observer.hpp"
#include "loop/pipeline.hpp"
#include "recording/raw_recorder.hpp"
#include "report/csv_log_reader.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "temp_dir.hpp"

namespace tagtruth::firmware {
namespace {

using tagtruth::testing::TempDir;

bool runPipeline(const Config& config, const RunSetup& setup, std::uint64_t frames,
                 FrameObserver* observer, std::string& error) {
  PipelineParts parts;
  std::string banner;
  if (!makePipelineParts(config, setup, parts, banner, error)) return false;
  platform::SystemClock clock;
  std::unique_ptr<Pipeline> p = Pipeline::create(std::move(parts), clock, error);
  if (!p) return false;
  if (observer != nullptr) p->addObserver(observer);
  const bool ok = p->run(nullptr, frames, nullptr, 0.0, error);
  p->csv().close();
  return ok;
}

TEST(RawRecorderReplay, ReplayOfARecordingGivesTheLiveCsv) {
  TempDir dir;
  const std::string rec_dir = dir / "rec";
  constexpr std::uint64_t kFrames = 30;
  std::string error;

  // Live: the built-in simulated testbed, not paced, recorded by the observer.
  RawRecorder recorder(1920, 1200, static_cast<int>(kFrames) + 4);  // room for all: no drops
  ASSERT_TRUE(recorder.start(rec_dir, "", error)) << error;
  RawRecordObserver observer(recorder);
  RunSetup live;
  live.realtime = false;
  live.csv_path = dir / "live.csv";
  ASSERT_TRUE(runPipeline(defaultConfig(), live, kFrames, &observer, error)) << error;
  EXPECT_EQ(recorder.stop(), kFrames);
  EXPECT_EQ(recorder.status().dropped, 0u);

  // Replay: the recorded folder with the configuration it carries.
  Config config;
  ASSERT_TRUE(loadConfig(rec_dir + "/config.toml", config, error)) << error;
  RunSetup replay;
  replay.realtime = false;
  replay.replay_directory = rec_dir;
  replay.csv_path = dir / "replay.csv";
  replay.camera_frame = config.calibration.camera_frame;
  ASSERT_TRUE(runPipeline(config, replay, 0, nullptr, error)) << error;

  FlightLog a, b;
  ASSERT_TRUE(readFlightLog(live.csv_path, a, error)) << error;
  ASSERT_TRUE(readFlightLog(replay.csv_path, b, error)) << error;
  ASSERT_EQ(a.rows.size(), kFrames);
  ASSERT_EQ(b.rows.size(), a.rows.size());
  int measured = 0;
  for (std::size_t i = 0; i < a.rows.size(); ++i) {
    const LogRow& x = a.rows[i];
    const LogRow& y = b.rows[i];
    SCOPED_TRACE("row " + std::to_string(i));
    EXPECT_NEAR(x.t_s, y.t_s, 1e-6);
    EXPECT_EQ(x.has_measurement, y.has_measurement);
    EXPECT_EQ(x.outlier, y.outlier);
    EXPECT_EQ(x.tags, y.tags);
    measured += x.has_measurement ? 1 : 0;
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(x.attitude_deg[k], y.attitude_deg[k], 1e-6);
      EXPECT_NEAR(x.body_rates_dps[k], y.body_rates_dps[k], 1e-5);
      EXPECT_NEAR(x.sigma_deg[k], y.sigma_deg[k], 1e-6);
      if (x.has_measurement && y.has_measurement) {
        EXPECT_NEAR(x.measured_deg[k], y.measured_deg[k], 1e-6);
      }
    }
  }
  EXPECT_GT(measured, static_cast<int>(kFrames) / 2);  // the run saw its tags
}

}  // namespace
}  // namespace tagtruth::firmware
