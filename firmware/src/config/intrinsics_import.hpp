// Camera intrinsics from the calibration files people already have:
//   - ROS camera_info YAML (camera_calibration_parsers' format: image_width, image_height,
//     camera_name, camera_matrix {rows, cols, data}, distortion_model,
//     distortion_coefficients {rows, cols, data}), and the `rostopic echo` form of the
//     message (width, height, K: [9], D: [n], distortion_model);
//   - OpenCV calibration YAML (cv::FileStorage: a `%YAML:1.0` first line, matrices as
//     `!!opencv-matrix` maps with rows, cols, dt, data; camera_matrix / cameraMatrix,
//     distortion_coefficients / dist_coeffs / distCoeffs, image_width / image_height).
// Both use OpenCV's pixel convention (pixel centres at integer coordinates) and the
// [k1 k2 p1 p2 k3] distortion model, like tagtruth (DESIGN.md).
//
// Errors name the file, the line (1-based) and the field.
#pragma once

#include <string>

#include "tagtruth/core/geometry/camera_model.hpp"

namespace tagtruth::firmware {

struct ImportedIntrinsics {
  core::CameraIntrinsics intrinsics;
  std::string format;       // "ROS camera_info" or "OpenCV"
  std::string camera_name;  // camera_name when the file has one
};

[[nodiscard]] bool parseIntrinsicsYaml(const std::string& text, const std::string& path,
                                       ImportedIntrinsics& out, std::string& error);
[[nodiscard]] bool importIntrinsicsFile(const std::string& path, ImportedIntrinsics& out,
                                        std::string& error);

}  // namespace tagtruth::firmware
