#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "config/intrinsics_import.hpp"

using namespace tagtruth::firmware;

namespace {

// As written by ROS camera_calibration_parsers (writeCalibrationYml).
const char* kRosYaml = R"(image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [812.5, 0, 319.25, 0, 810.75, 241.5, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.12, 0.08, 0.001, -0.0005, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [800, 0, 320, 0, 0, 800, 240, 0, 0, 0, 1, 0]
)";

// As written by cv::FileStorage (OpenCV's calibration sample).
const char* kOpenCvYaml = R"(%YAML:1.0
---
calibration_time: "Sat 12 Dec 2026 10:00:00 UTC"
image_width: 1280
image_height: 720
flags: 0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 9.2015e+02, 0., 6.3950e+02, 0., 9.1990e+02, 3.5925e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -1.1e-01, 9.0e-02, 1.0e-03, -2.0e-03, -3.0e-02 ]
avg_reprojection_error: 0.21
)";

bool parse(const std::string& text, ImportedIntrinsics& out, std::string& err) {
  return parseIntrinsicsYaml(text, "cam.yaml", out, err);
}

}  // namespace

TEST(IntrinsicsImport, RosCameraInfo) {
  ImportedIntrinsics out;
  std::string err;
  ASSERT_TRUE(parse(kRosYaml, out, err)) << err;
  EXPECT_EQ(out.format, "ROS camera_info");
  EXPECT_EQ(out.camera_name, "narrow_stereo");
  EXPECT_EQ(out.intrinsics.width, 640);
  EXPECT_EQ(out.intrinsics.height, 480);
  EXPECT_DOUBLE_EQ(out.intrinsics.fx, 812.5);
  EXPECT_DOUBLE_EQ(out.intrinsics.fy, 810.75);
  EXPECT_DOUBLE_EQ(out.intrinsics.cx, 319.25);
  EXPECT_DOUBLE_EQ(out.intrinsics.cy, 241.5);
  EXPECT_DOUBLE_EQ(out.intrinsics.distortion[0], -0.12);
  EXPECT_DOUBLE_EQ(out.intrinsics.distortion[3], -0.0005);
}

TEST(IntrinsicsImport, RosMessageEchoForm) {
  const char* text = R"(header:
  frame_id: camera
height: 720
width: 1280
distortion_model: rational_polynomial
D: [0.1, -0.2, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0]
K: [900.0, 0.0, 640.0, 0.0, 901.0, 360.0, 0.0, 0.0, 1.0]
)";
  ImportedIntrinsics out;
  std::string err;
  ASSERT_TRUE(parse(text, out, err)) << err;
  EXPECT_EQ(out.intrinsics.width, 1280);
  EXPECT_DOUBLE_EQ(out.intrinsics.fy, 901.0);
  EXPECT_DOUBLE_EQ(out.intrinsics.distortion[4], 0.05);
}

TEST(IntrinsicsImport, OpenCvFileStorage) {
  ImportedIntrinsics out;
  std::string err;
  ASSERT_TRUE(parse(kOpenCvYaml, out, err)) << err;
  EXPECT_EQ(out.format, "OpenCV");
  EXPECT_EQ(out.intrinsics.width, 1280);
  EXPECT_DOUBLE_EQ(out.intrinsics.fx, 920.15);
  EXPECT_DOUBLE_EQ(out.intrinsics.cy, 359.25);
  EXPECT_DOUBLE_EQ(out.intrinsics.distortion[4], -0.03);
}

TEST(IntrinsicsImport, ErrorsNameFileLineAndField) {
  ImportedIntrinsics out;
  std::string err;
  // Syntax error: unclosed flow sequence.
  EXPECT_FALSE(parse("image_width: 640\ncamera_matrix: [1, 2\n", out, err));
  EXPECT_NE(err.find("cam.yaml:"), std::string::npos) << err;
  EXPECT_NE(err.find("YAML syntax error"), std::string::npos) << err;

  std::string t = kRosYaml;
  t.replace(t.find("812.5"), 5, "eight");
  EXPECT_FALSE(parse(t, out, err));
  EXPECT_NE(err.find("cam.yaml:7: camera_matrix.data[0]: expected a number, got \"eight\""),
            std::string::npos)
      << err;

  t = kRosYaml;
  t.replace(t.find(", 0, 0, 1]"), 10, "]");
  EXPECT_FALSE(parse(t, out, err));
  EXPECT_NE(err.find("camera_matrix.data: expected rows x cols = 9 numbers, got 6"),
            std::string::npos)
      << err;

  t = kRosYaml;
  t.replace(t.find("plumb_bob"), 9, "equidistant");
  EXPECT_FALSE(parse(t, out, err));
  EXPECT_NE(err.find("cam.yaml:8: distortion_model: 'equidistant' is not supported"),
            std::string::npos)
      << err;

  t = kRosYaml;
  t.erase(0, t.find('\n') + 1);  // no image_width
  EXPECT_FALSE(parse(t, out, err));
  EXPECT_NE(err.find("image_width: missing"), std::string::npos) << err;

  EXPECT_FALSE(parse("- just\n- a list\n", out, err));
  EXPECT_NE(err.find("expected a YAML mapping"), std::string::npos) << err;

  EXPECT_FALSE(parse("image_width: 640\nimage_height: 480\n", out, err));
  EXPECT_NE(err.find("camera_matrix: missing"), std::string::npos) << err;

  t = kRosYaml;
  t.replace(t.find("0.0]"), 4, "0.0, 0.3, 0, 0]");  // 8 coefficients, k4 != 0
  t.replace(t.find("cols: 5"), 7, "cols: 8");
  EXPECT_FALSE(parse(t, out, err));
  EXPECT_NE(err.find("coefficient 5 is non-zero"), std::string::npos) << err;
}

TEST(IntrinsicsImport, MissingFileIsNamed) {
  ImportedIntrinsics out;
  std::string err;
  EXPECT_FALSE(importIntrinsicsFile("/nonexistent/cam.yaml", out, err));
  EXPECT_NE(err.find("/nonexistent/cam.yaml: cannot read the intrinsics file"), std::string::npos)
      << err;
  const std::string path = "/tmp/tagtruth-intrinsics-" + std::to_string(::getpid()) + ".yaml";
  std::ofstream(path) << kOpenCvYaml;
  EXPECT_TRUE(importIntrinsicsFile(path, out, err)) << err;
  std::filesystem::remove(path);
}

TEST(IntrinsicsImport, AbsurdFocalLengthsAreARangeError) {
  for (const char* fx : {"1e-300", "1e300", "0.5"}) {
    std::string text = kRosYaml;
    text.replace(text.find("812.5"), 5, fx);
    ImportedIntrinsics out;
    std::string err;
    EXPECT_FALSE(parse(text, out, err)) << fx;
    EXPECT_NE(err.find("focal lengths must be within 1..1e6 px"), std::string::npos) << err;
  }
}
