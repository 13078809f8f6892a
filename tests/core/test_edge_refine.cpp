// Corner refinement on rendered squares with known corners (core/edge_refine.hpp): sharp,
// sub-pixel placed, and smeared by motion during the exposure.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <vector>

#include "tagtruth/core/vision/edge_refine.hpp"

namespace {

using tagtruth::core::EdgeRefineOptions;
using tagtruth::core::GrayImageView;
using tagtruth::core::refineTagCorners;
using tagtruth::core::Vec2;

constexpr int kSize = 96;
constexpr double kDark = 30.0;
constexpr double kLight = 220.0;

// A dark width x height rectangle (the tag's black border) centred at `centre`, rotated by
// `angle`, on a light ground; anti-aliased by 8x8 supersampling. Motion blur: the rectangle
// moves by `smear` px along x during the exposure, rendered at 16 positions centred on
// `centre` (the mid-exposure position). OpenCV convention: pixel (i, j)'s centre at (i, j).
std::vector<std::uint8_t> renderRect(const Vec2& centre, double width, double height, double angle,
                                     double smear, bool dark_square = true) {
  std::vector<double> acc(kSize * kSize, 0.0);
  const int positions = smear > 0.0 ? 16 : 1;
  const double c = std::cos(angle), s = std::sin(angle);
  for (int k = 0; k < positions; ++k) {
    const double shift = positions == 1 ? 0.0 : smear * ((k + 0.5) / positions - 0.5);
    for (int y = 0; y < kSize; ++y)
      for (int x = 0; x < kSize; ++x) {
        int inside = 0;
        for (int sy = 0; sy < 8; ++sy)
          for (int sx = 0; sx < 8; ++sx) {
            const double px = x - 0.5 + (sx + 0.5) / 8.0 - centre.x() - shift;
            const double py = y - 0.5 + (sy + 0.5) / 8.0 - centre.y();
            const double u = c * px + s * py, v = -s * px + c * py;
            if (std::abs(u) <= width / 2 && std::abs(v) <= height / 2) ++inside;
          }
        const double f = inside / 64.0;
        const double in = dark_square ? kDark : kLight, out = dark_square ? kLight : kDark;
        acc[static_cast<std::size_t>(y * kSize + x)] += f * in + (1 - f) * out;
      }
  }
  std::vector<std::uint8_t> im(acc.size());
  for (std::size_t i = 0; i < acc.size(); ++i)
    im[i] = static_cast<std::uint8_t>(std::lround(acc[i] / positions));
  return im;
}

std::vector<std::uint8_t> render(const Vec2& centre, double side, double angle, double smear,
                                 bool dark_square = true) {
  return renderRect(centre, side, side, angle, smear, dark_square);
}

std::array<Vec2, 4> corners(const Vec2& centre, double side, double angle) {
  // The detector's order (DESIGN.md): (-s/2,-s/2), (+s/2,-s/2), (+s/2,+s/2), (-s/2,+s/2).
  const double c = std::cos(angle), s = std::sin(angle), h = side / 2;
  const std::array<Vec2, 4> local{Vec2(-h, -h), Vec2(h, -h), Vec2(h, h), Vec2(-h, h)};
  std::array<Vec2, 4> out;
  for (std::size_t i = 0; i < 4; ++i)
    out[i] =
        centre + Vec2(c * local[i].x() - s * local[i].y(), s * local[i].x() + c * local[i].y());
  return out;
}

double worstError(const std::array<Vec2, 4>& a, const std::array<Vec2, 4>& b) {
  double m = 0.0;
  for (std::size_t i = 0; i < 4; ++i) m = std::max(m, (a[i] - b[i]).norm());
  return m;
}

// The corners a detector would hand over: off by up to a pixel.
std::array<Vec2, 4> perturbed(std::array<Vec2, 4> c) {
  const std::array<Vec2, 4> d{Vec2(0.6, -0.4), Vec2(-0.5, 0.7), Vec2(0.8, 0.3), Vec2(-0.3, -0.9)};
  for (std::size_t i = 0; i < 4; ++i) c[i] += d[i];
  return c;
}

TEST(EdgeRefine, SharpSquareAtSubPixelPlacesGivesCornersWithinAFewHundredthsOfAPixel) {
  for (const Vec2& centre : {Vec2(47.3, 48.65), Vec2(46.81, 47.12)}) {
    for (double angle : {0.05, 0.4}) {
      const std::vector<std::uint8_t> im = render(centre, 40.0, angle, 0.0);
      const std::array<Vec2, 4> truth = corners(centre, 40.0, angle);
      std::array<Vec2, 4> c = perturbed(truth);
      ASSERT_TRUE(refineTagCorners({im.data(), kSize, kSize, kSize}, {}, c));
      EXPECT_LT(worstError(c, truth), 0.05) << centre.transpose() << " angle " << angle;
    }
  }
}

TEST(EdgeRefine, SmearedSquareGivesTheMidExposureCorners) {
  // 6 px of motion along x during the exposure (a 40 px tag: cells of 5 px).
  const Vec2 centre(47.4, 48.2);
  const double angle = 0.3;
  const std::vector<std::uint8_t> im = render(centre, 40.0, angle, 6.0);
  const std::array<Vec2, 4> truth = corners(centre, 40.0, angle);
  std::array<Vec2, 4> c = perturbed(truth);
  ASSERT_TRUE(refineTagCorners({im.data(), kSize, kSize, kSize}, {}, c));
  EXPECT_LT(worstError(c, truth), 0.1);
  // The library's own reach (+-2 px) from the same start does not get there: the smear is
  // wider than its search.
  EdgeRefineOptions library_reach;
  library_reach.range_px = 2.0;
  library_reach.min_range_px = 0.0;
  std::array<Vec2, 4> short_reach = perturbed(truth);
  ASSERT_TRUE(refineTagCorners({im.data(), kSize, kSize, kSize}, library_reach, short_reach));
  EXPECT_GT(worstError(short_reach, truth), worstError(c, truth));
}

TEST(EdgeRefine, ASmallTagKeepsTheDetectorsCorners) {
  // A small tag (16 px: cells of 2 px) leaves no room for a search longer than the
  // library's 2 px: its corners are left as they came, even 4 px off.
  const Vec2 centre(47.5, 47.5);
  const std::vector<std::uint8_t> im = render(centre, 16.0, 0.2, 0.0);
  const std::array<Vec2, 4> truth = corners(centre, 16.0, 0.2);
  std::array<Vec2, 4> far = truth;
  for (Vec2& p : far) p += Vec2(4.5, 0.0);
  const std::array<Vec2, 4> before = far;
  EXPECT_FALSE(refineTagCorners({im.data(), kSize, kSize, kSize}, {}, far));
  EXPECT_EQ(worstError(far, before), 0.0);
}

TEST(EdgeRefine, AForeshortenedTagRefitsOnlyTheEdgesWithRoomToSearch) {
  // 40 x 14 px (a tag seen at 70 deg): the long edges' searches would cross cells of
  // 14/8 px and keep the detector's lines; the short edges (cells of 5 px) are refitted.
  const Vec2 centre(47.3, 48.4);
  const double hx = 20.0, hy = 7.0;
  const std::vector<std::uint8_t> im = renderRect(centre, 2 * hx, 2 * hy, 0.0, 0.0);
  const std::array<Vec2, 4> truth{centre + Vec2(-hx, -hy), centre + Vec2(hx, -hy),
                                  centre + Vec2(hx, hy), centre + Vec2(-hx, hy)};
  // The detector's corners 0.8 px too far out along x (short edges off) and 0.4 px along y
  // (long edges off).
  std::array<Vec2, 4> c = truth;
  const std::array<Vec2, 4> off{Vec2(-0.8, -0.4), Vec2(0.8, -0.4), Vec2(0.8, 0.4), Vec2(-0.8, 0.4)};
  for (std::size_t i = 0; i < 4; ++i) c[i] += off[i];
  ASSERT_TRUE(refineTagCorners({im.data(), kSize, kSize, kSize}, {}, c));
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_NEAR(c[i].x(), truth[i].x(), 0.05) << "short edges refitted, corner " << i;
    EXPECT_NEAR(c[i].y(), truth[i].y() + off[i].y(), 1e-9) << "long edges kept, corner " << i;
  }
}

TEST(EdgeRefine, NoEdgeOrTheWrongStepLeavesTheCornersAlone) {
  const Vec2 centre(47.5, 47.5);
  const std::array<Vec2, 4> truth = corners(centre, 40.0, 0.1);
  std::vector<std::uint8_t> flat(kSize * kSize, 128);
  std::array<Vec2, 4> c = truth;
  EXPECT_FALSE(refineTagCorners({flat.data(), kSize, kSize, kSize}, {}, c));
  EXPECT_EQ(worstError(c, truth), 0.0);
  // A light square on a dark ground: its edges step the other way (not a tag's border).
  const std::vector<std::uint8_t> inverted = render(centre, 40.0, 0.1, 0.0, false);
  c = truth;
  EXPECT_FALSE(refineTagCorners({inverted.data(), kSize, kSize, kSize}, {}, c));
  EXPECT_EQ(worstError(c, truth), 0.0);
}

TEST(EdgeRefine, ATagAtTheImageEdgeIsRefinedFromThePixelsThereAre) {
  // Part of the search runs outside the image: those samples are skipped.
  const Vec2 centre(22.5, 48.3);
  const std::vector<std::uint8_t> im = render(centre, 40.0, 0.0, 0.0);
  const std::array<Vec2, 4> truth = corners(centre, 40.0, 0.0);
  std::array<Vec2, 4> c = perturbed(truth);
  ASSERT_TRUE(refineTagCorners({im.data(), kSize, kSize, kSize}, {}, c));
  EXPECT_LT(worstError(c, truth), 0.05);
}

}  // namespace
