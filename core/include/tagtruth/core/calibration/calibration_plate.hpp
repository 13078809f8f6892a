// The paper's calibration plate (Sec. IV): four 200 mm tags on an MDF plate that seats in
// the tower's six slots (yaw 0, 60, ..., 300 deg). Frame P coincides with B when the plate
// sits in slot 0. The tags lie flat, printed face up: z_T = -z_P (I and B have z down),
// x_T = x_P, hence y_T = -y_P and R_PT = diag(1, -1, -1).
#pragma once

#include "tagtruth/core/vision/tag_layout.hpp"

namespace tagtruth::core {

inline constexpr int kDefaultPlateFirstId = 100;  // tag36h11 ids 100..103
inline constexpr double kDefaultPlateTagSize_m = 0.200;
inline constexpr double kDefaultPlatePitch_m = 0.250;  // centre-to-centre spacing

[[nodiscard]] inline TagLayout defaultCalibrationPlate() {
  TagLayout plate;
  const double h = kDefaultPlatePitch_m / 2.0;
  const Vec3 centres[4] = {{h, -h, 0.0}, {h, h, 0.0}, {-h, h, 0.0}, {-h, -h, 0.0}};
  for (int i = 0; i < 4; ++i) {
    TagPlacement t;
    t.id = kDefaultPlateFirstId + i;
    t.size_m = kDefaultPlateTagSize_m;
    t.R_BT = Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
    t.p_B = centres[i];
    (void)plate.add(t);
  }
  return plate;
}

}  // namespace tagtruth::core
