#include "tagtruth/core/vision/edge_refine.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace tagtruth::core {

namespace {

// Bilinear intensity at (x, y), OpenCV convention. False outside the image's interior.
bool sample(const GrayImageView& im, double x, double y, double& value) {
  const double fx = std::floor(x);
  const double fy = std::floor(y);
  if (fx < 0.0 || fy < 0.0 || fx + 1.0 >= im.width || fy + 1.0 >= im.height) return false;
  const int ix = static_cast<int>(fx);
  const int iy = static_cast<int>(fy);
  const double a = x - fx;
  const double b = y - fy;
  const std::uint8_t* row = im.pixels + static_cast<std::ptrdiff_t>(iy) * im.stride + ix;
  const std::uint8_t* next = row + im.stride;
  value =
      (1 - a) * (1 - b) * row[0] + a * (1 - b) * row[1] + (1 - a) * b * next[0] + a * b * next[1];
  return true;
}

constexpr double kMaxScatterPx = 0.5;  // RMS distance of an edge's points from their line
constexpr int kMaxPasses = 4;          // searches re-centred on the last pass's lines ...
constexpr double kConvergedPx = 0.01;  // ... until no corner moves more than this

struct Line {
  Vec2 point = Vec2::Zero();
  Vec2 direction = Vec2::Zero();  // unit
};

// Points on the edge a -> b moved to the gradient-weighted centre of the step within
// +-range along the outward normal; the total-least-squares line through them.
bool fitEdge(const GrayImageView& im, const Vec2& a, const Vec2& b, const Vec2& outward,
             double range, Line& line) {
  const double length = (b - a).norm();
  const int samples = std::max(16, static_cast<int>(length / 8.0));
  constexpr double kStep = 0.25;     // px along the normal
  constexpr double kHalfBase = 1.0;  // the step is I(+1 px) - I(-1 px)
  double n = 0.0;
  Vec2 sum = Vec2::Zero();
  Eigen::Matrix2d sum_sq = Eigen::Matrix2d::Zero();
  for (int s = 0; s < samples; ++s) {
    // Evenly along the edge, as the library samples it (apriltag.c refine_edges): the
    // lines are intersected at the corners, so the ends weigh in the most; what the search
    // picks up there of the neighbouring edge is rejected by the step's sign or by the
    // scatter check below.
    const double alpha = (1.0 + s) / (samples + 1.0);
    const Vec2 p0 = a + alpha * (b - a);
    double weighted = 0.0;
    double weight = 0.0;
    for (double t = -range; t <= range + 1e-9; t += kStep) {
      const Vec2 out = p0 + (t + kHalfBase) * outward;
      const Vec2 in = p0 + (t - kHalfBase) * outward;
      double g_out = 0.0;
      double g_in = 0.0;
      if (!sample(im, out.x(), out.y(), g_out) || !sample(im, in.x(), in.y(), g_in)) continue;
      if (g_out <= g_in) continue;  // not the border's dark-to-light step outwards
      const double w = (g_out - g_in) * (g_out - g_in);
      weighted += w * t;
      weight += w;
    }
    if (weight <= 0.0) continue;
    const Vec2 p = p0 + (weighted / weight) * outward;
    sum += p;
    sum_sq.noalias() += p * p.transpose();
    n += 1.0;
  }
  // Most of the edge must show the border's step: otherwise this is not a tag's edge
  // (or not where the detector put it).
  if (n < 0.5 * samples) return false;
  const Vec2 mean = sum / n;
  const Eigen::Matrix2d cov = sum_sq / n - mean * mean.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov);
  // The points must lie on a line: scattered ones are other edges crossed by the search.
  if (!(eig.eigenvalues()(0) <= kMaxScatterPx * kMaxScatterPx)) return false;
  line.point = mean;
  line.direction = eig.eigenvectors().col(1);  // the larger spread: along the edge
  return true;
}

bool intersect(const Line& l1, const Line& l2, Vec2& p) {
  // l1.point + s l1.direction = l2.point + u l2.direction
  const double det =
      l1.direction.x() * (-l2.direction.y()) - l1.direction.y() * (-l2.direction.x());
  if (std::abs(det) < 1e-6) return false;
  const Vec2 d = l2.point - l1.point;
  const double s = (d.x() * (-l2.direction.y()) - d.y() * (-l2.direction.x())) / det;
  p = l1.point + s * l1.direction;
  return true;
}

// The line through corners e and e+1.
Line edgeLine(const std::array<Vec2, 4>& corners_px, int e) {
  const Vec2& a = corners_px[static_cast<std::size_t>(e)];
  const Vec2& b = corners_px[static_cast<std::size_t>((e + 1) & 3)];
  return {0.5 * (a + b), (b - a).normalized()};
}

// One pass: every edge with a reach (range[e] > 0) searched around the current corners,
// the others kept on the detector's line (given); corners from the lines.
bool refineOnce(const GrayImageView& image, const std::array<double, 4>& range,
                const std::array<Vec2, 4>& given, std::array<Vec2, 4>& corners_px) {
  const Vec2 centre = 0.25 * (corners_px[0] + corners_px[1] + corners_px[2] + corners_px[3]);
  std::array<Line, 4> lines;
  for (int e = 0; e < 4; ++e) {
    Line& line = lines[static_cast<std::size_t>(e)];
    if (range[static_cast<std::size_t>(e)] <= 0.0) {
      line = edgeLine(given, e);
      continue;
    }
    const Vec2& a = corners_px[static_cast<std::size_t>(e)];
    const Vec2& b = corners_px[static_cast<std::size_t>((e + 1) & 3)];
    const Vec2 along = b - a;
    if (along.norm() < 1.0) return false;
    Vec2 outward(along.y(), -along.x());
    outward.normalize();
    if (outward.dot(0.5 * (a + b) - centre) < 0.0) outward = -outward;
    if (!fitEdge(image, a, b, outward, range[static_cast<std::size_t>(e)], line)) return false;
  }
  for (int c = 0; c < 4; ++c) {
    // Corner c joins edge c-1 (from corner c-1 to c) and edge c (from c to c+1).
    const Line& before = lines[static_cast<std::size_t>((c + 3) & 3)];
    const Line& after = lines[static_cast<std::size_t>(c)];
    if (!intersect(before, after, corners_px[static_cast<std::size_t>(c)])) return false;
  }
  return true;
}

}  // namespace

bool refineTagCorners(const GrayImageView& image, const EdgeRefineOptions& options,
                      std::array<Vec2, 4>& corners_px) {
  if (image.pixels == nullptr || image.width < 4 || image.height < 4) return false;
  // An edge's search runs across the cells that its two neighbouring edges are divided
  // into: their mean length over border_cells is the cell width it may not cross.
  std::array<double, 4> length{};
  for (int e = 0; e < 4; ++e)
    length[static_cast<std::size_t>(e)] = (corners_px[static_cast<std::size_t>((e + 1) & 3)] -
                                           corners_px[static_cast<std::size_t>(e)])
                                              .norm();
  std::array<double, 4> range{};
  double widest = 0.0;
  for (int e = 0; e < 4; ++e) {
    const double across = 0.5 * (length[static_cast<std::size_t>((e + 3) & 3)] +
                                 length[static_cast<std::size_t>((e + 1) & 3)]);
    const double cell = across / std::max(options.border_cells, 1);
    const double r = std::min(options.range_px, options.max_range_cells * cell);
    // No farther than the library's own search: its line stands (a second fit of the
    // same reach only adds the noise of another fit).
    range[static_cast<std::size_t>(e)] = r > options.min_range_px ? r : 0.0;
    widest = std::max(widest, range[static_cast<std::size_t>(e)]);
  }
  if (widest <= 0.0) return false;
  const std::array<Vec2, 4> given = corners_px;
  std::array<Vec2, 4> refined = corners_px;
  for (int pass = 0; pass < kMaxPasses; ++pass) {
    std::array<Vec2, 4> next = refined;
    if (!refineOnce(image, range, given, next)) return false;
    double moved = 0.0;
    for (std::size_t c = 0; c < 4; ++c) {
      moved = std::max(moved, (next[c] - refined[c]).norm());
      if ((next[c] - given[c]).norm() > widest + 1.0) return false;  // beyond reach
    }
    refined = next;
    if (moved < kConvergedPx) break;
  }
  corners_px = refined;
  return true;
}

}  // namespace tagtruth::core
