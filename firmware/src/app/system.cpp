#include "app/system.hpp"

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "app/output_links.hpp"
#include "app/system_devices.hpp"
#include "calibration/calibration_resolve.hpp"
#include "calibration/calibration_store_access.hpp"
#include "calibration/stored_pivot.hpp"
#include "tagtruth/platform/linux/device_list.hpp"
#include "tagtruth/platform/linux/realtime.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/replay/image_decode.hpp"
#include "tagtruth/platform/replay/replay_camera.hpp"
#ifdef TAGTRUTH_HAVE_LIBCAMERA
#include "tagtruth/platform/libcamera/libcamera_camera.hpp"
#endif

namespace tagtruth::firmware {

static_assert(kDefaultMaxImagePixels == platform::kDefaultMaxImagePixels,
              "[camera] max_pixels' default is the image decoder's");

namespace {

// The banner's and the run metadata's words for where the loop's intrinsics came from.
std::string intrinsicsOriginText(IntrinsicsSource source) {
  switch (source) {
    case IntrinsicsSource::kFile:
      return "the intrinsics file";
    case IntrinsicsSource::kConfig:
      return "the configuration";
    case IntrinsicsSource::kSimulator:
      return "the simulator's camera";
    case IntrinsicsSource::kStore:
      return "the stored calibration record";
    case IntrinsicsSource::kDefaults:
      break;
  }
  return "DEFAULTS (no fx, fy, cx, cy in [camera]): poses will be off";
}

}  // namespace

platform::RealtimeOptions toRealtimeOptions(const ThreadRealtimeConfig& c) {
  platform::RealtimeOptions o;
  o.fifo_priority = c.fifo_priority;
  o.lock_memory = c.lock_memory;
  o.cpu = c.cpu;
  return o;
}

bool makePipelineParts(const Config& config, const RunSetup& setup, PipelineParts& parts,
                       std::string& banner, std::string& error) {
  if (!checkTagLayout(config, error)) return false;
  ResolvedCalibration cal;
  if (!resolveCalibration(config, simulatorCameraPlacement(config), setup.camera_frame, cal, error))
    return false;

  CameraFactoryOptions co;
  co.realtime = setup.realtime;
  co.max_frames = setup.max_frames;
  co.replay_directory = setup.replay_directory;
  CameraHandle cam = makeCamera(config, co, error);
  if (!cam.camera) return false;

  parts.camera = std::move(cam.camera);
  IntrinsicsCandidates candidates;
  candidates.simulator = simulatorIntrinsics(config);
  candidates.stored = cal.stored_intrinsics;
  const ChosenIntrinsics chosen = chooseIntrinsics(config, candidates);
  parts.intrinsics = chosen.K;
  const std::string intrinsics_origin = intrinsicsOriginText(chosen.source);
  parts.layout = tagLayout(config);
  parts.R_IC = cal.R_IC;
  parts.calibrated = cal.calibrated;
  parts.detector = config.detector;
  parts.filter = config.filter;
  parts.measurement_noise = config.measurement_noise;
  parts.outputs = config.outputs;
  static PlatformOutputLinks platform_links;  // stateless: one serves every pipeline
  parts.output_links = &platform_links;
  parts.csv_path = setup.csv_path;
  parts.lag_frames = config.lag_frames;
  parts.time_offset_s = config.camera.time_offset_s;
  parts.readout_s = config.camera.readout_s;
  parts.pivot = config.pivot;
  const bool replaying =
      !setup.replay_directory.empty() || config.camera.kind == SourceKind::kReplay;
  parts.capture_on_loop_clock =
      !replaying && (config.camera.kind != SourceKind::kSim || setup.realtime);
  parts.description.pivot_origin =
      config.pivot.body_m ? PivotOrigin::kConfig : PivotOrigin::kLearnt;
  parts.learn_beside_given_pivot = config.pivot.body_m && config.pivot.refine;
  std::string pivot_line;
  if (storedPivotApplies(config, cal, replaying)) {
    const core::RecordPivot& stored = *cal.stored->pivot;
    parts.pivot.body_m = stored.p_B;
    parts.pivot.camera_m = stored.p_C;
    parts.pivot.covariance = stored.cov;
    parts.description.pivot_origin = PivotOrigin::kStore;
    parts.learn_beside_given_pivot = true;
    const core::Vec3 sb = stored.cov.diagonal().head<3>().cwiseSqrt() * 1e3;
    const core::Vec3 sc = stored.cov.diagonal().tail<3>().cwiseSqrt() * 1e3;
    char text[320];
    std::snprintf(text, sizeof(text),
                  "pivot: from the calibration store (learnt from %u frames by a run that ended "
                  "%s; sigma p_B %.2f %.2f %.2f mm, p_C %.2f %.2f %.2f mm): held from the first "
                  "frame and watched, this run's own fit used once tighter\n",
                  static_cast<unsigned>(stored.frames),
                  calibrationTimeText(stored.learnt_unix_s).c_str(), sb.x(), sb.y(), sb.z(), sc.x(),
                  sc.y(), sc.z());
    pivot_line = text;
  }

  parts.description.calibration = cal;
  parts.description.intrinsics_origin = intrinsics_origin;
  parts.description.camera = cam.description;
  char line[256];
  banner = "camera: " + cam.description + "\n";
  std::snprintf(line, sizeof(line), "intrinsics: %dx%d fx %.1f fy %.1f cx %.1f cy %.1f (%s)\n",
                parts.intrinsics.width, parts.intrinsics.height, parts.intrinsics.fx,
                parts.intrinsics.fy, parts.intrinsics.cx, parts.intrinsics.cy,
                intrinsics_origin.c_str());
  banner += line;
  char decimate[64];
  if (config.detector.decimate == kDecimateAuto) {
    std::snprintf(decimate, sizeof(decimate), "decimate auto");
  } else {
    std::snprintf(decimate, sizeof(decimate), "decimate %.3g", config.detector.decimate);
  }
  std::snprintf(line, sizeof(line), "tags: %zu in the layout (%s), family %s, %s, %s\n",
                parts.layout.size(), config.tags_given ? "[[tags]]" : "the simulator's",
                config.detector.family.c_str(), decimate,
                config.detector.tracking ? "tracking" : "full-frame search every frame");
  banner += line;
  banner += "calibration: " + cal.origin + "\n";
  banner += pivot_line;
  return true;
}

void applyLoopRealtime(const RealtimeConfig& realtime, std::FILE* out) {
  const platform::RealtimeOptions rt = toRealtimeOptions(realtime.loop);
  if (rt.fifo_priority > 0 || rt.lock_memory || rt.cpu >= 0) {
    std::string report;
    const bool all = platform::applyRealtime(rt, report);
    std::fprintf(out, "%s\n%s", report.c_str(),
                 all ? "" : "realtime: not every [realtime] option applied; running without it\n");
  }
}

bool decodeGreyImage(const std::string& path, std::vector<std::uint8_t>& pixels, int& width,
                     int& height, std::string& error, std::int64_t max_pixels) {
  return platform::loadGreyImage(path, pixels, width, height, error, max_pixels);
}

std::vector<std::string> videoDevices() {
  return platform::listVideoDevices("/dev");
}

int listCameras(const std::vector<std::string>& paths, bool libcamera, std::FILE* out) {
  return listCameras(platform::systemV4l2Io(), paths, libcamera, out);
}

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

System::System(const Config& config)
    : config_(config), clock_(std::make_unique<platform::SystemClock>()) {}

System::~System() = default;

void System::applyLoopRealtime(std::FILE* out) const {
  firmware::applyLoopRealtime(config_.realtime, out);
}

}  // namespace tagtruth::firmware
