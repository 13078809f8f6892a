// Pinhole camera with OpenCV's distortion model [k1 k2 p1 p2 k3] (DESIGN.md).
//
// Frame C: x right, y down, z along the optical axis. Pixel centres at integer
// coordinates (OpenCV convention). AprilTag's detections sit +0.5 px from this
// convention: use fromAprilTagPixel() before anything else.
#pragma once

#include <array>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

// Physical bounds on pinhole intrinsics, in pixels: a focal length under 1 px or over
// 10^6 px (a 16384 px wide sensor behind a 1 degree lens is 0.47 x 10^6) is a typing or
// unit error, and gives nothing but "0 measured" downstream; so is a principal point
// farther than that from the image.
inline constexpr double kMinFocalPx = 1.0;
inline constexpr double kMaxFocalPx = 1e6;
inline constexpr double kMaxPrincipalPointPx = 1e6;

struct CameraIntrinsics {
  int width = 1280;
  int height = 720;
  double fx = 920.0;
  double fy = 920.0;
  double cx = 639.5;
  double cy = 359.5;
  std::array<double, 5> distortion{};  // k1 k2 p1 p2 k3

  [[nodiscard]] bool hasDistortion() const {
    for (double d : distortion)
      if (d != 0.0) return true;
    return false;
  }
};

// AprilTag pixel convention (pixel centres at +0.5) -> OpenCV convention.
[[nodiscard]] inline Vec2 fromAprilTagPixel(double x, double y) {
  return {x - 0.5, y - 0.5};
}

// Normalised image coordinates (x/z, y/z) -> distorted normalised coordinates.
[[nodiscard]] Vec2 distortNormalized(const CameraIntrinsics& K, const Vec2& xn);

// Pixel (OpenCV convention, distorted) -> undistorted normalised coordinates.
// Iterative inversion of the distortion model, as cv::undistortPoints does.
[[nodiscard]] Vec2 undistortPixel(const CameraIntrinsics& K, const Vec2& px);

// Point in C -> pixel (OpenCV convention), with distortion. Points with z <= 0 are
// behind the camera: returns false and leaves px unchanged.
[[nodiscard]] bool projectPoint(const CameraIntrinsics& K, const Vec3& p_C, Vec2& px);

// Undistorted normalised coordinates -> pixel with distortion.
[[nodiscard]] Vec2 normalizedToPixel(const CameraIntrinsics& K, const Vec2& xn);

}  // namespace tagtruth::core
