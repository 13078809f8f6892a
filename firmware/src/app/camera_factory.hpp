// Builds the configured camera ([camera] source) at start-up: the composition root's
// only place that knows the concrete camera classes.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "config/config.hpp"
#include "tagtruth/hal/camera.hpp"

namespace tagtruth::platform::sim {
class SimCamera;
}

namespace tagtruth::firmware {

struct CameraFactoryOptions {
  bool realtime = true;          // sim: pace frames on the monotonic clock
  std::uint64_t max_frames = 0;  // sim: end of stream after this many (0 = unlimited)
  std::string replay_directory;  // non-empty: replay this folder whatever the source says
};

struct CameraHandle {
  std::unique_ptr<hal::Camera> camera;
  platform::sim::SimCamera* sim = nullptr;  // set when the camera is the simulator
  std::string description;                  // for the start-up banner
};

// nullptr camera with a one-line message on failure (missing folder, no device, ...).
[[nodiscard]] CameraHandle makeCamera(const Config& config, const CameraFactoryOptions& options,
                                      std::string& error);

}  // namespace tagtruth::firmware
