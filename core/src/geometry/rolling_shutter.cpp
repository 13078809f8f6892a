#include "tagtruth/core/geometry/rolling_shutter.hpp"

#include "tagtruth/core/vision/tag_pose.hpp"

namespace tagtruth::core {

int correctRollingShutter(const CameraIntrinsics& K, const TagLayout& layout, double readout_s,
                          const Mat3& R_CB, const Vec3& t_CB, const Vec3& centre_B,
                          const Vec3& omega_B, DetectionSet& detections) {
  if (!(readout_s > 0.0) || K.height <= 0) return 0;
  int moved = 0;
  // The pivot stays where it is while the body turns about it.
  Vec3 centre_C = t_CB;
  centre_C.noalias() += R_CB * centre_B;
  const double h = static_cast<double>(K.height);
  for (std::size_t k = 0; k < detections.count; ++k) {
    TagDetection& d = detections.items[k];
    const TagPlacement* tag = layout.find(d.id);
    if (tag == nullptr) continue;
    for (int i = 0; i < 4; ++i) {
      Vec2& px = d.corners_px[static_cast<std::size_t>(i)];
      if (!px.allFinite()) continue;
      const double dt = readout_s * (px.y() / h - 0.5);
      Vec3 P = tag->p_B;
      P.noalias() += tag->R_BT * tagCornerInTag(i, tag->size_m);
      const Vec3 arm = P - centre_B;
      Vec3 now = centre_C;
      now.noalias() += R_CB * arm;
      const Mat3 R_then = R_CB * expSO3(omega_B * dt);
      Vec3 then = centre_C;
      then.noalias() += R_then * arm;
      Vec2 px_now, px_then;
      if (!projectPoint(K, now, px_now) || !projectPoint(K, then, px_then)) continue;
      px += px_now - px_then;
      ++moved;
    }
  }
  return moved;
}

}  // namespace tagtruth::core
