// examples/tagtruth.toml, the commented configuration the README points a new user to,
// parsed by the real configuration parser: it must load, say what its comments say, and
// every key it shows commented out must be a real key with a valid value.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "app/system.hpp"
#include "config/config.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::firmware {
namespace {

const std::filesystem::path kExample =
    std::filesystem::path(TAGTRUTH_SOURCE_DIR) / "examples" / "tagtruth.toml";

std::string slurp(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(ExampleConfig, LoadsAndSaysWhatItsCommentsSay) {
  Config c;
  std::string error;
  ASSERT_TRUE(loadConfig(kExample.string(), c, error)) << error;

  // A USB webcam through V4L2 at 1280x720, 30 fps, MJPEG, with focus and exposure fixed.
  EXPECT_EQ(c.camera.kind, SourceKind::kV4l2);
  EXPECT_EQ(c.camera.location, "/dev/video0");
  EXPECT_EQ(c.camera.width, 1280);
  EXPECT_EQ(c.camera.height, 720);
  EXPECT_EQ(cameraFps(c), 30.0);
  EXPECT_EQ(c.camera.pixel_format, "MJPG");
  EXPECT_EQ(c.camera.focus_absolute, 0);
  EXPECT_EQ(c.camera.exposure_100us, 80);
  EXPECT_FALSE(c.camera.gain.has_value());
  // The intrinsics are left to the calibration store (all four commented out).
  EXPECT_FALSE(intrinsicsKnown(c));
  // V4L2 captures on its own thread unless told otherwise.
  EXPECT_FALSE(c.camera.threaded.has_value());

  EXPECT_EQ(c.detector.family, "tag36h11");

  // Three tags: two upright on the +x face, one face up on top.
  ASSERT_EQ(tagLayout(c).size(), 3u);
  const core::TagPlacement* side = c.tags.find(4);
  ASSERT_NE(side, nullptr);
  EXPECT_DOUBLE_EQ(side->size_m, 0.100);
  EXPECT_TRUE(side->p_B.isApprox(core::Vec3(0.20, -0.10, -0.20)));
  // Its face looks along +x_B (z_T = +x_B) and its printed "up" is up (y_T = -z_B).
  EXPECT_TRUE(side->R_BT.col(2).isApprox(core::Vec3(1, 0, 0)));
  EXPECT_TRUE(side->R_BT.col(1).isApprox(core::Vec3(0, 0, -1)));
  const core::TagPlacement* top = c.tags.find(0);
  ASSERT_NE(top, nullptr);
  EXPECT_DOUBLE_EQ(top->size_m, 0.120);
  // Face up: z_T = -z_B.
  EXPECT_TRUE(top->R_BT.col(2).isApprox(core::Vec3(0, 0, -1), 1e-12));

  EXPECT_EQ(c.calibration.store, "tagtruth-calibration.img");
  EXPECT_FALSE(c.calibration.camera_frame);
  EXPECT_FALSE(c.calibration.R_inertial_camera.has_value());

  // One output: the native packet, version 1 (what the README's Python reader takes),
  // over UDP to the default port. The serial output is commented out.
  ASSERT_EQ(c.outputs.size(), 1u);
  EXPECT_EQ(c.outputs[0].kind, "udp");
  EXPECT_EQ(c.outputs[0].format, "native");
  EXPECT_EQ(c.outputs[0].destination, "127.0.0.1:47800");
  EXPECT_EQ(c.outputs[0].packet_version, 1);

  EXPECT_TRUE(c.liveview.enabled);
  EXPECT_EQ(c.liveview.bind_address, "0.0.0.0");
  EXPECT_EQ(c.liveview.port, 8080);
  EXPECT_TRUE(c.liveview.token.empty());  // actions refused until a token is set

  // What the file leaves out keeps the defaults.
  const Config d = defaultConfig();
  EXPECT_EQ(c.pivot.enabled, d.pivot.enabled);
  EXPECT_EQ(c.filter.model_mixture, d.filter.model_mixture);
}

// The commented-out settings are there to be switched on: uncommented, every one must be
// a key the parser knows, with a value it accepts.
// A commented-out setting, without its "# ": "key = value" (key of [a-z_]) or a
// "[section]" / "[[section]]" header (names of [a-z_.]).
bool isSettingLine(const std::string& s) {
  auto nameChar = [](char c, bool dots) {
    return (c >= 'a' && c <= 'z') || c == '_' || (dots && c == '.');
  };
  if (!s.empty() && s.front() == '[') {
    const bool dbl = s.rfind("[[", 0) == 0;
    const std::size_t open = dbl ? 2 : 1;
    if (s.size() < 2 * open + 1 || s.compare(s.size() - open, open, dbl ? "]]" : "]") != 0)
      return false;
    for (std::size_t i = open; i < s.size() - open; ++i)
      if (!nameChar(s[i], true)) return false;
    return true;
  }
  std::size_t i = 0;
  while (i < s.size() && nameChar(s[i], false)) ++i;
  return i > 0 && s.compare(i, 3, " = ") == 0;
}

TEST(ExampleConfig, EveryCommentedOutSettingIsAValidKey) {
  const std::string text = slurp(kExample);
  ASSERT_FALSE(text.empty()) << kExample;
  std::istringstream in(text);
  std::string line, uncommented;
  int switched_on = 0;
  while (std::getline(in, line)) {
    const std::string body = line.rfind("# ", 0) == 0 ? line.substr(2) : std::string();
    if (isSettingLine(body)) {
      uncommented += body + "\n";
      ++switched_on;
    } else {
      uncommented += line + "\n";
    }
  }
  EXPECT_GE(switched_on, 15);  // the intrinsics, time, serial output, token, ...
  Config c;
  std::string error;
  ASSERT_TRUE(parseConfig(uncommented, kExample.string(), c, error)) << error << "\n"
                                                                     << uncommented;
  EXPECT_TRUE(intrinsicsKnown(c));
  EXPECT_EQ(c.camera.fx, 930.0);
  EXPECT_EQ(c.camera.gain, 64);
  EXPECT_EQ(c.detector.threads, 2);
  ASSERT_EQ(c.outputs.size(), 2u);
  EXPECT_EQ(c.outputs[0].packet_version, 2);
  EXPECT_EQ(c.outputs[1].kind, "serial");
  EXPECT_EQ(c.outputs[1].destination, "/dev/ttyUSB0");
  EXPECT_EQ(c.outputs[1].rate_divider, 2);
  EXPECT_FALSE(c.liveview.token.empty());
}

}  // namespace
}  // namespace tagtruth::firmware
