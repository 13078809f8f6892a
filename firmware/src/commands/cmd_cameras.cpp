#include "commands/cmd_cameras.hpp"

#include <cstring>

#include "app/system.hpp"

namespace tagtruth::firmware {

int camerasMain(int argc, char** argv) {
  std::vector<std::string> paths;
  bool libcamera = true;
  bool explicit_paths = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0) {
      std::printf(
          "usage: tagtruth cameras [--device /dev/videoN]... [--no-libcamera]\n\n"
          "Lists the V4L2 devices (formats, frame sizes, frame rates, controls) and\n"
          "libcamera's cameras, with the [camera] source string to put in the config.\n");
      return 0;
    }
    if (std::strcmp(argv[i], "--device") == 0 && i + 1 < argc) {
      paths.emplace_back(argv[++i]);
      explicit_paths = true;
    } else if (std::strcmp(argv[i], "--no-libcamera") == 0) {
      libcamera = false;
    } else {
      std::fprintf(stderr, "tagtruth cameras: unknown option '%s' (try --help)\n", argv[i]);
      return 2;
    }
  }
  if (!explicit_paths) paths = videoDevices();
  return listCameras(paths, libcamera, stdout);
}

}  // namespace tagtruth::firmware
