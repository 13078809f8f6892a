// What the configuration means on this platform: the simulator's presets behind
// source = "sim", and the checks config/ asks of the platform while it parses
// (config/platform_checks.hpp). Part of the composition root (app/system.hpp).
#include <string>

#include "app/system.hpp"
#include "config/platform_checks.hpp"
#include "tagtruth/platform/linux/serial_port.hpp"
#include "tagtruth/platform/linux/udp_link.hpp"
#include "tagtruth/platform/linux/v4l2_camera.hpp"
#include "tagtruth/platform/sim/scenario.hpp"

namespace tagtruth::firmware {

platform::sim::TestbedScenario simScenario(const Config& config) {
  platform::sim::TestbedScenario s = config.camera.preset == "hard" ? platform::sim::hardScenario()
                                     : config.camera.preset == "fast"
                                         ? platform::sim::fastScenario()
                                         : platform::sim::defaultScenario();
  const CameraConfig& c = config.camera;
  core::CameraIntrinsics& K = s.intrinsics;
  // A new size without a new principal point keeps the point at the image centre.
  if (c.width || c.height) {
    const int w = c.width.value_or(K.width), h = c.height.value_or(K.height);
    K.cx += 0.5 * (w - K.width);
    K.cy += 0.5 * (h - K.height);
    K.width = w;
    K.height = h;
  }
  if (c.fx) K.fx = *c.fx;
  if (c.fy) K.fy = *c.fy;
  if (c.cx) K.cx = *c.cx;
  if (c.cy) K.cy = *c.cy;
  if (c.distortion) K.distortion = *c.distortion;
  if (c.fps) s.fps = *c.fps;
  s.imaging.readout_s = c.readout_s;
  if (config.tags_given) s.layout = config.tags;
  return s;
}

core::CameraIntrinsics cameraIntrinsics(const Config& config) {
  if (config.camera.kind == SourceKind::kSim) return simScenario(config).intrinsics;
  return configuredIntrinsics(config);
}

double cameraFps(const Config& config) {
  if (config.camera.kind == SourceKind::kSim) return simScenario(config).fps;
  return config.camera.fps.value_or(30.0);
}

core::TagLayout tagLayout(const Config& config) {
  if (config.tags_given) return config.tags;
  if (config.camera.kind == SourceKind::kSim) return simScenario(config).layout;
  return {};
}

std::optional<core::CameraIntrinsics> simulatorIntrinsics(const Config& config) {
  if (config.camera.kind != SourceKind::kSim) return std::nullopt;
  return simScenario(config).intrinsics;
}

std::optional<core::Mat3> simulatorCameraPlacement(const Config& config) {
  if (config.camera.kind != SourceKind::kSim) return std::nullopt;
  return simScenario(config).R_IC;
}

bool platformAcceptsPixelFormat(const std::string& name) {
  platform::V4l2PixelFormat parsed{};
  return platform::parseV4l2PixelFormat(name, parsed);
}

bool platformAcceptsUdpDestination(const std::string& destination, int default_port,
                                   std::string& why) {
  std::string host;
  int port = 0;
  return platform::parseHostPort(destination, default_port, host, port, why);
}

bool platformAcceptsSerialBaud(int baud) {
  speed_t speed{};
  return platform::baudToSpeed(baud, speed);
}

}  // namespace tagtruth::firmware
