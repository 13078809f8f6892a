#include "tagtruth/platform/sim/tag_renderer.hpp"

#include <apriltag/apriltag.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <utility>

namespace tagtruth::platform::sim {
namespace {

using core::Mat3;
using core::Vec2;
using core::Vec3;

// Cell classes besides the bitmap's own cells (0 .. total_width^2 - 1).
constexpr int kQuietZone = kMaxTagGrid * kMaxTagGrid;
constexpr int kOutside = kQuietZone + 1;

// splitmix64's finaliser (Steele, Lea, Flood 2014): hashes a counter to 64 random bits.
inline std::uint64_t mix64(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

struct CellMap {
  int total = 0;
  float lo = 0.0f, hi = 0.0f;  // extent of the white quiet zone, in cells

  [[nodiscard]] int classify(float u, float v) const {
    const float t = static_cast<float>(total);
    if (u >= 0.0f && u < t && v >= 0.0f && v < t)
      return static_cast<int>(v) * total + static_cast<int>(u);
    if (u >= lo && u < hi && v >= lo && v < hi) return kQuietZone;
    return kOutside;
  }
};

// Inverts the distortion model for pixel px by Newton's method on the analytic Jacobian,
// from a nearby solution; falls back to core::undistortPixel() if that does not converge.
// Building the ray table this way is several times faster than from scratch per pixel.
Vec2 undistortNear(const core::CameraIntrinsics& K, const Vec2& px, Vec2 x) {
  const Vec2 target((px.x() - K.cx) / K.fx, (px.y() - K.cy) / K.fy);
  const double k1 = K.distortion[0], k2 = K.distortion[1], p1 = K.distortion[2],
               p2 = K.distortion[3], k3 = K.distortion[4];
  for (int it = 0; it < 8; ++it) {
    const Vec2 err = core::distortNormalized(K, x) - target;
    if (err.squaredNorm() < 1e-26) return x;
    const double u = x.x(), v = x.y(), r2 = u * u + v * v;
    const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const double d = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);  // d(radial)/d(r2)
    Eigen::Matrix2d J;
    J(0, 0) = radial + 2.0 * u * u * d + 2.0 * p1 * v + 6.0 * p2 * u;
    J(0, 1) = 2.0 * u * v * d + 2.0 * p1 * u + 2.0 * p2 * v;
    J(1, 0) = J(0, 1);
    J(1, 1) = radial + 2.0 * v * v * d + 6.0 * p1 * v + 2.0 * p2 * u;
    x -= J.inverse() * err;
  }
  return core::undistortPixel(K, px);
}

}  // namespace

bool makeTagBitmap(const apriltag_family& family, int id, TagBitmap& out) {
  if (id < 0 || static_cast<std::uint32_t>(id) >= family.ncodes) return false;
  const int total = family.total_width;
  if (total <= 0 || total > kMaxTagGrid) return false;
  out = TagBitmap{};
  out.id = id;
  out.total_width = total;
  out.width_at_border = family.width_at_border;
  // Laid out as the library's apriltag_to_image(): everything black, a one-cell white ring
  // just outside the black border (inside it for reversed-border families), then the code
  // bits, most significant first, white where set.
  const int white_width = family.width_at_border + (family.reversed_border ? 0 : 2);
  const int white_start = (total - white_width) / 2;
  auto setWhite = [&](int col, int row) {
    if (col >= 0 && col < total && row >= 0 && row < total)
      out.white[static_cast<std::size_t>(row * total + col)] = 1;
  };
  for (int i = 0; i < white_width; ++i) {
    setWhite(white_start + i, white_start);
    setWhite(white_start + i, white_start + white_width - 1);
    setWhite(white_start, white_start + i);
    setWhite(white_start + white_width - 1, white_start + i);
  }
  const int border_start = (total - family.width_at_border) / 2;
  const std::uint64_t code = family.codes[id];
  for (std::uint32_t i = 0; i < family.nbits; ++i) {
    if ((code >> (family.nbits - i - 1)) & 1ULL)
      setWhite(static_cast<int>(family.bit_x[i]) + border_start,
               static_cast<int>(family.bit_y[i]) + border_start);
  }
  return true;
}

TagRenderer::TagRenderer(const core::CameraIntrinsics& intrinsics, const ImagingConfig& imaging)
    : intrinsics_(intrinsics), imaging_(imaging) {
  width_ = std::max(1, intrinsics.width);
  height_ = std::max(1, intrinsics.height);
  imaging_.supersampling = std::clamp(imaging_.supersampling, 1, 8);
  const std::size_t corners = static_cast<std::size_t>(width_ + 1) * (height_ + 1);
  corner_rays_.resize(2 * corners);
  for (int j = 0; j <= height_; ++j) {
    Vec2 xn = core::undistortPixel(intrinsics_, Vec2(-0.5, j - 0.5));
    for (int i = 0; i <= width_; ++i) {
      // Along a row the neighbour's ray is an excellent first guess.
      if (i > 0) xn = undistortNear(intrinsics_, Vec2(i - 0.5, j - 0.5), xn);
      const std::size_t k = 2 * (static_cast<std::size_t>(j) * (width_ + 1) + i);
      corner_rays_[k] = static_cast<float>(xn.x());
      corner_rays_[k + 1] = static_cast<float>(xn.y());
    }
  }
  const std::size_t pixels = static_cast<std::size_t>(width_) * height_;
  accum_.assign(pixels, 0.0f);
  coverage_.assign(pixels, 0.0f);
  corner_uv_.assign(4 * static_cast<std::size_t>(width_ + 1), 0.0f);
  corner_ids_.assign(2 * static_cast<std::size_t>(width_ + 1), 0);
  // Sensor noise: a table of unit Gaussian samples drawn once (std::normal_distribution,
  // seeded by the configuration); each frame row reads it from an offset drawn from the
  // frame's own seed, so frames get different noise at the cost of one table read per
  // pixel instead of a fresh Gaussian draw.
  std::mt19937_64 noise_rng(imaging_.seed * 0x9e3779b97f4a7c15ULL + 99);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  noise_table_.resize(kNoiseTableSize + static_cast<std::size_t>(width_));
  for (float& n : noise_table_) n = gauss(noise_rng);
  buildBackground(imaging_.seed);
}

void TagRenderer::buildBackground(std::uint32_t seed) {
  // A lab scene without tags: a lit wall fading to a darker floor, vignetting, blotchy
  // low-frequency shading, clutter (boxes, posters, cables: dark and light rectangles that
  // give the detector quads to reject), and a fine static texture.
  std::mt19937 rng(seed * 2654435761u + 12345u);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  const std::size_t pixels = static_cast<std::size_t>(width_) * height_;
  std::vector<float> img(pixels);
  const float w = static_cast<float>(width_), h = static_cast<float>(height_);
  constexpr int kBlotch = 48;
  const int gw = width_ / kBlotch + 2, gh = height_ / kBlotch + 2;
  std::vector<float> grid(static_cast<std::size_t>(gw) * gh);
  for (float& g : grid) g = (unit(rng) - 0.5f) * 36.0f;
  for (int y = 0; y < height_; ++y) {
    for (int x = 0; x < width_; ++x) {
      const float fy = static_cast<float>(y) / h, fx = static_cast<float>(x) / w;
      float v = 150.0f - 55.0f * fy;
      const float dx = fx - 0.5f, dy = fy - 0.5f;
      v *= 1.0f - 0.35f * (dx * dx + dy * dy);
      const float gx = static_cast<float>(x) / kBlotch, gy = static_cast<float>(y) / kBlotch;
      const int ix = static_cast<int>(gx), iy = static_cast<int>(gy);
      const float ax = gx - static_cast<float>(ix), ay = gy - static_cast<float>(iy);
      auto g = [&](int cx, int cy) { return grid[static_cast<std::size_t>(cy * gw + cx)]; };
      v += (1 - ay) * ((1 - ax) * g(ix, iy) + ax * g(ix + 1, iy)) +
           ay * ((1 - ax) * g(ix, iy + 1) + ax * g(ix + 1, iy + 1));
      img[static_cast<std::size_t>(y) * width_ + x] = v;
    }
  }
  const int clutter = std::max(8, static_cast<int>(w * h / 30000.0f));
  for (int c = 0; c < clutter; ++c) {
    const int rw = 8 + static_cast<int>(unit(rng) * w * 0.12f);
    const int rh = 8 + static_cast<int>(unit(rng) * h * 0.12f);
    const int x0 = static_cast<int>(unit(rng) * w) - rw / 2;
    const int y0 = static_cast<int>(unit(rng) * h) - rh / 2;
    const float grey = 35.0f + unit(rng) * 170.0f;
    const bool framed = unit(rng) < 0.4f;
    const float inner = 255.0f - grey;
    for (int y = std::max(0, y0); y < std::min(height_, y0 + rh); ++y) {
      for (int x = std::max(0, x0); x < std::min(width_, x0 + rw); ++x) {
        const bool in_frame = framed && x > x0 + rw / 5 && x < x0 + rw - rw / 5 &&
                              y > y0 + rh / 5 && y < y0 + rh - rh / 5;
        img[static_cast<std::size_t>(y) * width_ + x] = in_frame ? inner : grey;
      }
    }
  }
  background_.resize(pixels);
  for (std::size_t i = 0; i < pixels; ++i) {
    const float v = img[i] + (unit(rng) - 0.5f) * 10.0f;
    background_[i] = static_cast<std::uint8_t>(std::clamp(v, 0.0f, 255.0f) + 0.5f);
  }
}

void TagRenderer::accumulateTag(const Mat3* R_CT_knots, const Vec3* t_C_knots, int knots,
                                double size_m, const TagBitmap& bitmap, double quiet_cells,
                                double shade, int supersampling, float offset_x, float offset_y,
                                Rect& bbox) {
  const int total = bitmap.total_width;
  if (total <= 0 || bitmap.width_at_border <= 0) return;
  const double cell = size_m / bitmap.width_at_border;
  const double half = total / 2.0;
  const double ring = (total - bitmap.width_at_border) / 2.0;
  const double margin = std::max(0.0, quiet_cells - ring);
  CellMap map;
  map.total = total;
  map.lo = static_cast<float>(-margin);
  map.hi = static_cast<float>(total + margin);

  // The undistorted ray d = (x, y, 1) meets the plane t + a X + b Y where
  // [a b 1]^T is proportional to [X Y t]^-1 d; the cell coordinates are
  // u = a / cell + half, v = half - b / cell (row 0 at the top as printed).
  Mat3 A;
  A << 1.0 / cell, 0.0, half, 0.0, -1.0 / cell, half, 0.0, 0.0, 1.0;
  std::array<Mat3, kRollingKnots> G_knots;
  knots = std::clamp(knots, 1, kRollingKnots);
  for (int j = 0; j < knots; ++j) {
    Mat3& G = G_knots[static_cast<std::size_t>(j)];
    G.col(0) = R_CT_knots[j].col(0);
    G.col(1) = R_CT_knots[j].col(1);
    G.col(2) = t_C_knots[j];
    if (std::abs(G.determinant()) < 1e-12) return;
  }
  // Row y's homography: one for the frame, or (rolling shutter) from the plane's columns
  // interpolated between the knots around the row.
  const double knot_rows = knots > 1 ? static_cast<double>(height_) / (knots - 1) : 1.0;
  auto homographyAtRow = [&](int y, float* h) {
    Mat3 G = G_knots[0];
    if (knots > 1) {
      const double f = std::clamp(static_cast<double>(y) / knot_rows, 0.0, knots - 1.0);
      const int j = std::min(static_cast<int>(f), knots - 2);
      const double a = f - j;
      G = (1.0 - a) * G_knots[static_cast<std::size_t>(j)] +
          a * G_knots[static_cast<std::size_t>(j + 1)];
    }
    const Mat3 H = A * G.inverse();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) h[3 * r + c] = static_cast<float>(H(r, c));
  };

  // Bounding box of the quiet zone's outline (corners and edge midpoints, so that the
  // distortion's curvature of the edges stays inside), over every knot's pose.
  double min_x = 1e30, min_y = 1e30, max_x = -1e30, max_y = -1e30;
  const double lo = map.lo, hi = map.hi, mid = half;
  const double outline[8][2] = {{lo, lo}, {mid, lo}, {hi, lo}, {hi, mid},
                                {hi, hi}, {mid, hi}, {lo, hi}, {lo, mid}};
  for (int j = 0; j < knots; ++j) {
    const Mat3& R_CT = R_CT_knots[j];
    const Vec3& t_C = t_C_knots[j];
    for (const auto& uv : outline) {
      const Vec3 p_C =
          t_C + R_CT.col(0) * ((uv[0] - half) * cell) + R_CT.col(1) * ((half - uv[1]) * cell);
      if (p_C.z() < 1e-3) return;  // partly behind the camera: not drawn
      Vec2 px;
      if (!core::projectPoint(intrinsics_, p_C, px)) return;
      min_x = std::min(min_x, px.x());
      max_x = std::max(max_x, px.x());
      min_y = std::min(min_y, px.y());
      max_y = std::max(max_y, px.y());
    }
  }
  const int x0 = std::max(0, static_cast<int>(std::floor(min_x)) - 1);
  const int y0 = std::max(0, static_cast<int>(std::floor(min_y)) - 1);
  const int x1 = std::min(width_ - 1, static_cast<int>(std::ceil(max_x)) + 1);
  const int y1 = std::min(height_ - 1, static_cast<int>(std::ceil(max_y)) + 1);
  if (x0 > x1 || y0 > y1) return;
  if (bbox.x1 < bbox.x0) {
    bbox = {x0, y0, x1, y1};
  } else {
    bbox = {std::min(bbox.x0, x0), std::min(bbox.y0, y0), std::max(bbox.x1, x1),
            std::max(bbox.y1, y1)};
  }

  float h[9];
  homographyAtRow((y0 + y1) / 2, h);
  const std::size_t row_len = 2 * static_cast<std::size_t>(width_ + 1);
  // Cell coordinates (u, v) and cell class of every pixel corner of one row.
  auto cornerRow = [&](int j, float* dst, std::int16_t* ids) {
    const float* rays = corner_rays_.data() + 2 * (static_cast<std::size_t>(j) * (width_ + 1));
    for (int i = x0; i <= x1 + 1; ++i) {
      const float rx = rays[2 * i], ry = rays[2 * i + 1];
      const float m2 = h[6] * rx + h[7] * ry + h[8];
      float* uv = dst + 2 * i;
      if (m2 <= 1e-9f) {
        uv[0] = uv[1] = -1e9f;  // ray misses the plane in front of the camera
        ids[i] = kOutside;
        continue;
      }
      const float inv = 1.0f / m2;
      uv[0] = (h[0] * rx + h[1] * ry + h[2]) * inv;
      uv[1] = (h[3] * rx + h[4] * ry + h[5]) * inv;
      ids[i] = static_cast<std::int16_t>(map.classify(uv[0], uv[1]));
    }
  };

  const float black = static_cast<float>(imaging_.black_dn * shade);
  const float white = static_cast<float>(imaging_.white_dn * shade);
  auto colour = [&](int id) {
    return id == kQuietZone ? white : (bitmap.white[static_cast<std::size_t>(id)] ? white : black);
  };
  const int S = supersampling;
  const float inv_s = 1.0f / static_cast<float>(S);
  const float inv_s2 = inv_s * inv_s;

  float* top = corner_uv_.data();
  float* bottom = corner_uv_.data() + row_len;
  std::int16_t* top_ids = corner_ids_.data();
  std::int16_t* bottom_ids = corner_ids_.data() + (width_ + 1);
  cornerRow(y0, top, top_ids);
  for (int y = y0; y <= y1; ++y) {
    if (knots > 1) {
      // Rolling shutter: this pixel row's pose, for both of its corner rows.
      homographyAtRow(y, h);
      cornerRow(y, top, top_ids);
    }
    cornerRow(y + 1, bottom, bottom_ids);
    float* acc = accum_.data() + static_cast<std::size_t>(y) * width_;
    float* cov = coverage_.data() + static_cast<std::size_t>(y) * width_;
    for (int x = x0; x <= x1; ++x) {
      const float* c00 = top + 2 * x;
      const float* c10 = top + 2 * (x + 1);
      const float* c01 = bottom + 2 * x;
      const float* c11 = bottom + 2 * (x + 1);
      const int id = top_ids[x];
      if (id == top_ids[x + 1] && id == bottom_ids[x] && id == bottom_ids[x + 1]) {
        if (id == kOutside) continue;
        acc[x] += colour(id);
        cov[x] += 1.0f;
        continue;
      }
      // The pixel straddles an edge: S x S samples, the cell coordinates interpolated
      // bilinearly between the pixel's corners (the mapping is smooth within a pixel).
      float sum = 0.0f;
      int hits = 0;
      for (int sy = 0; sy < S; ++sy) {
        const float fy = (static_cast<float>(sy) + offset_y) * inv_s;
        const float lu = c00[0] + fy * (c01[0] - c00[0]), lv = c00[1] + fy * (c01[1] - c00[1]);
        const float ru = c10[0] + fy * (c11[0] - c10[0]), rv = c10[1] + fy * (c11[1] - c10[1]);
        for (int sx = 0; sx < S; ++sx) {
          const float fx = (static_cast<float>(sx) + offset_x) * inv_s;
          const int sid = map.classify(lu + fx * (ru - lu), lv + fx * (rv - lv));
          if (sid == kOutside) continue;
          sum += colour(sid);
          ++hits;
        }
      }
      acc[x] += sum * inv_s2;
      cov[x] += static_cast<float>(hits) * inv_s2;
    }
    std::swap(top, bottom);
    std::swap(top_ids, bottom_ids);
  }
}

void TagRenderer::render(const Mat3& R_IC, const Vec3& p_I_camera, const core::TagLayout& layout,
                         const TagBitmap* bitmaps, const RenderPoses& poses,
                         double quiet_zone_cells, double light_gain, std::uint64_t noise_seed,
                         std::uint8_t* pixels, int stride) {
  const Mat3 R_CI = R_IC.transpose();
  const Vec3 p_C_origin = -(R_CI * p_I_camera);
  const int n = std::clamp(poses.count, 1, kMaxBlurSubsamples);
  // Light from above (-z in I), a little from one side: faces differ in brightness and
  // change as the testbed turns.
  const Vec3 light_I = Vec3(-0.3, 0.4, -1.0).normalized();
  const double ambient = std::clamp(imaging_.ambient_shading, 0.0, 1.0);
  // Blurred frames average n sub-exposures, each of which smooths edges already: fewer
  // samples per sub-exposure give the same number per pixel. That holds only if the
  // sub-exposures sample different points: each one's grid is shifted within its sample
  // cell by ((a_k + 0.5) / n, (b_k + 0.5) / n), a and b two permutations of 0 .. n-1 drawn
  // afresh for every frame, so that a still frame's n grids of S x S make one pattern with
  // S n distinct positions along each axis. With one shared grid a slow frame's edge could
  // sit only at S positions per pixel: a bias of up to 1 / (2 S) px that follows the edge's
  // place in the pixel (0.1-0.25 px on the hard preset's small tags, where S is 2), which no
  // camera has. The permutations are not k's own order: offsets that grow with the time
  // within the exposure would make an edge moving at one speed see the same phase in every
  // sub-exposure, the same bias again.
  std::array<float, kMaxBlurSubsamples> offset_x{}, offset_y{};
  {
    std::array<int, kMaxBlurSubsamples> a{}, b{};
    for (int k = 0; k < n; ++k) a[static_cast<std::size_t>(k)] = b[static_cast<std::size_t>(k)] = k;
    std::uint64_t state = mix64(noise_seed ^ 0x5eed0ff5e7ULL);
    for (int k = n - 1; k > 0; --k) {
      state = mix64(state + 1);
      std::swap(a[static_cast<std::size_t>(k)], a[static_cast<std::size_t>(state % (k + 1))]);
      state = mix64(state + 1);
      std::swap(b[static_cast<std::size_t>(k)], b[static_cast<std::size_t>(state % (k + 1))]);
    }
    for (int k = 0; k < n; ++k) {
      offset_x[static_cast<std::size_t>(k)] =
          static_cast<float>((a[static_cast<std::size_t>(k)] + 0.5) / n);
      offset_y[static_cast<std::size_t>(k)] =
          static_cast<float>((b[static_cast<std::size_t>(k)] + 0.5) / n);
    }
  }
  const int supersampling = std::max(
      n > 1 ? 2 : 1,
      static_cast<int>(std::ceil(imaging_.supersampling / std::sqrt(static_cast<double>(n)))));

  for (std::size_t i = 0; i < layout.size(); ++i) {
    const core::TagPlacement& tag = layout[i];
    Rect rect;
    for (int k = 0; k < n; ++k) {
      const Mat3& R_IX = poses.R_IX[static_cast<std::size_t>(k)];
      Mat3 R_CX;
      R_CX.noalias() = R_CI * R_IX;
      std::array<Mat3, kRollingKnots> R_CT;
      std::array<Vec3, kRollingKnots> t_C;
      R_CT[0].noalias() = R_CX * tag.R_BT;
      t_C[0] = p_C_origin;
      t_C[0].noalias() += R_CX * tag.p_B;
      // Seen from behind (or edge on): the face hides it.
      if (R_CT[0].col(2).dot(-t_C[0]) <= 0.02 * t_C[0].norm()) continue;
      const double lit = std::max(0.0, (R_IX * tag.R_BT.col(2)).dot(light_I));
      int knots = 1;
      if (poses.rolling) {
        knots = kRollingKnots;
        for (int j = 0; j < kRollingKnots; ++j) {
          const Mat3& R_IX_j =
              poses.R_IX_rows[static_cast<std::size_t>(k)][static_cast<std::size_t>(j)];
          Mat3 R_CX_j;
          R_CX_j.noalias() = R_CI * R_IX_j;
          R_CT[static_cast<std::size_t>(j)].noalias() = R_CX_j * tag.R_BT;
          t_C[static_cast<std::size_t>(j)] = p_C_origin;
          t_C[static_cast<std::size_t>(j)].noalias() += R_CX_j * tag.p_B;
        }
      }
      accumulateTag(R_CT.data(), t_C.data(), knots, tag.size_m, bitmaps[i], quiet_zone_cells,
                    ambient + (1.0 - ambient) * lit, supersampling,
                    offset_x[static_cast<std::size_t>(k)], offset_y[static_cast<std::size_t>(k)],
                    rect);
    }
    tag_rects_[i] = rect;
  }

  for (int y = 0; y < height_; ++y)
    std::memcpy(pixels + static_cast<std::size_t>(y) * stride,
                background_.data() + static_cast<std::size_t>(y) * width_,
                static_cast<std::size_t>(width_));

  // Composite: over the exposure, a pixel shows the tags for the covered fraction and the
  // background for the rest. Coverage above n only happens where neighbouring tags' white
  // margins meet; normalise there.
  const float fn = static_cast<float>(n);
  for (std::size_t i = 0; i < layout.size(); ++i) {
    const Rect& r = tag_rects_[i];
    for (int y = r.y0; y <= r.y1; ++y) {
      float* acc = accum_.data() + static_cast<std::size_t>(y) * width_;
      float* cov = coverage_.data() + static_cast<std::size_t>(y) * width_;
      const std::uint8_t* bg = background_.data() + static_cast<std::size_t>(y) * width_;
      std::uint8_t* out = pixels + static_cast<std::size_t>(y) * stride;
      for (int x = r.x0; x <= r.x1; ++x) {
        const float c = cov[x];
        if (c <= 0.0f) continue;
        const float v =
            (acc[x] + std::max(0.0f, fn - c) * static_cast<float>(bg[x])) / std::max(fn, c);
        out[x] = static_cast<std::uint8_t>(std::clamp(v, 0.0f, 255.0f) + 0.5f);
        acc[x] = 0.0f;
        cov[x] = 0.0f;
      }
    }
  }

  // Lighting and sensor noise over the whole frame.
  const float gain = static_cast<float>(light_gain);
  const float sigma = static_cast<float>(std::max(0.0, imaging_.noise_sigma_dn));
  if (gain == 1.0f && sigma == 0.0f) return;
  const std::uint64_t base = mix64(noise_seed);
  const int w = width_;  // a local: stores through out must not force reloads of members
  for (int y = 0; y < height_; ++y) {
    // __restrict: the pixel row and the noise table never overlap; without it the
    // compiler must assume uint8_t stores alias the floats and will not vectorise.
    std::uint8_t* __restrict out = pixels + static_cast<std::size_t>(y) * stride;
    const float* __restrict noise =
        noise_table_.data() + mix64(base + static_cast<std::uint64_t>(y)) % kNoiseTableSize;
    for (int x = 0; x < w; ++x) {
      const float v = gain * static_cast<float>(out[x]) + sigma * noise[x] + 0.5f;
      out[x] = static_cast<std::uint8_t>(std::min(std::max(v, 0.0f), 255.0f));
    }
  }
}

}  // namespace tagtruth::platform::sim
