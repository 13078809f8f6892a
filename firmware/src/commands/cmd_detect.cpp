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
#include "config/config.hpp"
#include "detection/detector.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"
#include "tagtruth/platform/replay/replay_camera.hpp"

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

void jsonString(std::FILE* out, const std::string& s) {
  std::fputc('"', out);
  for (char c : s) {
    if (c == '"' || c == '\\') {
      std::fputc('\\', out);
      std::fputc(c, out);
    } else if (static_cast<unsigned char>(c) < 0x20) {
      std::fprintf(out, "\\u%04x", c);
    } else {
      std::fputc(c, out);
    }
  }
  std::fputc('"', out);
}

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
  const bool known_intrinsics = have_config && intrinsicsKnown(config);
  const core::CameraIntrinsics config_K = cameraIntrinsics(config);
  std::string defaults;
  if (!have_config)
    defaults =
        "no --config: tag36h11 at full resolution (decimate 1), fx = fy = 920 px "
        "at the image centre, 0.100 m tags (poses indicative only)";
  else if (!known_intrinsics)
    defaults = "[camera] has no fx, fy, cx, cy: fx = fy = 920 px at the image centre";
  if (!defaults.empty() && !json) std::printf("# %s\n", defaults.c_str());

  if (json) {
    std::printf("{\"family\": ");
    jsonString(stdout, config.detector.family);
    std::printf(", \"decimate\": %g, \"refine_edges\": %s, \"corner_convention\": \"opencv\"",
                detector->decimate(), config.detector.refine_edges ? "true" : "false");
    if (!defaults.empty()) {
      std::printf(", \"defaults\": ");
      jsonString(stdout, defaults);
    }
    std::printf(", \"images\": [");
  }
  int failures = 0;
  bool first_image = true;
  for (const std::string& path : images) {
    std::vector<std::uint8_t> pixels;
    int w = 0, h = 0;
    if (!platform::loadGreyImage(path, pixels, w, h, error, config.camera.max_pixels)) {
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
    if (json) {
      std::printf("%s\n  {\"file\": ", first_image ? "" : ",");
      jsonString(stdout, path);
      std::printf(", \"width\": %d, \"height\": %d, \"detections\": [", w, h);
    } else {
      std::printf("%s: %d detection%s (%dx%d)\n", path.c_str(), reported, reported == 1 ? "" : "s",
                  w, h);
    }
    first_image = false;
    bool first_det = true;
    for (const core::TagDetection& d : set) {
      const core::TagPlacement* placed = layout.find(d.id);
      double size = placed != nullptr ? placed->size_m : 0.0;
      if (!have_config) size = kDefaultTagSize_m;
      core::TagPoseCandidates poses;
      const bool posed = size > 0.0 && core::solveTagPose(K, d.corners_px, size, poses);
      if (json) {
        std::printf(
            "%s\n    {\"id\": %d, \"hamming\": %d, \"decision_margin\": %.3f, "
            "\"corners\": [",
            first_det ? "" : ",", d.id, d.hamming, d.decision_margin);
        for (int c = 0; c < 4; ++c)
          std::printf("%s[%.4f, %.4f]", c ? ", " : "",
                      d.corners_px[static_cast<std::size_t>(c)].x(),
                      d.corners_px[static_cast<std::size_t>(c)].y());
        std::printf("]");
        if (size > 0.0) std::printf(", \"size_m\": %.4f", size);
        std::printf(", \"poses\": [");
        for (int k = 0; posed && k < poses.count; ++k) {
          const core::TagPoseCandidate& p = poses.candidates[static_cast<std::size_t>(k)];
          const core::Euler321 e = core::euler321FromRotation(p.R_CT);
          std::printf(
              "%s{\"rpy_deg\": [%.3f, %.3f, %.3f], \"t_m\": [%.4f, %.4f, %.4f], "
              "\"reprojection_rms_px\": %.4f}",
              k ? ", " : "", core::rad2deg(e.roll), core::rad2deg(e.pitch), core::rad2deg(e.yaw),
              p.t_CT.x(), p.t_CT.y(), p.t_CT.z(), p.reprojection_rms_px);
        }
        std::printf("]}");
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
      first_det = false;
    }
    if (json) std::printf("]}");
    if (reported > static_cast<int>(set.count))
      std::fprintf(stderr, "tagtruth detect: %s: %d detections, only the first %zu shown\n",
                   path.c_str(), reported, set.count);
  }
  if (json) std::printf("\n]}\n");
  return failures > 0 ? kExitFailure : kExitOk;
}

}  // namespace tagtruth::firmware
