// The composition root's platform-typed entry points, for the root itself and for tests
// that drive it with a simulated V4L2 driver. Only app/system*.cpp and tests include it.
#pragma once

#include <cstdio>
#include <string>
#include <vector>

#include "config/config.hpp"
#include "tagtruth/platform/linux/realtime.hpp"
#include "tagtruth/platform/linux/v4l2_io.hpp"

namespace tagtruth::firmware {

// listCameras() (app/system.hpp) through the given V4L2 access.
int listCameras(platform::V4l2Io& io, const std::vector<std::string>& paths, bool libcamera,
                std::FILE* out);

// [realtime] settings of one thread as the platform's options.
[[nodiscard]] platform::RealtimeOptions toRealtimeOptions(const ThreadRealtimeConfig& config);

}  // namespace tagtruth::firmware
