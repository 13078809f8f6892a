// Overlays drawn into grey frames: tag outlines and ids, the body axes projected from
// the estimated pose, and the attitude read-out burned into a corner (the paper's video
// shows the attitude printed over the image). Used by the live view and the video.
#pragma once

#include <cstdint>

#include "recording/bitmap_font.hpp"
#include "tagtruth/core/estimation/attitude_sample.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/vision/tag_detection.hpp"

namespace tagtruth::firmware {

// Body pose in the camera frame (what the body-pose solver estimates), for the axes.
struct OverlayPose {
  bool valid = false;
  core::Mat3 R_CB = core::Mat3::Identity();
  core::Vec3 t_CB = core::Vec3::Zero();  // body origin in C, metres
  double axis_length_m = 0.15;
};

// A thick line: dark border under a bright core, so it shows on any background.
void drawLine(const GreyCanvas& canvas, double x0, double y0, double x1, double y1,
              std::uint8_t value, int thickness);

// Each tag's outline (corner 0 marked) and its id. `scale` maps frame pixels to canvas
// pixels (the stream may be smaller than the frame).
void drawDetections(const GreyCanvas& canvas, const core::DetectionSet& detections, double scale);

// x, y, z body axes from the pose, projected with the camera model, labelled X Y Z.
void drawBodyAxes(const GreyCanvas& canvas, const core::CameraIntrinsics& K,
                  const OverlayPose& pose, double scale);

// Attitude lines, e.g. "ROLL  +1.23 DEG", used in the corner box and by tests.
// Writes up to 4 lines of at most 47 characters; returns the number of lines.
int formatAttitudeLines(const core::AttitudeSample& sample, char lines[4][48]);

// Burns the attitude read-out into the top-left corner.
void drawAttitudeBox(const GreyCanvas& canvas, const core::AttitudeSample& sample);

}  // namespace tagtruth::firmware
