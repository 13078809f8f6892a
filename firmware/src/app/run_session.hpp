// `tagtruth run` once its options are parsed: builds the system (app/system.hpp) and the
// loop from the configuration, serves the live page, records, applies [realtime], talks
// to systemd, runs until the frame count, end of stream or a stop signal, and reports.
#pragma once

#include <cstdint>
#include <string>

#include "config/config.hpp"

namespace tagtruth::firmware {

struct RunSessionOptions {
  std::string config_path;    // empty: the built-in configuration
  std::string csv_path;       // --csv
  std::string record_dir;     // --record
  std::uint64_t frames = 0;   // --frames (0: until stopped)
  bool camera_frame = false;  // --camera-frame
};

// The exit code (kExitOk, kExitFailure).
[[nodiscard]] int runSession(const Config& config, const RunSessionOptions& options);

}  // namespace tagtruth::firmware
