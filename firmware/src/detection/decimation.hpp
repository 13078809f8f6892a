// decimate = "auto": how far the full-frame search may decimate, from the intrinsics, the
// tag sizes and the measured distance of each tag (the last pose), and whether the tags
// are too small to detect reliably at any setting (and what would fix it).
//
// The AprilTag library finds quads on the 1/decimate image: DESIGN.md measured tags of
// about 20 px lost at decimate 2, i.e. 10 px in the decimated image. The full-frame search
// therefore keeps the smallest tag, seen face on, at kMinDecimatedTagPx or more in the
// decimated image; the regions of interest always work at full resolution. Below
// kMinDetectableTagPx at full resolution (a tag36h11 cell under 1.5 px) detection is
// unreliable whatever the setting.
#pragma once

#include <cstddef>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"

namespace tagtruth::firmware {

inline constexpr double kMinDecimatedTagPx = 16.0;
inline constexpr double kMinDetectableTagPx = 12.0;

struct TagSizeAdvice {
  bool known = false;        // computed from a pose
  int smallest_id = -1;      // the layout tag that is smallest in the image, face on
  double smallest_px = 0.0;  // its edge, face on, at its distance (px)
  double distance_m = 0.0;   // its distance along the optical axis
  double size_m = 0.0;       // its printed size
  double decimate = 1.0;     // for the full-frame search
  bool too_small = false;    // smallest_px < kMinDetectableTagPx
};

// From the body pose (R_CB, t_CB): the smallest tag's face-on size and the decimation.
[[nodiscard]] TagSizeAdvice adviseTagSize(const core::CameraIntrinsics& K,
                                          const core::TagLayout& layout, const core::Mat3& R_CB,
                                          const core::Vec3& t_CB);

// One line for the start-up messages and the live page, e.g.
// "tags 14-22 px (smallest: id 3, 0.080 m at 2.70 m): full-frame search at decimate 1"
// and, when too small, what would fix it. Written into out (snprintf: no heap).
void describeTagSize(const TagSizeAdvice& advice, char* out, std::size_t capacity);

}  // namespace tagtruth::firmware
