// Browser test (docs/live-view.md): Debian's headless Chromium, driven by playwright-core
// (tests/browser/live_page.mjs), loads the live page from the running simulated box (the
// built `tagtruth run` on the built-in simulated testbed, its [liveview] from a config
// file), sees the image update and the read-outs change, takes a screenshot, and saves a
// photo with the button. Skips when chromium, node or the npm package cannot be had.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "app/system.hpp"
#include "config/config.hpp"
#include "recording/jpeg_codec.hpp"
#include "tagtruth_process.hpp"

namespace tagtruth::firmware {
namespace {

bool have(const char* tool) {
  return std::system((std::string("command -v ") + tool + " >/dev/null 2>&1").c_str()) == 0;
}

TEST(Browser, PageLoadsUpdatesAndSavesAPhoto) {
  if (!have("chromium") || !have("node") || !have("npm"))
    GTEST_SKIP() << "chromium, node or npm missing (scripts/setup.sh installs chromium)";
  // The npm tool goes into the build folder, from the committed lock file.
  const std::string src = std::string(TAGTRUTH_SOURCE_DIR) + "/tests/browser";
  const std::string work = std::string(TAGTRUTH_BINARY_DIR) + "/browser-test";
  ASSERT_EQ(std::system(("mkdir -p " + work + " && cp " + src + "/package.json " + src +
                         "/package-lock.json " + src + "/live_page.mjs " + work)
                            .c_str()),
            0);
  if (access((work + "/node_modules/playwright-core/package.json").c_str(), F_OK) != 0 &&
      std::system(("cd " + work + " && npm ci --no-audit --no-fund >npm.log 2>&1").c_str()) != 0)
    GTEST_SKIP() << "npm ci failed (no network?), see " << work << "/npm.log";

  char tmpl[] = "/tmp/tagtruth_browser_XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  const std::string token = "browser-token";
  const std::string capture_dir = dir + "/captures";
  const std::string config_path = dir + "/box.toml";
  std::ofstream(config_path) << "[liveview]\nbind = \"127.0.0.1\"\nport = 0\ntoken = \"" << token
                             << "\"\ncapture_dir = \"" << capture_dir << "\"\nstream_width = 640\n";
  const core::CameraIntrinsics K = cameraIntrinsics(defaultConfig());
  testing::TagtruthProcess box({"run", "--config", config_path});
  const int port = std::atoi(box.lineAfter("live view: http://127.0.0.1:", 60000).c_str());
  ASSERT_GT(port, 0) << box.output();

  const std::string shot = std::string(TAGTRUTH_BINARY_DIR) + "/browser-test/live_page.png";
  std::remove(shot.c_str());
  const std::string cmd = "node " + work +
                          "/live_page.mjs http://127.0.0.1:" + std::to_string(port) + "/ " + token +
                          " " + shot + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  char buf[4096];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  const int rc = pclose(p);
  std::printf("browser: %s\nscreenshot: %s\n", out.c_str(), shot.c_str());
  EXPECT_EQ(WEXITSTATUS(rc), 0) << out;
  EXPECT_NE(out.find("\"imageChanged\":true"), std::string::npos) << out;
  EXPECT_NE(out.find("\"readoutsChanged\":true"), std::string::npos) << out;
  EXPECT_NE(out.find("\"wrongToken\":\"error 403: wrong token\""), std::string::npos) << out;

  // The photo the button saved is a full-size JPEG in the capture folder.
  const std::size_t key = out.find("\"photo\":\"");
  ASSERT_NE(key, std::string::npos) << out;
  const std::string photo = out.substr(key + 9, out.find('"', key + 9) - key - 9);
  EXPECT_EQ(photo.rfind(capture_dir + "/photo_overlay_", 0), 0u) << photo;
  std::ifstream in(photo, std::ios::binary);
  const std::vector<std::uint8_t> jpeg{std::istreambuf_iterator<char>(in),
                                       std::istreambuf_iterator<char>()};
  int w = 0, h = 0;
  EXPECT_TRUE(jpegDimensions(jpeg.data(), jpeg.size(), w, h));
  EXPECT_EQ(w, K.width);  // photos are full size
  struct stat st {};
  EXPECT_EQ(stat(shot.c_str(), &st), 0);
  EXPECT_GT(st.st_size, 10000);
  // The box shuts down cleanly on SIGINT with the page still served until then.
  box.signal(SIGINT);
  EXPECT_EQ(box.wait(), 0) << box.output();
  EXPECT_NE(box.output().find("stopped: "), std::string::npos) << box.output();
  std::system(("rm -rf " + dir).c_str());
}

}  // namespace
}  // namespace tagtruth::firmware
