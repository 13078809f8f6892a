// The run metadata beside every CSV log, LOG.csv.json (docs/csv-log.md "The run metadata"): what
// produced the log (software version, configuration as parsed without secrets, the
// calibration, intrinsics, tag layout, camera), when (start and stop UTC), the counts, the
// air bearing's pivot as the run left it, how replay smoothed (and the time offset it
// estimated against a rate log), and the state of the box's
// clock (adjtimex at start and stop, the loop clock's mapping
// to UTC and any step it saw, timebase/wall_clock_mapping.hpp).
//
// Written when the run starts and written again when it stops, each time to a temporary
// file renamed over the old one, so a run killed with SIGKILL leaves the start version
// (state "running"), never a torn file.
#pragma once

#include <cstdint>
#include <string>

#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "tagtruth/hal/clock.hpp"

namespace tagtruth::firmware {

inline constexpr int kRunMetadataVersion = 1;

// The metadata file's path for a CSV log: LOG.csv -> LOG.csv.json.
[[nodiscard]] std::string runMetadataPath(const std::string& csv_path);

class RunMetadata {
 public:
  // command: "run" or "replay". The parts' description, intrinsics, layout and R_IC are
  // copied (call before Pipeline::create moves them).
  RunMetadata(const std::string& command, const std::string& csv_path, const Config& config,
              const PipelineParts& parts);

  // The start version: counts 0, stop fields null, state "running".
  [[nodiscard]] bool writeStart(const Pipeline& pipeline, const hal::Clock& clock,
                                std::string& error);
  // The stop version: counts, stop UTC, the clock at stop, state "stopped".
  [[nodiscard]] bool writeStop(const Pipeline& pipeline, const hal::Clock& clock,
                               std::uint64_t csv_rows, std::string& error);

  // How replay --smooth made the smoothed columns (written from then on; empty: no
  // smoothing, null in the file).
  void setSmoothing(const std::string& how) { smoothing_ = how; }
  // replay --estimate-time-offset: the estimate against the rate log (null in the file
  // until set; offset and sigma null when it failed, with its reason).
  struct TimeOffset {
    std::string rate_log;
    bool ok = false;
    std::string error;
    double offset_s = 0.0, sigma_s = 0.0;
    std::size_t frames = 0;
    double time_offset_s = 0.0;  // what [camera] time_offset_s would be
    bool halves = false;         // each half of the run estimated alone
    double halves_s[2] = {0.0, 0.0};
    double halves_apart_sigma = 0.0;
  };
  void setTimeOffset(const TimeOffset& t) {
    time_offset_ = t;
    has_time_offset_ = true;
  }

  [[nodiscard]] const std::string& path() const { return path_; }
  // The document as last written.
  [[nodiscard]] const std::string& text() const { return text_; }

 private:
  [[nodiscard]] bool write(const Pipeline& pipeline, const hal::Clock& clock, bool stopped,
                           std::uint64_t csv_rows, std::string& error);

  std::string command_, csv_path_, path_, text_, smoothing_;
  TimeOffset time_offset_;
  bool has_time_offset_ = false;
  Config config_;
  RunDescription description_;
  core::CameraIntrinsics intrinsics_;
  core::TagLayout layout_;
  core::Mat3 R_IC_ = core::Mat3::Identity();
  bool calibrated_ = false;
  std::int64_t start_wall_ns_ = 0;
  hal::ClockSyncState start_sync_;
  std::int64_t start_offset_ns_ = 0;
};

}  // namespace tagtruth::firmware
