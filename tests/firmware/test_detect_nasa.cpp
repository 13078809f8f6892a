// `tagtruth detect` on real photographs (shared/testdata/apriltag-nasa, see its README):
// tag36h11, decimate 1, refine_edges off and no refit of the corners (edge_search_px 0: the
// library's as they come); the reference corners are in AprilTag's pixel convention, so after the
// 0.5 px shift to OpenCV's they must match ours within 0.1 px.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "tagtruth_process.hpp"

namespace {

namespace fs = std::filesystem;

struct Det {
  int id = -1;
  std::array<double, 8> c{};
};

std::vector<Det> readReference(const fs::path& txt) {
  std::vector<Det> out;
  std::ifstream in(txt);
  std::string line;
  while (std::getline(in, line)) {
    Det d;
    if (std::sscanf(line.c_str(), "%d, (%lf %lf), (%lf %lf), (%lf %lf), (%lf %lf)", &d.id, &d.c[0],
                    &d.c[1], &d.c[2], &d.c[3], &d.c[4], &d.c[5], &d.c[6], &d.c[7]) == 9) {
      for (double& v : d.c) v -= 0.5;  // AprilTag -> OpenCV pixel convention
      out.push_back(d);
    }
  }
  return out;
}

TEST(DetectNasa, ReproducesTheLibrarysReferenceCorners) {
  const fs::path data = fs::path(TAGTRUTH_TEST_DATA_DIR) / "apriltag-nasa";
  if (!fs::is_directory(data))
    GTEST_SKIP() << data << " is absent: the NASA photographs are not here";
  const fs::path cfg = fs::temp_directory_path() / "tagtruth_nasa_detect.toml";
  {
    std::ofstream f(cfg);
    f << "[detector]\nfamily = \"tag36h11\"\ndecimate = 1\nrefine_edges = false\nedge_search_px = "
         "0\n";
  }
  std::vector<fs::path> images;
  for (const auto& e : fs::directory_iterator(data))
    if (e.path().extension() == ".jpg") images.push_back(e.path());
  std::sort(images.begin(), images.end());
  ASSERT_EQ(images.size(), 3u);

  int total = 0, matched = 0;
  for (const fs::path& img : images) {
    const std::string cmd = tagtruth::testing::tagtruthCommand() + " detect --config " +
                            cfg.string() + " " + img.string();
    FILE* p = popen(cmd.c_str(), "r");
    ASSERT_NE(p, nullptr);
    std::vector<Det> ours;
    char buf[1024];
    while (std::fgets(buf, sizeof(buf), p) != nullptr) {
      Det d;
      int ham = 0;
      double margin = 0;
      if (std::sscanf(buf,
                      "  tag %d: hamming %d margin %lf corners %lf %lf %lf %lf %lf %lf %lf %lf",
                      &d.id, &ham, &margin, &d.c[0], &d.c[1], &d.c[2], &d.c[3], &d.c[4], &d.c[5],
                      &d.c[6], &d.c[7]) == 11)
        ours.push_back(d);
    }
    ASSERT_EQ(pclose(p), 0) << cmd;
    fs::path txt = img;
    txt.replace_extension(".txt");
    const std::vector<Det> ref = readReference(txt);
    int here = 0;
    for (const Det& r : ref) {
      for (const Det& o : ours) {
        if (o.id != r.id) continue;
        bool all = true;
        for (int k = 0; k < 8; ++k) all = all && std::abs(o.c[k] - r.c[k]) <= 0.1;
        if (all) {
          ++here;
          break;
        }
      }
    }
    std::printf("%s: %d of %zu reference detections matched within 0.1 px (%zu detected)\n",
                img.filename().c_str(), here, ref.size(), ours.size());
    total += static_cast<int>(ref.size());
    matched += here;
  }
  std::printf("NASA photographs: %d of %d reference detections matched (libturbojpeg decoder)\n",
              matched, total);
  EXPECT_EQ(total, 47);
  EXPECT_GE(matched, 44);
  fs::remove(cfg);
}

}  // namespace
