// Where a tag of the layout should appear in the image, from a predicted body pose
// (R_CB, t_CB): the four corners of its black square projected through the camera model
// (DESIGN.md frames: corner i is T point (-s/2,-s/2), (+s/2,-s/2), (+s/2,+s/2),
// (-s/2,+s/2), the detector's order), how large it is, and whether its printed face is
// towards the camera. The tracking detector searches a padded box around them.
//
// Pure geometry, fixed-size, no heap.
#pragma once

#include <array>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"

namespace tagtruth::core {

struct ProjectedTag {
  std::array<Vec2, 4> corners_px{Vec2::Zero(), Vec2::Zero(), Vec2::Zero(), Vec2::Zero()};
  Vec2 min_px = Vec2::Zero();  // bounding box of the corners (OpenCV pixel convention)
  Vec2 max_px = Vec2::Zero();
  double min_edge_px = 0.0;  // shortest of the four projected edges
  // Cosine of the angle between the tag's outward normal and the direction from the tag
  // to the camera: 1 face on, 0 edge on, < 0 the back of the tag.
  double facing_cos = 0.0;
  double depth_m = 0.0;  // z of the tag centre in C
};

// Projects the tag's corners with the body at (R_CB, t_CB). False when a corner is
// behind the camera (out is then unusable).
[[nodiscard]] bool projectTag(const CameraIntrinsics& K, const TagPlacement& tag, const Mat3& R_CB,
                              const Vec3& t_CB, ProjectedTag& out);

// Edge of a tag of size_m seen face on at depth_m, in pixels (pinhole, the smaller of fx
// and fy): what sizes the full-frame search's decimation and the "too small" warning.
[[nodiscard]] double faceOnTagPx(const CameraIntrinsics& K, double size_m, double depth_m);

}  // namespace tagtruth::core
