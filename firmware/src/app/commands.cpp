#include "app/commands.hpp"

#include <cstdio>
#include <cstring>

#include "tagtruth/version.hpp"

namespace tagtruth::firmware {

// Subcommand entry points, each in its own file.
// (Add a declaration and a table row when adding a subcommand.)
int reportMain(int argc, char** argv);    // cmd_report.cpp
int cmdRun(int argc, char** argv);        // cmd_run.cpp
int cmdListen(int argc, char** argv);     // cmd_listen.cpp
int cmdReplay(int argc, char** argv);     // cmd_replay.cpp
int cmdDetect(int argc, char** argv);     // cmd_detect.cpp
int camerasMain(int argc, char** argv);   // cmd_cameras.cpp
int cmdCalibrate(int argc, char** argv);  // cmd_calibrate.cpp
int cmdCalib(int argc, char** argv);      // cmd_calib.cpp
int cmdCompare(int argc, char** argv);    // cmd_compare.cpp

const Command kCommands[] = {
    {"help", "show this help", nullptr},
    {"run", "the real-time loop (no --config: the simulated testbed)", cmdRun},
    {"replay", "process recorded frames as fast as possible (replay DIR --csv OUT)", cmdReplay},
    {"detect", "tags, corners and pose candidates in still images", cmdDetect},
    {"cameras", "V4L2 devices (formats, sizes, rates, controls) and libcamera cameras",
     camerasMain},
    {"calibrate", "extrinsic calibration with the plate in the tower's slots (R_IC)", cmdCalibrate},
    {"calib",
     "stored calibration: show [--json], export, import, erase, import-intrinsics, forget-pivot",
     cmdCalib},
    {"listen", "receive and check native telemetry packets (--port, --group, --csv)", cmdListen},
    {"report", "HTML page with plots of a CSV log (report LOG.csv -o report.html)", reportMain},
    {"compare", "a testbed's attitude log against the truth (compare TRUTH.csv THEIRS.csv ...)",
     cmdCompare},
};
const int kCommandCount = static_cast<int>(sizeof(kCommands) / sizeof(kCommands[0]));

namespace {
void printUsage(std::FILE* out) {
  std::fprintf(out,
               "tagtruth: attitude truth system for CubeSat air-bearing testbeds\n\n"
               "usage: tagtruth <command> [options]   (tagtruth <command> --help for more)\n"
               "       tagtruth --version\n\n"
               "commands:\n");
  for (int i = 0; i < kCommandCount; ++i)
    std::fprintf(out, "  %-20s %s\n", kCommands[i].name, kCommands[i].summary);
}
}  // namespace

int dispatch(int argc, char** argv) {
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 || std::strcmp(argv[1], "-h") == 0 ||
      std::strcmp(argv[1], "help") == 0) {
    printUsage(argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  if (std::strcmp(argv[1], "--version") == 0) {
    std::printf("%s\n", kNameAndVersion);
    return 0;
  }
  for (int i = 0; i < kCommandCount; ++i) {
    if (kCommands[i].main != nullptr && std::strcmp(argv[1], kCommands[i].name) == 0)
      return kCommands[i].main(argc - 1, argv + 1);
  }
  std::fprintf(stderr, "tagtruth: unknown command '%s' (try tagtruth --help)\n", argv[1]);
  return 2;
}

}  // namespace tagtruth::firmware
