// The frames the pose tests build their scenes in (DESIGN.md): a camera on the -x_B side of
// the testbed looking along +x_B, and tags on the body's face towards it.
#pragma once

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::testing {

// Tag frame T on a face of the body whose outward normal is -x_B (towards a camera that
// looks along +x_B): x_T = +y_B, y_T (up) = -z_B (B has z down), z_T = -x_B.
inline core::Mat3 sideFaceR_BT() {
  core::Mat3 R;
  R.col(0) = core::Vec3(0.0, 1.0, 0.0);
  R.col(1) = core::Vec3(0.0, 0.0, -1.0);
  R.col(2) = core::Vec3(-1.0, 0.0, 0.0);
  return R;
}

// Camera on the -x_B side looking along +x_B with no body rotation: z_C = x_B, x_C = y_B,
// y_C = z_B, so v_C = (v_B.y, v_B.z, v_B.x).
inline core::Mat3 nominalR_CB() {
  core::Mat3 R;
  R << 0, 1, 0, 0, 0, 1, 1, 0, 0;
  return R;
}

}  // namespace tagtruth::testing
