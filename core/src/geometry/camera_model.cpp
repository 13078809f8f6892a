#include "tagtruth/core/geometry/camera_model.hpp"

#include <cmath>

namespace tagtruth::core {

Vec2 distortNormalized(const CameraIntrinsics& K, const Vec2& xn) {
  const double k1 = K.distortion[0], k2 = K.distortion[1], p1 = K.distortion[2],
               p2 = K.distortion[3], k3 = K.distortion[4];
  const double x = xn.x(), y = xn.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
  const double yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
  return {xd, yd};
}

Vec2 normalizedToPixel(const CameraIntrinsics& K, const Vec2& xn) {
  const Vec2 d = distortNormalized(K, xn);
  return {K.fx * d.x() + K.cx, K.fy * d.y() + K.cy};
}

bool projectPoint(const CameraIntrinsics& K, const Vec3& p_C, Vec2& px) {
  if (p_C.z() <= 0.0) return false;
  px = normalizedToPixel(K, Vec2(p_C.x() / p_C.z(), p_C.y() / p_C.z()));
  return true;
}

Vec2 undistortPixel(const CameraIntrinsics& K, const Vec2& px) {
  const Vec2 xd((px.x() - K.cx) / K.fx, (px.y() - K.cy) / K.fy);
  if (!K.hasDistortion()) return xd;
  // Fixed-point iteration x <- (xd - tangential(x)) / radial(x), then a few Newton
  // steps on the forward model for accuracy at the image edges.
  Vec2 x = xd;
  for (int i = 0; i < 20; ++i) {
    const Vec2 err = distortNormalized(K, x) - xd;
    if (err.squaredNorm() < 1e-24) break;
    // Numerical Jacobian of the forward model (2x2, cheap and robust).
    constexpr double h = 1e-7;
    Eigen::Matrix2d J;
    J.col(0) =
        (distortNormalized(K, x + Vec2(h, 0)) - distortNormalized(K, x - Vec2(h, 0))) / (2 * h);
    J.col(1) =
        (distortNormalized(K, x + Vec2(0, h)) - distortNormalized(K, x - Vec2(0, h))) / (2 * h);
    const double det = J.determinant();
    if (std::abs(det) < 1e-12) break;
    x -= J.inverse() * err;
  }
  return x;
}

}  // namespace tagtruth::core
