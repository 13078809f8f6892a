// `tagtruth cameras`: the V4L2 devices with their formats, sizes, frame rates and
// controls (what `v4l2-ctl --list-formats-ext --list-ctrls-menus` shows), and
// libcamera's cameras when built with libcamera.
#pragma once

#include <cstdio>
#include <string>
#include <vector>

#include "tagtruth/platform/linux/v4l2_io.hpp"

namespace tagtruth::firmware {

int camerasMain(int argc, char** argv);

// The listing itself, for the given device paths through `io`. Returns the exit code
// (0: listed, even if there was nothing to list).
int listCameras(platform::V4l2Io& io, const std::vector<std::string>& paths, bool libcamera,
                std::FILE* out);

}  // namespace tagtruth::firmware
