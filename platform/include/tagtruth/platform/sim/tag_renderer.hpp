// Renders tags into an 8-bit grey image by inverse mapping (per pixel: the undistorted ray
// from a table built at construction, intersected with the tag plane, the tag's bitmap
// sampled with edge supersampling), over a static textured background rendered once.
// Motion blur averages several sub-exposure poses; then a global lighting gain and Gaussian
// sensor noise. All buffers are allocated at construction: render() never allocates.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"
#include "tagtruth/platform/sim/scenario.hpp"

struct apriltag_family;

namespace tagtruth::platform::sim {

inline constexpr int kMaxTagGrid = 12;  // cells per side of a family's tag image
inline constexpr int kMaxBlurSubsamples = 16;

// One tag's printed pattern: total_width x total_width cells, row 0 at the top as printed.
struct TagBitmap {
  int id = -1;
  int total_width = 0;      // cells per side (10 for tag36h11, incl. the white ring)
  int width_at_border = 0;  // cells across the black square (8 for tag36h11) = tag size
  std::array<std::uint8_t, kMaxTagGrid * kMaxTagGrid> white{};  // 1 = white cell

  [[nodiscard]] bool isWhite(int col, int row) const {
    return white[static_cast<std::size_t>(row * total_width + col)] != 0;
  }
};

// Builds the pattern of tag `id` from the family's code table (codes, nbits, bit_x,
// bit_y, width_at_border, total_width, reversed_border), as the library's own
// apriltag_to_image() lays it out. False for an id outside the family.
[[nodiscard]] bool makeTagBitmap(const apriltag_family& family, int id, TagBitmap& out);

// Rolling shutter: each sub-exposure's pose at kRollingKnots rows spread evenly from the
// top (row 0) to the bottom (row h) of the image; rows between take the pose interpolated
// linearly (in the tag plane's [x y t] columns) between the two knots around them.
inline constexpr int kRollingKnots = 5;

// What render() draws: tags of one layout, seen at up to kMaxBlurSubsamples poses spread
// over the exposure. p_I = R_IX * p_X for the layout's frame X (B or the plate P).
struct RenderPoses {
  std::array<core::Mat3, kMaxBlurSubsamples> R_IX{};
  int count = 1;
  // rolling: sample k's pose at knot j is R_IX_rows[k][j] (R_IX[k] still gives its
  // shading and visibility).
  bool rolling = false;
  std::array<std::array<core::Mat3, kRollingKnots>, kMaxBlurSubsamples> R_IX_rows{};
};

class TagRenderer {
 public:
  TagRenderer(const core::CameraIntrinsics& intrinsics, const ImagingConfig& imaging);

  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int height() const { return height_; }

  // Renders the frame into pixels (width x height, rows stride bytes apart).
  // bitmaps[i] is the pattern of layout[i]. light_gain multiplies the whole image; noise
  // is drawn from a generator seeded with noise_seed (0 noise when sigma is 0).
  void render(const core::Mat3& R_IC, const core::Vec3& p_I_camera, const core::TagLayout& layout,
              const TagBitmap* bitmaps, const RenderPoses& poses, double quiet_zone_cells,
              double light_gain, std::uint64_t noise_seed, std::uint8_t* pixels, int stride);

  [[nodiscard]] const std::uint8_t* background() const { return background_.data(); }
  // The tabulated undistorted ray through pixel corner (i - 0.5, j - 0.5), 0 <= i <= width,
  // 0 <= j <= height (normalised coordinates x/z, y/z).
  [[nodiscard]] core::Vec2 cornerRay(int i, int j) const {
    const std::size_t k = 2 * (static_cast<std::size_t>(j) * (width_ + 1) + i);
    return {corner_rays_[k], corner_rays_[k + 1]};
  }

 private:
  struct Rect {
    int x0 = 0, y0 = 0, x1 = -1, y1 = -1;  // inclusive
  };
  // The tag at `knots` poses (1: one pose for the whole frame; kRollingKnots: rolling
  // shutter, knot j at row j * h / (kRollingKnots - 1)). A pixel across an edge is sampled
  // at ((i + offset_x) / S, (j + offset_y) / S), i, j < S = supersampling.
  void accumulateTag(const core::Mat3* R_CT, const core::Vec3* t_C, int knots, double size_m,
                     const TagBitmap& bitmap, double quiet_cells, double shade, int supersampling,
                     float offset_x, float offset_y, Rect& bbox);
  void buildBackground(std::uint32_t seed);

  core::CameraIntrinsics intrinsics_;
  ImagingConfig imaging_;
  int width_ = 0;
  int height_ = 0;
  // Undistorted normalised ray (x/z, y/z) through each pixel corner (i - 0.5, j - 0.5),
  // (width + 1) x (height + 1) pairs.
  std::vector<float> corner_rays_;
  std::vector<std::uint8_t> background_;
  // Per pixel over the sub-exposures: sum of tag intensity x coverage, and of coverage.
  std::vector<float> accum_;
  std::vector<float> coverage_;
  // Two rows of tag-cell coordinates (u, v) at pixel corners, reused per tag.
  std::vector<float> corner_uv_;
  std::vector<std::int16_t> corner_ids_;
  static constexpr std::size_t kNoiseTableSize = 1u << 18;
  std::vector<float> noise_table_;  // unit Gaussian samples; kNoiseTableSize + width long
  std::array<Rect, core::kMaxTags> tag_rects_{};
};

}  // namespace tagtruth::platform::sim
