// tagtruth detect IMAGE... [--json] [--config FILE]: the tags in still images, for
// checking a tag setup. Corners in OpenCV pixel convention (AprilTag's minus 0.5 px),
// and for tags whose size is known, both pose candidates of each tag in the camera
// frame with their reprojection errors.
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "app/args.hpp"
#include "app/commands.hpp"
#include "app/system.hpp"
#include "calibration/calibration_resolve.hpp"
#include "config/config.hpp"
#include "detection/detector.hpp"
#include "logging/json_text.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

namespace tagtruth::firmware {

namespace {

constexpr double kDefaultTagSize_m = 0.100;

void printDetectHelp(std::FILE* out) {
  std::fprintf(out,
               "usage: tagtruth detect IMAGE... [--json] [--config FILE]\n\n"
               "Detects AprilTags in PGM/PPM, PNG or JPEG images and prints, per tag: id,\n"
               "hamming, decision margin, the four corners in OpenCV pixel convention (pixel\n"
               "centres at integers; AprilTag order: tag corners (-s/2,-s/2), (+s/2,-s/2),\n"
               "(+s/2,+s/2), (-s/2,+s/2)), and both pose candidates of the tag in the camera\n"
               "frame (R_CT as roll/pitch/yaw in degrees, t_CT in metres) with their\n"
               "reprojection RMS.\n\n"
               "  --config FILE  [detector] settings, [camera] intrinsics and [[tags]] sizes\n"
               "                 (tags not in [[tags]] get no pose). Without it: tag36h11,\n"
               "                 library defaults, fx = fy = 920 px at the image centre and\n"
               "                 0.100 m tags, so poses are indicative only.\n"
               "  --json         one JSON document on stdout instead of text\n");
}

using Json = nlohmann::ordered_json;

}  // namespace

int cmdDetect(int argc, char** argv) {
  std::vector<std::string> images;
  std::string config_path;
  bool json = false;
  ArgParser args("tagtruth detect", " (try tagtruth detect --help)");
  args.help(printDetectHelp)
      .flag({"--json"}, json)
      .option({"--config"}, config_path)
      .positionals(images, SIZE_MAX, nullptr);
  int exit_code = kExitOk;
  if (!args.parseOrExit(argc, argv, exit_code)) return exit_code;
  if (images.empty()) {
    std::fprintf(stderr,
                 "tagtruth detect: no images given (usage: tagtruth detect IMAGE... "
                 "[--json] [--config FILE])\n");
    return kExitBadConfig;
  }
  Config config = defaultConfig();
  std::string error;
  const bool have_config = !config_path.empty();
  if (have_config && !loadConfig(config_path, config, error)) {
    std::fprintf(stderr, "tagtruth detect: %s\n", error.c_str());
    return kExitBadConfig;
  }
  std::unique_ptr<TagDetector> detector = TagDetector::create(config.detector, error);
  if (!detector) {
    std::fprintf(stderr, "tagtruth detect: %s\n", error.c_str());
    return kExitFailure;
  }
  const core::TagLayout layout = have_config ? tagLayout(config) : core::TagLayout{};
  // The intrinsics: [camera] values or the simulator's (detect reads no store); without
  // them, per image the defaults at its centre.
  IntrinsicsCandidates candidates;
  if (have_config) candidates.simulator = simulatorIntrinsics(config);
  const ChosenIntrinsics chosen = chooseIntrinsics(config, candidates);
  const bool known_intrinsics = have_config && chosen.source != IntrinsicsSource::kDefaults;
  const core::CameraIntrinsics config_K = chosen.K;
  std::string defaults;
  if (!have_config)
    defaults =
        "no --config: tag36h11 at full resolution (decimate 1), fx = fy = 920 px "
        "at the image centre, 0.100 m tags (poses indicative only)";
  else if (!known_intrinsics)
    defaults = "[camera] has no fx, fy, cx, cy: fx = fy = 920 px at the image centre";
  if (!defaults.empty() && !json) std::printf("# %s\n", defaults.c_str());

  // One document, printed at the end (what went wrong with an image goes to stderr).
  Json doc = {{"family", config.detector.family},
              {"decimate", detector->decimate()},
              {"refine_edges", config.detector.refine_edges},
              {"corner_convention", "opencv"}};
  if (!defaults.empty()) doc["defaults"] = defaults;
  doc["images"] = Json::array();
  int failures = 0;
  for (const std::string& path : images) {
    std::vector<std::uint8_t> pixels;
    int w = 0, h = 0;
    if (!decodeGreyImage(path, pixels, w, h, error, config.camera.max_pixels)) {
      std::fprintf(stderr, "tagtruth detect: %s\n", error.c_str());
      ++failures;
      continue;
    }
    if (!detector->checkImageSize(w, h, error)) {
      std::fprintf(stderr, "tagtruth detect: %s: %s\n", path.c_str(), error.c_str());
      ++failures;
      continue;
    }
    core::CameraIntrinsics K = config_K;
    if (!known_intrinsics) {
      K = core::CameraIntrinsics{};
      K.width = w;
      K.height = h;
      K.cx = 0.5 * (w - 1);
      K.cy = 0.5 * (h - 1);
    } else if (K.width != w || K.height != h) {
      std::fprintf(stderr,
                   "tagtruth detect: %s is %dx%d but the intrinsics are for %dx%d: poses are "
                   "wrong\n",
                   path.c_str(), w, h, K.width, K.height);
    }
    core::DetectionSet set;
    const int reported = detector->detect(pixels.data(), w, h, w, set);
    Json image = {{"file", path}, {"width", w}, {"height", h}, {"detections", Json::array()}};
    if (!json) {
      std::printf("%s: %d detection%s (%dx%d)\n", path.c_str(), reported, reported == 1 ? "" : "s",
                  w, h);
    }
    for (const core::TagDetection& d : set) {
      const core::TagPlacement* placed = layout.find(d.id);
      double size = placed != nullptr ? placed->size_m : 0.0;
      if (!have_config) size = kDefaultTagSize_m;
      core::TagPoseCandidates poses;
      const bool posed = size > 0.0 && core::solveTagPose(K, d.corners_px, size, poses);
      if (json) {
        Json corners = Json::array();
        for (const core::Vec2& c : d.corners_px)
          corners.push_back({jsonFixed(c.x(), 4), jsonFixed(c.y(), 4)});
        Json det = {{"id", d.id},
                    {"hamming", d.hamming},
                    {"decision_margin", jsonFixed(d.decision_margin, 3)},
                    {"corners", corners}};
        if (size > 0.0) det["size_m"] = jsonFixed(size, 4);
        det["poses"] = Json::array();
        for (int k = 0; posed && k < poses.count; ++k) {
          const core::TagPoseCandidate& p = poses.candidates[static_cast<std::size_t>(k)];
          const core::Euler321 e = core::euler321FromRotation(p.R_CT);
          det["poses"].push_back(
              {{"rpy_deg",
                {jsonFixed(core::rad2deg(e.roll), 3), jsonFixed(core::rad2deg(e.pitch), 3),
                 jsonFixed(core::rad2deg(e.yaw), 3)}},
               {"t_m",
                {jsonFixed(p.t_CT.x(), 4), jsonFixed(p.t_CT.y(), 4), jsonFixed(p.t_CT.z(), 4)}},
               {"reprojection_rms_px", jsonFixed(p.reprojection_rms_px, 4)}});
        }
        image["detections"].push_back(det);
      } else {
        std::printf("  tag %d: hamming %d margin %.2f corners", d.id, d.hamming, d.decision_margin);
        for (const core::Vec2& c : d.corners_px) std::printf(" %.4f %.4f", c.x(), c.y());
        std::printf("\n");
        if (size <= 0.0) {
          std::printf("    no pose: id %d is not in [[tags]] (size unknown)\n", d.id);
        } else if (!posed) {
          std::printf("    no pose: the corners admit no pose in front of the camera\n");
        }
        for (int k = 0; posed && k < poses.count; ++k) {
          const core::TagPoseCandidate& p = poses.candidates[static_cast<std::size_t>(k)];
          const core::Euler321 e = core::euler321FromRotation(p.R_CT);
          std::printf(
              "    pose %d: R_CT rpy %.2f %.2f %.2f deg  t_CT %.4f %.4f %.4f m  "
              "reprojection %.3f px\n",
              k + 1, core::rad2deg(e.roll), core::rad2deg(e.pitch), core::rad2deg(e.yaw),
              p.t_CT.x(), p.t_CT.y(), p.t_CT.z(), p.reprojection_rms_px);
        }
      }
    }
    if (json) doc["images"].push_back(image);
    if (reported > static_cast<int>(set.count))
      std::fprintf(stderr, "tagtruth detect: %s: %d detections, only the first %zu shown\n",
                   path.c_str(), reported, set.count);
  }
  if (json) std::printf("%s\n", jsonText(doc, 2).c_str());
  return failures > 0 ? kExitFailure : kExitOk;
}

}  // namespace tagtruth::firmware
