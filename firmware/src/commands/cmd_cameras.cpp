#include "commands/cmd_cameras.hpp"

#include <cstring>

#include "app/args.hpp"
#include "app/system.hpp"

namespace tagtruth::firmware {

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
  if (!explicit_paths) paths = videoDevices();
  return listCameras(paths, libcamera, stdout);
}

}  // namespace tagtruth::firmware
