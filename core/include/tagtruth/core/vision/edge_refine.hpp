// Sub-pixel refinement of a detected tag's four corners on the full-resolution image,
// with a search range that covers a motion-blurred edge.
//
// The AprilTag library refines each quad edge by sampling points along it and searching
// along the edge's normal for the gradient-weighted mean position of the intensity step,
// over +-(quad_decimate + 1) px (apriltag.c, refine_edges). At decimate 1 that is +-2 px:
// an edge smeared by motion over more than that is cut off on one side, and the fitted
// line is pulled towards the quad segmentation's guess instead of the centre of the
// smear. The centre of a smear is where the edge was at mid-exposure (the time the loop
// stamps the frame with, DESIGN.md "Timing"), so the search here extends to range_px,
// bounded by a fraction of one cell of the tag (the cells its search runs across: the
// neighbouring edges' length over border_cells) so it never reaches the next edge
// inwards (the data bits) or outwards (the white ring's outer edge); the step rule
// (outside brighter than inside: the black border against the white ring) rejects the
// opposite-signed edges around it. An edge whose cells leave no more room than the
// library's own 2 px keeps the detector's line: on the simulator's hard preset (cells of
// 2-3 px, sensor noise 8 DN, 30 ms exposure) a second fit of the same reach made the
// poses worse (docs/detector.md "Finding the tags").
//
// Each refitted edge: a line fitted (total least squares) to the refined points, the
// search re-centred on it until the corners settle; corners are the intersections of
// consecutive lines. Pure, fixed-size, no heap.
#pragma once

#include <array>
#include <cstdint>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

struct GrayImageView {
  const std::uint8_t* pixels = nullptr;  // row 0, column 0
  int width = 0;
  int height = 0;
  int stride = 0;
};

struct EdgeRefineOptions {
  double range_px = 4.0;         // search +-range_px along each edge's normal
  double max_range_cells = 0.6;  // ... but at most this fraction of one cell of the tag
  double min_range_px = 2.0;     // an edge with no more room than this keeps its line
                                 // (the library's own reach at decimate 1)
  int border_cells = 8;          // cells across the black square (tag36h11: 8)
};

// Corners in OpenCV pixel convention (the centre of pixel (0, 0) at (0, 0)), in the
// detector's order (DESIGN.md). Replaces corners_px and returns true when some edge had
// room to be refitted, every refitted edge gave a line and no corner moved farther than
// the search range; otherwise leaves them as they were and returns false.
bool refineTagCorners(const GrayImageView& image, const EdgeRefineOptions& options,
                      std::array<Vec2, 4>& corners_px);

}  // namespace tagtruth::core
