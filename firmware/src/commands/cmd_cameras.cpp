#include "commands/cmd_cameras.hpp"

#include <cstring>

#include "app/args.hpp"
#include "tagtruth/platform/linux/device_list.hpp"
#ifdef TAGTRUTH_HAVE_LIBCAMERA
#include "tagtruth/platform/libcamera/libcamera_camera.hpp"
#endif

namespace tagtruth::firmware {

int listCameras(platform::V4l2Io& io, const std::vector<std::string>& paths, bool libcamera,
                std::FILE* out) {
  std::fprintf(out, "V4L2 devices:\n");
  if (paths.empty()) {
    std::fprintf(out,
                 "  none: no /dev/video* device on this machine (no camera plugged in, "
                 "or the driver is not loaded)\n");
  }
  for (const std::string& path : paths) {
    const platform::V4l2DeviceInfo info = platform::describeV4l2Device(io, path);
    platform::printV4l2Device(info, out);
  }
  if (libcamera) {
#ifdef TAGTRUTH_HAVE_LIBCAMERA
    std::vector<std::string> ids;
    std::string error;
    if (!platform::listLibcameraCameras(ids, error)) {
      std::fprintf(out, "libcamera: %s\n", error.c_str());
    } else {
      std::fprintf(out, "libcamera cameras: %zu\n", ids.size());
      for (std::size_t i = 0; i < ids.size(); ++i)
        std::fprintf(out, "  [%zu] %s  source = \"libcamera:%zu\"\n", i, ids[i].c_str(), i);
    }
#else
    std::fprintf(out, "libcamera: not built in (libcamera-dev was not found at build time)\n");
#endif
  }
  return 0;
}

int camerasMain(int argc, char** argv) {
  std::vector<std::string> paths;
  bool libcamera = true;
  bool explicit_paths = false;
  bool no_libcamera = false;
  ArgParser args("tagtruth cameras", " (try --help)");
  args.help([](std::FILE* out) {
        std::fprintf(
            out,
            "usage: tagtruth cameras [--device /dev/videoN]... [--no-libcamera]\n\n"
            "Lists the V4L2 devices (formats, frame sizes, frame rates, controls) and\n"
            "libcamera's cameras, with the [camera] source string to put in the config.\n");
      })
      .option({"--device"},
              [&](const std::string&, const std::string& v) {
                paths.push_back(v);
                explicit_paths = true;
                return std::string();
              })
      .flag({"--no-libcamera"}, no_libcamera)
      // --device without its path has always been reported as an unknown option.
      .missingValue(
          [](const std::string& name) { return "unknown option '" + name + "' (try --help)"; });
  int exit_code = 0;
  if (!args.parseOrExit(argc, argv, exit_code)) return exit_code;
  if (no_libcamera) libcamera = false;
  if (!explicit_paths) paths = platform::listVideoDevices("/dev");
  return listCameras(platform::systemV4l2Io(), paths, libcamera, stdout);
}

}  // namespace tagtruth::firmware
