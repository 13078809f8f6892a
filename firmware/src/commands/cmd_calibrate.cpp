// tagtruth calibrate: the extrinsic calibration procedure of the paper (Sec. IV) on any
// camera source. For each placement of the plate in the tower's slots the user enters (or
// accepts) the plate's known attitude R_IP; the camera's frames give the plate's pose R_CP
// (joint pose over the plate's tags, core::BodyPoseSolver with the plate as the body),
// averaged over the placement's frames (chordal mean); core::solveExtrinsicCalibration
// then gives R_IC with per-placement residuals, names placements that disagree, and the
// result goes to the flash-style store (calibration_store_access.hpp).
//
// Sources: sim (the simulator seats the plate in the slot of each placement), replay
// (each placement is a contiguous run of frames: N files each in lexical order, or one
// subfolder per placement), live cameras (the user seats the plate, presses Enter).
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "app/camera_factory.hpp"
#include "app/commands.hpp"
#include "calibration/calibration_store_access.hpp"
#include "config/config.hpp"
#include "config/intrinsics_import.hpp"
#include "detection/detector.hpp"
#include "tagtruth/core/calibration/extrinsic_calibration.hpp"
#include "tagtruth/core/storage/calibration_record.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"
#include "tagtruth/version.hpp"

namespace tagtruth::firmware {

namespace {

constexpr int kDefaultFramesPerPlacement = 30;
constexpr int kLiveSettleFrames = 5;  // live cameras: frames dropped before a placement
// A placement needs the plate's pose in at least this share of its frames.
constexpr double kMinPoseFraction = 0.5;

void printHelp(std::FILE* out) {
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

struct PlacementSpec {
  double roll_deg = 0.0, pitch_deg = 0.0, yaw_deg = 0.0;
};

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

struct Capture {
  bool ok = false;
  core::Mat3 R_CP = core::Mat3::Identity();
  int frames = 0;           // frames looked at
  int posed = 0;            // frames with a plate pose
  double mean_tags = 0.0;   // plate tags seen per frame (mean)
  double spread_deg = 0.0;  // RMS angle of the frame poses from their mean
  double max_spread_deg = 0.0;
  double reprojection_px = 0.0;  // mean RMS reprojection error of the frame poses
  std::string problem;           // why not ok
};

class Calibrator {
 public:
  Calibrator(const Config& config, const core::CameraIntrinsics& K, TagDetector& detector, bool tty)
      : config_(config), K_(K), detector_(detector), tty_(tty) {}

  // Looks at `frames` frames of camera (after `settle` frames dropped).
  Capture capture(hal::Camera& camera, int frames, int settle, bool stop_at_end) {
    Capture c;
    std::vector<core::Mat3> poses;
    poses.reserve(static_cast<std::size_t>(frames));
    double tag_sum = 0.0, reproj_sum = 0.0;
    int timeouts = 0;
    for (int i = 0; i < settle + frames;) {
      hal::Frame f;
      const hal::Status s = camera.acquire(f, 1000);
      if (s == hal::Status::kTimeout && ++timeouts < 10) continue;
      if (s == hal::Status::kEndOfStream) {
        if (stop_at_end) break;
        c.problem = "the camera source ended after " + std::to_string(c.frames) +
                    " of this placement's " + std::to_string(frames) + " frames";
        return c;
      }
      if (s == hal::Status::kSkipped) {  // a bad replay file: it still counts in its run
        if (i++ >= settle) ++c.frames;
        continue;
      }
      if (s != hal::Status::kOk) {
        c.problem = std::string("camera: ") + hal::statusName(s) + ": " + camera.lastError();
        return c;
      }
      timeouts = 0;
      if (i++ < settle) {
        camera.release(f);
        continue;
      }
      ++c.frames;
      detector_.detect(f, dets_);
      camera.release(f);
      int seen = 0;
      for (const core::TagDetection& d : dets_)
        if (config_.calibration.plate.find(d.id) != nullptr) ++seen;
      tag_sum += seen;
      core::BodyPoseResult pose;
      if (seen > 0 && solver_.solve(K_, config_.calibration.plate, dets_, nullptr, pose)) {
        poses.push_back(pose.R_CB);  // the plate is the body: R_CB is R_CP
        reproj_sum += pose.reprojection_rms_px;
      }
      if (tty_) {
        core::RotationMean m;
        const bool have = core::averageRotations(poses, m);
        std::printf(
            "\r  frame %d/%d: %d of %zu plate tags, pose in %zu frames, steady to %.3f deg   ",
            c.frames, frames, seen, config_.calibration.plate.size(), poses.size(),
            have ? core::rad2deg(m.rms_spread_rad) : 0.0);
        std::fflush(stdout);
      }
    }
    if (tty_) std::printf("\n");
    c.posed = static_cast<int>(poses.size());
    c.mean_tags = c.frames > 0 ? tag_sum / c.frames : 0.0;
    if (c.frames == 0) {
      c.problem = "no frames";
      return c;
    }
    if (c.posed < std::max(1, static_cast<int>(std::ceil(kMinPoseFraction * c.frames)))) {
      char buf[200];
      std::snprintf(buf, sizeof(buf),
                    "plate not seen: pose in %d of %d frames (%.1f of %zu plate tags per frame)",
                    c.posed, c.frames, c.mean_tags, config_.calibration.plate.size());
      c.problem = buf;
      return c;
    }
    core::RotationMean m;
    if (!core::averageRotations(poses, m)) {
      c.problem = "pose average failed";
      return c;
    }
    c.R_CP = m.mean;
    c.spread_deg = core::rad2deg(m.rms_spread_rad);
    c.max_spread_deg = core::rad2deg(m.max_spread_rad);
    c.reprojection_px = reproj_sum / c.posed;
    c.ok = true;
    return c;
  }

 private:
  const Config& config_;
  core::CameraIntrinsics K_;
  TagDetector& detector_;
  bool tty_;
  core::BodyPoseSolver solver_;
  core::DetectionSet dets_;
};

void printCapture(int index, const PlacementSpec& p, const Capture& c) {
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
                 const std::vector<Capture>& caps) {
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

int cmdCalibrate(int argc, char** argv) {
  std::string config_path, angles_text, replay_dir, intrinsics_path, store_override;
  int frames_per = kDefaultFramesPerPlacement;
  bool frames_given = false, yes = false;
  double max_residual = 1.0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](std::string& out) {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "tagtruth calibrate: %s needs a value\n", a.c_str());
        return false;
      }
      out = argv[++i];
      return true;
    };
    std::string v;
    if (a == "--help" || a == "-h") {
      printHelp(stdout);
      return kExitOk;
    } else if (a == "--config") {
      if (!value(config_path)) return kExitBadConfig;
    } else if (a == "--angles") {
      if (!value(angles_text)) return kExitBadConfig;
    } else if (a == "--replay") {
      if (!value(replay_dir)) return kExitBadConfig;
    } else if (a == "--intrinsics") {
      if (!value(intrinsics_path)) return kExitBadConfig;
    } else if (a == "--store") {
      if (!value(store_override)) return kExitBadConfig;
    } else if (a == "--frames-per-placement") {
      if (!value(v)) return kExitBadConfig;
      double n = 0;
      if (!parseNumber(v, n) || n < 1 || n > 100000 || n != std::floor(n)) {
        std::fprintf(stderr,
                     "tagtruth calibrate: --frames-per-placement: expected a positive "
                     "integer, got '%s'\n",
                     v.c_str());
        return kExitBadConfig;
      }
      frames_per = static_cast<int>(n);
      frames_given = true;
    } else if (a == "--max-residual") {
      if (!value(v)) return kExitBadConfig;
      if (!parseNumber(v, max_residual) || max_residual <= 0) {
        std::fprintf(stderr, "tagtruth calibrate: --max-residual: expected degrees > 0, got '%s'\n",
                     v.c_str());
        return kExitBadConfig;
      }
    } else if (a == "--yes" || a == "-y") {
      yes = true;
    } else {
      std::fprintf(stderr, "tagtruth calibrate: unknown option '%s' (try --help)\n", a.c_str());
      return kExitBadConfig;
    }
  }
  const bool interactive = !yes;

  Config config = defaultConfig();
  std::string error;
  if (!config_path.empty() && !loadConfig(config_path, config, error)) {
    std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
    return kExitBadConfig;
  }
  const std::string store = store_override.empty() ? config.calibration.store : store_override;
  // Six placements are minutes of work: a store that cannot be written is said now, not
  // after the last one. An image file must be writable, or its folder when it is not
  // there yet (an MTD partition is checked when it is opened for writing).
  if (store.rfind("mtd:", 0) != 0) {
    const std::filesystem::path p(store);
    const std::string dir = p.has_parent_path() ? p.parent_path().string() : std::string(".");
    const bool exists = ::access(store.c_str(), F_OK) == 0;
    if (exists ? ::access(store.c_str(), W_OK) != 0 : ::access(dir.c_str(), W_OK) != 0) {
      std::fprintf(stderr, "tagtruth calibrate: cannot write the calibration store %s: %s\n",
                   exists ? store.c_str() : dir.c_str(), std::strerror(errno));
      return kExitFailure;
    }
  }
  if (config.calibration.plate.size() == 0) {
    std::fprintf(stderr, "tagtruth calibrate: the calibration plate has no tags\n");
    return kExitBadConfig;
  }

  std::vector<PlacementSpec> specs;
  if (!angles_text.empty()) {
    if (!parseAngleList(angles_text, specs, error)) {
      std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
      return kExitBadConfig;
    }
  } else {
    for (int k = 0; k < platform::sim::kCalibrationSlots; ++k)
      specs.push_back({0.0, 0.0, 60.0 * k});
  }
  core::ExtrinsicCalibrationOptions solve_options;
  solve_options.max_residual_deg = max_residual;
  if (specs.size() < solve_options.min_placements) {
    std::fprintf(stderr,
                 "tagtruth calibrate: %zu placements given; at least %zu are needed to check "
                 "them against each other\n",
                 specs.size(), solve_options.min_placements);
    return kExitBadConfig;
  }

  // Intrinsics: --intrinsics FILE, else explicit [camera] values, else the store's (from
  // `calib import-intrinsics`), else the simulator's own.
  core::CameraIntrinsics K = cameraIntrinsics(config);
  std::string intrinsics_source;
  if (!intrinsics_path.empty()) {
    ImportedIntrinsics imp;
    if (!importIntrinsicsFile(intrinsics_path, imp, error)) {
      std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
      return kExitBadConfig;
    }
    K = imp.intrinsics;
    intrinsics_source = intrinsics_path;
  } else if (config.camera.fx && config.camera.fy && config.camera.cx && config.camera.cy) {
    intrinsics_source = "config " + config.path;
  } else if (config.camera.kind == SourceKind::kSim) {
    intrinsics_source = "simulator preset " + config.camera.preset;
  } else {
    core::CalibrationRecord stored;
    std::string msg;
    if (readCalibrationRecord(store, stored, msg) == StoreReadResult::kOk &&
        stored.has_intrinsics) {
      K = stored.intrinsics;
      intrinsics_source = std::string("store (") + stored.intrinsics_source.c_str() + ")";
    } else if (intrinsicsKnown(config)) {
      intrinsics_source = "config " + config.path;
    } else {
      std::fprintf(stderr,
                   "tagtruth calibrate: camera intrinsics unknown: set fx, fy, cx, cy in [camera], "
                   "give --intrinsics FILE, or import them with `tagtruth calib "
                   "import-intrinsics FILE`\n");
      return kExitBadConfig;
    }
  }

  std::unique_ptr<TagDetector> detector = TagDetector::create(config.detector, error);
  if (!detector) {
    std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
    return kExitBadConfig;
  }
  if (!detector->checkImageSize(K.width, K.height, error)) {
    std::fprintf(stderr, "tagtruth calibrate: %s\n", error.c_str());
    return kExitBadConfig;
  }
  detector->reserveFrame(K.width, K.height);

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
  Calibrator calibrator(config, K, *detector, interactive && ::isatty(STDOUT_FILENO) != 0);

  // Captures placement i (prompting first when interactive). false: the user quit or
  // the input ended.
  std::vector<Capture> caps(specs.size());
  const std::vector<PlacementSpec> nominal_specs = specs;
  auto runPlacement = [&](std::size_t i, bool& quit) {
    quit = false;
    const PlacementSpec nominal = nominal_specs[i];
    while (true) {
      if (interactive) {
        std::printf(
            "\nplacement %zu of %zu: seat the plate in the slot at %s.\n"
            "  Enter: capture with those angles; or type the plate's angles (yaw, or "
            "roll:pitch:yaw, degrees); q: quit\n> ",
            i + 1, specs.size(), describePlacement(nominal).c_str());
        std::fflush(stdout);
        std::string line;
        if (!readLine(line)) {
          std::printf("\n");
          quit = true;
          return;
        }
        const std::string t = trim(line);
        if (t == "q" || t == "quit") {
          quit = true;
          return;
        }
        if (!t.empty()) {
          PlacementSpec typed;
          if (!parsePlacement(t, typed, error)) {
            std::printf("  %s\n", error.c_str());
            continue;
          }
          specs[i] = typed;
        } else {
          specs[i] = nominal;
        }
      }
      // The simulator seats the plate physically in the nominal slot; what the user types
      // is the attitude they claim for it (so a wrong entry shows as a disagreement).
      if (cam.sim != nullptr)
        cam.sim->showCalibrationPlate(static_cast<int>(std::lround(nominal.yaw_deg / 60.0)),
                                      config.calibration.plate);
      Capture c;
      if (!folders.empty()) {
        CameraFactoryOptions o = cam_options;
        o.replay_directory = folders[i];
        CameraHandle h = makeCamera(config, o, error);
        if (!h.camera || h.camera->start() != hal::Status::kOk) {
          c.problem = h.camera ? std::string(h.camera->lastError()) : error;
        } else {
          c = calibrator.capture(*h.camera, frames_given ? frames_per : 1000000, 0, true);
          h.camera->stop();
        }
      } else {
        c = calibrator.capture(*cam.camera, frames_per, live ? kLiveSettleFrames : 0, false);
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

  core::ExtrinsicCalibrationResult result;
  while (true) {
    std::vector<core::PlacementObservation> obs;
    std::vector<PlacementSpec> used_specs;
    std::vector<Capture> used_caps;
    std::vector<std::size_t> used_index;
    for (std::size_t i = 0; i < specs.size(); ++i) {
      if (!caps[i].ok) continue;
      core::PlacementObservation o;
      o.R_IP =
          core::plateAttitudeFromDegrees(specs[i].roll_deg, specs[i].pitch_deg, specs[i].yaw_deg);
      o.R_CP = caps[i].R_CP;
      obs.push_back(o);
      used_specs.push_back(specs[i]);
      used_caps.push_back(caps[i]);
      used_index.push_back(i);
    }
    const core::CalibrationSolveStatus st =
        core::solveExtrinsicCalibration(obs, solve_options, result);
    if (st == core::CalibrationSolveStatus::kTooFewPlacements) {
      std::fprintf(stderr,
                   "tagtruth calibrate: only %zu placements gave a plate pose (at least %zu "
                   "needed): nothing stored\n",
                   obs.size(), solve_options.min_placements);
      return kExitFailure;
    }
    if (st == core::CalibrationSolveStatus::kDegenerate) {
      std::fprintf(stderr, "tagtruth calibrate: %s: nothing stored\n",
                   core::calibrationSolveStatusName(st));
      return kExitFailure;
    }
    printResult(result, used_specs, used_caps);
    if (st == core::CalibrationSolveStatus::kOk) {
      // Every captured placement agrees; placements that gave no pose are reported.
      bool missing = false;
      for (std::size_t i = 0; i < specs.size(); ++i)
        if (!caps[i].ok) {
          std::printf("placement %zu (%s) was left out: %s\n", i + 1,
                      describePlacement(specs[i]).c_str(), caps[i].problem.c_str());
          missing = true;
        }
      if (missing && !interactive) {
        std::fprintf(stderr,
                     "tagtruth calibrate: some placements gave no plate pose: nothing "
                     "stored (redo them)\n");
        return kExitFailure;
      }
      break;
    }
    // Some placements disagree: name them, and offer to redo them.
    std::vector<std::size_t> redo;
    for (std::size_t j = 0; j < result.count; ++j)
      if (result.placements[j].disagrees) {
        const std::size_t i = used_index[j];
        std::printf(
            "placement %zu (%s) disagrees with the others: residual %.3f deg (%.3f deg "
            "without it). Check the plate is seated on its pins and the angles.\n",
            i + 1, describePlacement(specs[i]).c_str(), result.placements[j].residual_deg,
            result.placements[j].loo_residual_deg);
        redo.push_back(i);
      }
    if (!interactive) {
      std::string list;
      for (std::size_t i : redo) list += (list.empty() ? "" : ", ") + std::to_string(i + 1);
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
    for (std::size_t i : redo) {
      runPlacement(i, quit);
      if (quit) {
        std::fprintf(stderr, "tagtruth calibrate: stopped before the end: nothing stored\n");
        return kExitFailure;
      }
    }
  }

  // The record.
  core::CalibrationRecord record;
  record.has_extrinsics = true;
  record.R_IC = result.R_IC;
  record.has_intrinsics = true;
  record.intrinsics = K;
  record.rms_deg = result.rms_deg;
  record.time_unix_s = static_cast<std::int64_t>(std::time(nullptr));
  std::size_t j = 0;
  for (std::size_t i = 0; i < specs.size() && j < core::kMaxRecordPlacements; ++i) {
    if (!caps[i].ok) continue;
    core::RecordPlacement& p = record.placements[j];
    p.plate_attitude_deg = {specs[i].roll_deg, specs[i].pitch_deg, specs[i].yaw_deg};
    p.residual_deg = result.placements[j].residual_deg;
    p.loo_residual_deg = result.placements[j].loo_residual_deg;
    p.frames = static_cast<std::uint16_t>(std::min(caps[i].posed, 65535));
    p.tags = static_cast<std::uint16_t>(std::lround(caps[i].mean_tags));
    ++j;
  }
  record.placement_count = j;
  (void)record.camera.assign(camera_identity.c_str());
  (void)record.tool_version.assign(kNameAndVersion);
  (void)record.intrinsics_source.assign(intrinsics_source.c_str());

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
