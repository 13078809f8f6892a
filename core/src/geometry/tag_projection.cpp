#include "tagtruth/core/geometry/tag_projection.hpp"

#include <algorithm>
#include <cmath>

namespace tagtruth::core {

bool projectTag(const CameraIntrinsics& K, const TagPlacement& tag, const Mat3& R_CB,
                const Vec3& t_CB, ProjectedTag& out) {
  const double h = 0.5 * tag.size_m;
  const std::array<Vec3, 4> corners_T{Vec3(-h, -h, 0.0), Vec3(h, -h, 0.0), Vec3(h, h, 0.0),
                                      Vec3(-h, h, 0.0)};
  Mat3 R_CT;
  R_CT.noalias() = R_CB * tag.R_BT;
  Vec3 centre_C;
  centre_C.noalias() = R_CB * tag.p_B;
  centre_C += t_CB;
  for (std::size_t i = 0; i < 4; ++i) {
    Vec3 p_C;
    p_C.noalias() = R_CT * corners_T[i];
    p_C += centre_C;
    if (!projectPoint(K, p_C, out.corners_px[i])) return false;
  }
  out.min_px = out.corners_px[0];
  out.max_px = out.corners_px[0];
  out.min_edge_px = INFINITY;
  for (std::size_t i = 0; i < 4; ++i) {
    out.min_px = out.min_px.cwiseMin(out.corners_px[i]);
    out.max_px = out.max_px.cwiseMax(out.corners_px[i]);
    out.min_edge_px =
        std::min(out.min_edge_px, (out.corners_px[(i + 1) % 4] - out.corners_px[i]).norm());
  }
  const double distance = centre_C.norm();
  // z_T (out of the printed face) in C, against the unit vector from the tag to the camera.
  out.facing_cos = distance > 0.0 ? -R_CT.col(2).dot(centre_C) / distance : 0.0;
  out.depth_m = centre_C.z();
  return true;
}

double faceOnTagPx(const CameraIntrinsics& K, double size_m, double depth_m) {
  if (!(depth_m > 0.0)) return 0.0;
  return std::min(K.fx, K.fy) * size_m / depth_m;
}

}  // namespace tagtruth::core
