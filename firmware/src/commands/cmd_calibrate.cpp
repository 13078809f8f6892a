// tagtruth calibrate: the extrinsic calibration procedure of the paper (Sec. IV) on any
// camera source. For each placement of the plate in the tower's slots the user enters (or
// accepts) the plate's known attitude R_IP; the camera's frames give the plate's pose R_CP
// (joint pose over the plate's tags, core::BodyPoseSolver with the plate as the body),
// averaged over the placement's frames (chordal mean); core::solveExtrinsicCalibration
// then gives R_IC with per-placement residuals, names placements that disagree, and the
// result goes to the flash-style store (calibration_store_access.hpp). The procedure itself
// is calibration/procedure.hpp; this file parses the arguments, prompts and prints.
//
// Sources: sim (the simulator seats the plate in the slot of each placement), replay
// (each placement is a contiguous run of frames: N files each in lexical order, or one
// subfolder per placement), live cameras (the user seats the plate, presses Enter).
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "app/args.hpp"
#include "app/commands.hpp"
#include "app/system.hpp"
#include "calibration/calibration_resolve.hpp"
#include "calibration/calibration_store_access.hpp"
#include "calibration/procedure.hpp"
#include "config/config.hpp"
#include "config/intrinsics_import.hpp"
#include "detection/detector.hpp"
#include "tagtruth/core/calibration/extrinsic_calibration.hpp"
#include "tagtruth/core/storage/calibration_record.hpp"
#include "tagtruth/version.hpp"

namespace tagtruth::firmware {

namespace {

constexpr int kDefaultFramesPerPlacement = 30;
constexpr int kLiveSettleFrames = 5;  // live cameras: frames dropped before a placement

void printCalibrateHelp(std::FILE* out) {
  std::fprintf(
      out,
      "usage: tagtruth calibrate [--config FILE] [--angles LIST] [--frames-per-placement N]\n"
      "                          [--yes] [--replay DIR] [--intrinsics FILE] [--store PATH]\n"
      "                          [--max-residual DEG]\n\n"
      "Extrinsic calibration with the plate (paper Sec. IV): seat the plate in the tower's\n"
      "slots, one placement after the other; tagtruth measures the plate's pose in each and\n"
      "estimates R_IC, the camera's attitude in the inertial frame, then asks before writing\n"
      "it to the calibration store ([calibration] store).\n\n"
      "  --config FILE     TOML configuration: [camera], [detector], [calibration] store and\n"
      "                    [[calibration.plate]] (default: the simulated testbed)\n"
      "  --angles LIST     the plate's attitude at each placement, comma separated: yaw in\n"
      "                    degrees, or roll:pitch:yaw (default 0,60,120,180,240,300)\n"
      "  --frames-per-placement N  frames averaged per placement (default %d)\n"
      "  --yes             non-interactive: no prompts, take the angles as given and save\n"
      "  --replay DIR      take frames from DIR: one subfolder per placement, or else N\n"
      "                    frames per placement in lexical order\n"
      "  --intrinsics FILE camera intrinsics from a ROS camera_info or OpenCV YAML file\n"
      "  --store PATH      calibration store (overrides [calibration] store)\n"
      "  --max-residual DEG  a placement off by more than this is named (default 1)\n\n"
      "Exit status: 0 calibrated and saved, 1 failed (nothing stored), 2 bad usage.\n",
      kDefaultFramesPerPlacement);
}

bool parseNumber(const std::string& s, double& v) {
  if (s.empty()) return false;
  char* end = nullptr;
  v = std::strtod(s.c_str(), &end);
  return end != s.c_str() && *end == '\0' && std::isfinite(v);
}

std::string trim(const std::string& s) {
  const std::size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  const std::size_t b = s.find_last_not_of(" \t\r\n");
  return s.substr(a, b - a + 1);
}

// "yaw" or "roll:pitch:yaw", degrees.
bool parsePlacement(const std::string& text, PlacementSpec& p, std::string& error) {
  const std::string t = trim(text);
  std::vector<std::string> parts;
  std::size_t start = 0;
  while (true) {
    const std::size_t c = t.find(':', start);
    parts.push_back(trim(t.substr(start, c == std::string::npos ? std::string::npos : c - start)));
    if (c == std::string::npos) break;
    start = c + 1;
  }
  double v[3] = {0, 0, 0};
  if (parts.size() == 1) {
    if (!parseNumber(parts[0], v[2])) {
      error = "expected a yaw angle in degrees or roll:pitch:yaw, got '" + t + "'";
      return false;
    }
  } else if (parts.size() == 3) {
    for (int i = 0; i < 3; ++i)
      if (!parseNumber(parts[static_cast<std::size_t>(i)], v[i])) {
        error = "expected roll:pitch:yaw in degrees, got '" + t + "'";
        return false;
      }
  } else {
    error = "expected a yaw angle in degrees or roll:pitch:yaw, got '" + t + "'";
    return false;
  }
  if (std::abs(v[1]) >= 90.0) {
    error = "pitch must be within (-90, 90) degrees, got '" + t + "'";
    return false;
  }
  p = {v[0], v[1], v[2]};
  return true;
}

bool parseAngleList(const std::string& text, std::vector<PlacementSpec>& out, std::string& error) {
  out.clear();
  std::size_t start = 0;
  while (true) {
    const std::size_t c = text.find(',', start);
    const std::string item =
        text.substr(start, c == std::string::npos ? std::string::npos : c - start);
    PlacementSpec p;
    if (!parsePlacement(item, p, error)) {
      error = "--angles item " + std::to_string(out.size() + 1) + ": " + error;
      return false;
    }
    out.push_back(p);
    if (c == std::string::npos) break;
    start = c + 1;
  }
  if (out.size() > core::kMaxCalibrationPlacements) {
    error = "--angles: at most " + std::to_string(core::kMaxCalibrationPlacements) + " placements";
    return false;
  }
  return true;
}

std::string describePlacement(const PlacementSpec& p) {
  char buf[96];
  if (p.roll_deg == 0.0 && p.pitch_deg == 0.0)
    std::snprintf(buf, sizeof(buf), "yaw %g deg", p.yaw_deg);
  else
    std::snprintf(buf, sizeof(buf), "roll %g, pitch %g, yaw %g deg", p.roll_deg, p.pitch_deg,
                  p.yaw_deg);
  return buf;
}

// Reads one line from stdin; false at end of input.
bool readLine(std::string& line) {
  line.clear();
  char buf[512];
  if (std::fgets(buf, sizeof(buf), stdin) == nullptr) return false;
  line = buf;
  while (!line.empty() && (line.back() == '\n' || line.back() == '\r')) line.pop_back();
  return true;
}

// y/n question; def is the answer to an empty line. false in `answered` at end of input.
bool askYesNo(const std::string& question, bool def, bool& answered) {
  while (true) {
    std::printf("%s [%s] ", question.c_str(), def ? "Y/n" : "y/N");
    std::fflush(stdout);
    std::string line;
    if (!readLine(line)) {
      answered = false;
      return false;
    }
    answered = true;
    const std::string t = trim(line);
    if (t.empty()) return def;
    if (t == "y" || t == "Y" || t == "yes") return true;
    if (t == "n" || t == "N" || t == "no") return false;
    std::printf("  please answer y or n\n");
  }
}

// Asks for placement i's angles (Enter: the nominal ones) into claimed; false when the
// user quit or the input ended.
bool askPlacement(std::size_t i, std::size_t count, const PlacementSpec& nominal,
                  PlacementSpec& claimed) {
  while (true) {
    std::printf(
        "\nplacement %zu of %zu: seat the plate in the slot at %s.\n"
        "  Enter: capture with those angles; or type the plate's angles (yaw, or "
        "roll:pitch:yaw, degrees); q: quit\n> ",
        i + 1, count, describePlacement(nominal).c_str());
    std::fflush(stdout);
    std::string line;
    if (!readLine(line)) {
      std::printf("\n");
      return false;
    }
    const std::string t = trim(line);
    if (t == "q" || t == "quit") return false;
    if (t.empty()) {
      claimed = nominal;
      return true;
    }
    std::string error;
    if (parsePlacement(t, claimed, error)) return true;
    std::printf("  %s\n", error.c_str());
  }
}

// The live feedback line while a placement's frames are taken (a terminal only).
void printProgress(const CaptureProgress& p) {
  std::printf("\r  frame %d/%d: %d of %zu plate tags, pose in %zu frames, steady to %.3f deg   ",
              p.frame, p.frames, p.plate_tags_seen, p.plate_tags, p.posed, p.spread_deg);
  std::fflush(stdout);
}

void printCapture(int index, const PlacementSpec& p, const PlateCapture& c) {
  if (!c.ok) {
    std::printf("placement %d (%s): %s\n", index + 1, describePlacement(p).c_str(),
                c.problem.c_str());
    return;
  }
  std::printf(
      "placement %d (%s): plate pose in %d/%d frames, %.1f tags per frame, steady to "
      "%.3f deg (max %.3f), reprojection %.2f px\n",
      index + 1, describePlacement(p).c_str(), c.posed, c.frames, c.mean_tags, c.spread_deg,
      c.max_spread_deg, c.reprojection_px);
}

void printResult(const core::ExtrinsicCalibrationResult& r, const std::vector<PlacementSpec>& specs,
                 const std::vector<PlateCapture>& caps) {
  const core::Euler321 e = core::euler321FromRotation(r.R_IC);
  std::printf("\nR_IC (camera -> inertial):\n");
  for (int i = 0; i < 3; ++i)
    std::printf("  [ %11.8f %11.8f %11.8f ]\n", r.R_IC(i, 0), r.R_IC(i, 1), r.R_IC(i, 2));
  std::printf("R_IC as 3-2-1 Euler angles: roll %.4f deg, pitch %.4f deg, yaw %.4f deg\n",
              core::rad2deg(e.roll), core::rad2deg(e.pitch), core::rad2deg(e.yaw));
  std::printf(
      "\n  placement  plate attitude (r:p:y deg)  tags  frames  steady  residual  "
      "leave-one-out\n");
  for (std::size_t i = 0; i < r.count; ++i) {
    char att[48];
    std::snprintf(att, sizeof(att), "%g:%g:%g", specs[i].roll_deg, specs[i].pitch_deg,
                  specs[i].yaw_deg);
    std::printf("  %9zu  %-26s  %4.1f  %6d  %6.3f  %8.3f  %13.3f%s\n", i + 1, att,
                caps[i].mean_tags, caps[i].posed, caps[i].spread_deg, r.placements[i].residual_deg,
                r.placements[i].loo_residual_deg,
                r.placements[i].disagrees ? "  <- disagrees" : "");
  }
  std::printf("RMS residual %.4f deg over %zu agreeing placements\n", r.rms_deg,
              r.count - r.disagreeing);
}

// Intrinsics in the program's one order (chooseIntrinsics, calibration_resolve.hpp): a
// --intrinsics FILE, all four [camera] values, the simulator's camera, the store's record.
// With none of these, the [camera] values (intrinsicsKnown) or an error: calibrating with
// the library's default intrinsics would store a wrong R_IC.
bool calibrationIntrinsics(const Config& config, const std::string& intrinsics_path,
                           const std::string& store, core::CameraIntrinsics& K, std::string& source,
                           std::string& error) {
  IntrinsicsCandidates candidates;
  if (!intrinsics_path.empty()) {
    ImportedIntrinsics imp;
    if (!importIntrinsicsFile(intrinsics_path, imp, error)) return false;
    candidates.file = imp.intrinsics;
  }
  candidates.simulator = simulatorIntrinsics(config);
  core::CalibrationRecord stored;
  std::string msg;
  if (readCalibrationRecord(store, stored, msg) == StoreReadResult::kOk && stored.has_intrinsics)
    candidates.stored = stored.intrinsics;
  const ChosenIntrinsics chosen = chooseIntrinsics(config, candidates);
  K = chosen.K;
  switch (chosen.source) {
    case IntrinsicsSource::kFile:
      source = intrinsics_path;
      return true;
    case IntrinsicsSource::kConfig:
      source = "config " + config.path;
      return true;
    case IntrinsicsSource::kSimulator:
      source = "simulator preset " + config.camera.preset;
      return true;
    case IntrinsicsSource::kStore:
      source = std::string("store (") + stored.intrinsics_source.c_str() + ")";
      return true;
    case IntrinsicsSource::kDefaults:
      break;
  }
  if (intrinsicsKnown(config)) {
    source = "config " + config.path;
    return true;
  }
  error =
      "camera intrinsics unknown: set fx, fy, cx, cy in [camera], give --intrinsics FILE, or "
      "import them with `tagtruth calib import-intrinsics FILE`";
  return false;
}

// Subfolders of dir that hold at least one image, in lexical order.
std::vector<std::string> placementFolders(const std::string& dir) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (!entry.is_directory(ec)) continue;
    bool has_image = false;
    for (const auto& f : std::filesystem::directory_iterator(entry.path(), ec)) {
      std::string ext = f.path().extension().string();
      std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
      if (ext == ".pgm" || ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".ppm") {
        has_image = true;
        break;
      }
    }
    if (has_image) out.push_back(entry.path().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

// The command line of `calibrate`.
struct CalibrateArgs {
  std::string config_path, angles_text, replay_dir, intrinsics_path, store_override;
  int frames_per = kDefaultFramesPerPlacement;
  bool frames_given = false, yes = false;
  double max_residual = 1.0;
};

// false: stop with exit_code (help printed, or a bad argument reported).
bool parseCalibrateArgs(int argc, char** argv, CalibrateArgs& a, int& exit_code) {
  ArgParser args("tagtruth calibrate", " (try --help)");
  args.help(printCalibrateHelp)
      .option({"--config"}, a.config_path)
      .option({"--angles"}, a.angles_text)
      .option({"--replay"}, a.replay_dir)
      .option({"--intrinsics"}, a.intrinsics_path)
      .option({"--store"}, a.store_override)
      .option({"--frames-per-placement"},
              [&](const std::string&, const std::string& v) -> std::string {
                double n = 0;
                if (!parseNumber(v, n) || n < 1 || n > 100000 || n != std::floor(n))
                  return "--frames-per-placement: expected a positive integer, got '" + v + "'";
                a.frames_per = static_cast<int>(n);
                a.frames_given = true;
                return "";
              })
      .option({"--max-residual"},
              [&](const std::string&, const std::string& v) -> std::string {
                if (!parseNumber(v, a.max_residual) || a.max_residual <= 0)
                  return "--max-residual: expected degrees > 0, got '" + v + "'";
                return "";
              })
      .flag({"--yes", "-y"}, a.yes);
  exit_code = kExitOk;
  return args.parseOrExit(argc, argv, exit_code);
}

// What the procedure needs before the first placement: the configuration, the store
// (checked writable now: six placements are minutes of work), the placements, the
// intrinsics and the detector. kExitOk, or the exit code with the message printed.
struct CalibrationSetup {
  Config config;
  std::string store;
  std::vector<PlacementSpec> specs;
  core::ExtrinsicCalibrationOptions solve_options;
  core::CameraIntrinsics K;
  std::string intrinsics_source;
  std::unique_ptr<TagDetector> detector;
};

int prepareCalibration(const CalibrateArgs& a, CalibrationSetup& setup) {
  Config& config = setup.config;
  config = defaultConfig();
  std::string error;
  if (!a.config_path.empty() && !loadConfig(a.config_path, config, error)) {
    std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
    return kExitBadConfig;
  }
  setup.store = a.store_override.empty() ? config.calibration.store : a.store_override;
  const std::string& store = setup.store;
  // Six placements are minutes of work: a store that cannot be written is said now.
  if (!checkStoreWritable(store, error)) {
    std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
    return kExitFailure;
  }
  if (config.calibration.plate.size() == 0) {
    std::fprintf(stderr, "tagtruth calibrate: the calibration plate has no tags\n");
    return kExitBadConfig;
  }

  std::vector<PlacementSpec>& specs = setup.specs;
  if (!a.angles_text.empty()) {
    if (!parseAngleList(a.angles_text, specs, error)) {
      std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
      return kExitBadConfig;
    }
  } else {
    specs = towerPlacements();
  }
  core::ExtrinsicCalibrationOptions& solve_options = setup.solve_options;
  solve_options.max_residual_deg = a.max_residual;
  if (specs.size() < solve_options.min_placements) {
    std::fprintf(stderr,
                 "tagtruth calibrate: %zu placements given; at least %zu are needed to check "
                 "them against each other\n",
                 specs.size(), solve_options.min_placements);
    return kExitBadConfig;
  }

  if (!calibrationIntrinsics(config, a.intrinsics_path, store, setup.K, setup.intrinsics_source,
                             error)) {
    std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
    return kExitBadConfig;
  }

  setup.detector = TagDetector::create(config.detector, error);
  TagDetector* detector = setup.detector.get();
  const core::CameraIntrinsics& K = setup.K;
  if (!detector) {
    std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
    return kExitBadConfig;
  }
  if (!detector->checkImageSize(K.width, K.height, error)) {
    std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
    return kExitBadConfig;
  }
  detector->reserveFrame(K.width, K.height);
  return kExitOk;
}

// Solves the placements. When some disagree, names them and, interactively, redoes them
// (runPlacement) until they agree. kExitOk with `solve`, or the exit code with the
// message printed.
int solveAndRedo(const std::vector<PlacementSpec>& specs, const std::vector<PlateCapture>& caps,
                 const core::ExtrinsicCalibrationOptions& solve_options, bool interactive,
                 const std::function<void(std::size_t, bool&)>& runPlacement,
                 PlacementSolve& solve) {
  bool quit = false;
  while (true) {
    solve = solvePlacements(specs, caps, solve_options);
    const core::CalibrationSolveStatus st = solve.status;
    if (st == core::CalibrationSolveStatus::kTooFewPlacements) {
      std::fprintf(stderr,
                   "tagtruth calibrate: only %zu placements gave a plate pose (at least %zu "
                   "needed): nothing stored\n",
                   solve.used.size(), solve_options.min_placements);
      return kExitFailure;
    }
    if (st == core::CalibrationSolveStatus::kDegenerate) {
      std::fprintf(stderr, "tagtruth calibrate: %s: nothing stored\n",
                   core::calibrationSolveStatusName(st));
      return kExitFailure;
    }
    std::vector<PlacementSpec> used_specs;
    std::vector<PlateCapture> used_caps;
    for (std::size_t i : solve.used) {
      used_specs.push_back(specs[i]);
      used_caps.push_back(caps[i]);
    }
    printResult(solve.result, used_specs, used_caps);
    if (st == core::CalibrationSolveStatus::kOk) {
      // Every captured placement agrees; placements that gave no pose are reported.
      for (std::size_t i : solve.missing)
        std::printf("placement %zu (%s) was left out: %s\n", i + 1,
                    describePlacement(specs[i]).c_str(), caps[i].problem.c_str());
      if (!solve.missing.empty() && !interactive) {
        std::fprintf(stderr,
                     "tagtruth calibrate: some placements gave no plate pose: nothing "
                     "stored (redo them)\n");
        return kExitFailure;
      }
      return kExitOk;
    }
    // Some placements disagree: name them, and offer to redo them.
    for (std::size_t j = 0; j < solve.result.count; ++j)
      if (solve.result.placements[j].disagrees) {
        const std::size_t i = solve.used[j];
        std::printf(
            "placement %zu (%s) disagrees with the others: residual %.3f deg (%.3f deg "
            "without it). Check the plate is seated on its pins and the angles.\n",
            i + 1, describePlacement(specs[i]).c_str(), solve.result.placements[j].residual_deg,
            solve.result.placements[j].loo_residual_deg);
      }
    if (!interactive) {
      std::string list;
      for (std::size_t i : solve.disagreeing)
        list += (list.empty() ? "" : ", ") + std::to_string(i + 1);
      std::fprintf(stderr,
                   "tagtruth calibrate: placements %s disagree: nothing stored (redo them)\n",
                   list.c_str());
      return kExitFailure;
    }
    bool answered = true;
    if (!askYesNo("redo the placements that disagree?", true, answered)) {
      std::fprintf(stderr, "tagtruth calibrate: placements disagree: nothing stored\n");
      return kExitFailure;
    }
    for (std::size_t i : solve.disagreeing) {
      runPlacement(i, quit);
      if (quit) {
        std::fprintf(stderr, "tagtruth calibrate: stopped before the end: nothing stored\n");
        return kExitFailure;
      }
    }
  }
}

int cmdCalibrate(int argc, char** argv) {
  CalibrateArgs a;
  int exit_code = kExitOk;
  if (!parseCalibrateArgs(argc, argv, a, exit_code)) return exit_code;
  CalibrationSetup setup;
  if (const int code = prepareCalibration(a, setup); code != kExitOk) return code;
  const bool interactive = !a.yes;
  const Config& config = setup.config;
  const std::string& store = setup.store;
  std::vector<PlacementSpec>& specs = setup.specs;
  const core::ExtrinsicCalibrationOptions& solve_options = setup.solve_options;
  const core::CameraIntrinsics& K = setup.K;
  const std::string& intrinsics_source = setup.intrinsics_source;
  TagDetector* detector = setup.detector.get();
  const std::string& replay_dir = a.replay_dir;
  const int frames_per = a.frames_per;
  const bool frames_given = a.frames_given;
  std::string error;

  // The camera: one for the whole procedure, or (replay with subfolders) one per placement.
  const bool replay = !replay_dir.empty() || config.camera.kind == SourceKind::kReplay;
  const std::string replay_root = !replay_dir.empty() ? replay_dir : config.camera.location;
  std::vector<std::string> folders;
  if (replay) {
    folders = placementFolders(replay_root);
    if (!folders.empty() && folders.size() != specs.size()) {
      std::fprintf(stderr,
                   "tagtruth calibrate: %s has %zu placement subfolders but %zu placements are "
                   "given (--angles)\n",
                   replay_root.c_str(), folders.size(), specs.size());
      return kExitBadConfig;
    }
  }
  CameraFactoryOptions cam_options;
  cam_options.realtime = false;
  cam_options.replay_directory = replay_dir;
  CameraHandle cam;
  std::string camera_identity;
  if (folders.empty()) {
    cam = makeCamera(config, cam_options, error);
    if (!cam.camera) {
      std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
      return kExitFailure;
    }
    const hal::Status s = cam.camera->start();
    if (s != hal::Status::kOk) {
      std::fprintf(stderr, "tagtruth calibrate: cannot start the camera (%s): %s\n",
                   hal::statusName(s), cam.camera->lastError());
      return kExitFailure;
    }
    camera_identity = replay ? "replay:" + replay_root : config.camera.source;
    if (config.camera.kind == SourceKind::kSim && !replay)
      camera_identity = "sim (preset " + config.camera.preset + ")";
    std::printf("camera: %s\n", cam.description.c_str());
  } else {
    camera_identity = "replay:" + replay_root;
    std::printf("camera: replay of %s, one subfolder per placement\n", replay_root.c_str());
  }
  std::printf("intrinsics: fx %.2f fy %.2f cx %.2f cy %.2f (%dx%d) from %s\n", K.fx, K.fy, K.cx,
              K.cy, K.width, K.height, intrinsics_source.c_str());
  std::printf("plate: %zu tags; %zu placements, %d frames each%s\n",
              config.calibration.plate.size(), specs.size(), frames_per,
              folders.empty() ? "" : " (or all of each subfolder)");

  const bool live = !replay && config.camera.kind != SourceKind::kSim;
  PlateCapturer capturer(config.calibration.plate, K, *detector);
  bool progress_shown = false;
  if (interactive && ::isatty(STDOUT_FILENO) != 0)
    capturer.setProgress([&progress_shown](const CaptureProgress& p) {
      printProgress(p);
      progress_shown = true;
    });
  // The simulator seats its plate in the slot of each placement's nominal attitude.
  PlacementDriver seatPlate;
  if (cam.seat_calibration_plate)
    seatPlate = [&cam](std::size_t, const PlacementSpec& nominal) {
      cam.seat_calibration_plate(towerSlotOf(nominal));
    };
  auto capture = [&](hal::Camera& camera, const CaptureRequest& request) {
    progress_shown = false;
    PlateCapture c = capturer.capture(camera, request);
    if (progress_shown) std::printf("\n");
    return c;
  };

  // Captures placement i (prompting first when interactive). false: the user quit or
  // the input ended.
  std::vector<PlateCapture> caps(specs.size());
  const std::vector<PlacementSpec> nominal_specs = specs;
  auto runPlacement = [&](std::size_t i, bool& quit) {
    quit = false;
    const PlacementSpec nominal = nominal_specs[i];
    while (true) {
      if (interactive && !askPlacement(i, specs.size(), nominal, specs[i])) {
        quit = true;
        return;
      }
      // The plate is seated in the nominal slot; what the user typed is the attitude they
      // claim for it (so a wrong entry shows as a disagreement).
      if (seatPlate) seatPlate(i, nominal);
      PlateCapture c;
      if (!folders.empty()) {
        CameraFactoryOptions o = cam_options;
        o.replay_directory = folders[i];
        CameraHandle h = makeCamera(config, o, error);
        if (!h.camera || h.camera->start() != hal::Status::kOk) {
          c.problem = h.camera ? std::string(h.camera->lastError()) : error;
        } else {
          c = capture(*h.camera, {frames_given ? frames_per : 1000000, 0, true});
          h.camera->stop();
        }
      } else {
        c = capture(*cam.camera, {frames_per, live ? kLiveSettleFrames : 0, false});
      }
      printCapture(static_cast<int>(i), specs[i], c);
      caps[i] = c;
      if (c.ok || !interactive) return;
      bool answered = true;
      if (!askYesNo("  try this placement again?", true, answered) || !answered) {
        quit = !answered;
        return;
      }
    }
  };

  bool quit = false;
  for (std::size_t i = 0; i < specs.size() && !quit; ++i) runPlacement(i, quit);
  if (quit) {
    std::fprintf(stderr, "tagtruth calibrate: stopped before the end: nothing stored\n");
    return kExitFailure;
  }

  PlacementSolve solve;
  if (const int code = solveAndRedo(specs, caps, solve_options, interactive, runPlacement, solve);
      code != kExitOk)
    return code;

  const core::CalibrationRecord record =
      buildCalibrationRecord(specs, caps, solve, K,
                             {camera_identity, intrinsics_source, kNameAndVersion,
                              static_cast<std::int64_t>(std::time(nullptr))});

  if (interactive) {
    bool answered = true;
    if (!askYesNo("\nwrite this calibration to " + store + "?", false, answered)) {
      std::printf("not saved\n");
      return answered ? kExitOk : kExitFailure;
    }
  }
  std::string msg;
  if (!writeCalibrationRecord(store, record, msg)) {
    std::fprintf(stderr, "tagtruth calibrate: %s\n", msg.c_str());
    return kExitFailure;
  }
  std::printf("%s\n", msg.c_str());
  return kExitOk;
}

}  // namespace tagtruth::firmware
