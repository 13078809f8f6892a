#include "detection/decimation.hpp"

#include <cmath>
#include <cstdio>

#include "tagtruth/core/geometry/tag_projection.hpp"

namespace tagtruth::firmware {

TagSizeAdvice adviseTagSize(const core::CameraIntrinsics& K, const core::TagLayout& layout,
                            const core::Mat3& R_CB, const core::Vec3& t_CB) {
  TagSizeAdvice a;
  for (const core::TagPlacement& tag : layout) {
    core::Vec3 centre_C;
    centre_C.noalias() = R_CB * tag.p_B;
    centre_C += t_CB;
    const double px = core::faceOnTagPx(K, tag.size_m, centre_C.z());
    if (!(px > 0.0)) continue;
    if (!a.known || px < a.smallest_px) {
      a.known = true;
      a.smallest_px = px;
      a.smallest_id = tag.id;
      a.distance_m = centre_C.z();
      a.size_m = tag.size_m;
    }
  }
  if (!a.known) return a;
  a.decimate = 1.0;
  for (const double d : {4.0, 3.0, 2.0, 1.5}) {
    if (a.smallest_px / d >= kMinDecimatedTagPx) {
      a.decimate = d;
      break;
    }
  }
  a.too_small = a.smallest_px < kMinDetectableTagPx;
  return a;
}

void describeTagSize(const TagSizeAdvice& a, char* out, std::size_t capacity) {
  if (capacity == 0) return;
  if (!a.known) {
    std::snprintf(out, capacity,
                  "tag sizes not known yet (no pose): full-frame search at full "
                  "resolution");
    return;
  }
  const int n = std::snprintf(out, capacity,
                              "smallest tag: id %d, %.3f m at %.2f m, %.1f px face on: "
                              "full-frame search at decimate %g",
                              a.smallest_id, a.size_m, a.distance_m, a.smallest_px, a.decimate);
  if (!a.too_small || n < 0 || static_cast<std::size_t>(n) >= capacity) return;
  // Size in the image scales with tag size and focal length in pixels, and inversely with
  // distance: each of these alone would bring the tag to kMinDetectableTagPx.
  const double factor = kMinDetectableTagPx / a.smallest_px;
  std::snprintf(out + n, capacity - static_cast<std::size_t>(n),
                "; WARNING: tags under %.0f px are not detected reliably at any setting: move "
                "the camera closer (%.2f m or less), use larger tags (%.0f mm or more), or a "
                "%.1fx higher camera resolution or longer lens",
                kMinDetectableTagPx, a.distance_m / factor, a.size_m * factor * 1000.0, factor);
}

}  // namespace tagtruth::firmware
