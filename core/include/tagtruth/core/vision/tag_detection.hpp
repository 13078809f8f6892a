// Detected tags handed from the detector to the pose solvers. Fixed capacity, no heap.
#pragma once

#include <array>
#include <cstddef>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

inline constexpr std::size_t kMaxDetections = 64;

struct TagDetection {
  int id = -1;
  // Corners in OpenCV pixel convention (AprilTag's p[i] minus 0.5 px), in AprilTag's
  // order: T coordinates (-s/2,-s/2), (+s/2,-s/2), (+s/2,+s/2), (-s/2,+s/2).
  std::array<Vec2, 4> corners_px{Vec2::Zero(), Vec2::Zero(), Vec2::Zero(), Vec2::Zero()};
  double decision_margin = 0.0;
  int hamming = 0;
};

struct DetectionSet {
  std::array<TagDetection, kMaxDetections> items{};
  std::size_t count = 0;

  void clear() { count = 0; }
  [[nodiscard]] bool push(const TagDetection& d) {
    if (count >= kMaxDetections) return false;
    items[count++] = d;
    return true;
  }
  [[nodiscard]] const TagDetection* begin() const { return items.data(); }
  [[nodiscard]] const TagDetection* end() const { return items.data() + count; }
};

}  // namespace tagtruth::core
