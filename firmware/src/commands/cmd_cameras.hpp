// `tagtruth cameras`: the V4L2 devices with their formats, sizes, frame rates and
// controls (what `v4l2-ctl --list-formats-ext --list-ctrls-menus` shows), and
// libcamera's cameras when built with libcamera.
#pragma once

namespace tagtruth::firmware {

int camerasMain(int argc, char** argv);

// The listing itself is the composition root's listCameras() (app/system.hpp).

}  // namespace tagtruth::firmware
