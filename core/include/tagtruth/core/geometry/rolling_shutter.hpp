// Rolling-shutter correction of detected corners ([camera] readout_s).
//
// A rolling-shutter sensor exposes its rows one after another: row y (of h) is exposed
// readout_s * (y / h - 0.5) after the frame's time, the middle row's mid-exposure
// (platform/frame_time.hpp). A moving testbed's corners are then each seen at a slightly
// different time, and a pose fitted to them is a blend of attitudes. Each corner is
// moved to where it would have been imaged at the frame's time, before the joint pose
// solve: with the filter's predicted pose (R_CB, t_CB) and body rates omega (in B), the
// body at t + dt is R_CB exp([omega dt]x) turned about centre_B (the pivot, or B's
// origin when no pivot is known), so the corner's 3-D point P appears at
//   p(dt) = R_CB exp([omega dt]x) (P - c) + R_CB c + t_CB,
// and the detected pixel is shifted by pi(p(0)) - pi(p(dt)). Exact for the prediction;
// an error in the predicted pose changes the shift only to second order.
#pragma once

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/tag_detection.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"

namespace tagtruth::core {

// Corrects the corners of every detection of a layout tag in place; returns how many
// corners moved. Detections of ids not in the layout are left alone. No heap.
int correctRollingShutter(const CameraIntrinsics& K, const TagLayout& layout, double readout_s,
                          const Mat3& R_CB, const Vec3& t_CB, const Vec3& centre_B,
                          const Vec3& omega_B, DetectionSet& detections);

}  // namespace tagtruth::core
