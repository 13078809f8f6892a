#include "tagtruth/core/vision/tag_pose.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <utility>

namespace tagtruth::core {

namespace {

using Mat2 = Eigen::Matrix2d;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat8 = Eigen::Matrix<double, 8, 8>;
using Vec8 = Eigen::Matrix<double, 8, 1>;

constexpr double kInf = std::numeric_limits<double>::infinity();

// Canonical square: the tag corners scaled to +-1. The rotation IPPE returns does not
// depend on the model's scale, and +-1 keeps the homography system well conditioned.
constexpr double kCanonical[4][2] = {{-1.0, -1.0}, {1.0, -1.0}, {1.0, 1.0}, {-1.0, 1.0}};

double huberCost(double r2, double huber_px) {
  if (huber_px <= 0.0 || r2 <= huber_px * huber_px) return r2;
  return 2.0 * huber_px * std::sqrt(r2) - huber_px * huber_px;
}

// Homography (H(2,2) = 1) mapping the canonical square onto the normalised points q:
// the 8x8 direct linear system, exact for four correspondences.
bool squareHomography(const std::array<Vec2, 4>& q, Mat3& H) {
  Mat8 A = Mat8::Zero();
  Vec8 b;
  for (int i = 0; i < 4; ++i) {
    const double x = kCanonical[i][0], y = kCanonical[i][1];
    const double u = q[i].x(), v = q[i].y();
    A.row(2 * i) << x, y, 1.0, 0.0, 0.0, 0.0, -x * u, -y * u;
    A.row(2 * i + 1) << 0.0, 0.0, 0.0, x, y, 1.0, -x * v, -y * v;
    b(2 * i) = u;
    b(2 * i + 1) = v;
  }
  const Eigen::FullPivLU<Mat8> lu(A);
  if (!lu.isInvertible()) return false;
  const Vec8 h = lu.solve(b);
  if (!h.allFinite()) return false;
  H << h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), 1.0;
  return true;
}

// Re-orthonormalises a matrix that is a rotation up to rounding, through the unit
// quaternion (far cheaper than the SVD projection, and exact enough for ~1e-12 drift).
Mat3 nearestRotation(const Mat3& R) {
  Quat q(R);
  q.normalize();
  return q.toRotationMatrix();
}

// Rotation taking e3 onto the unit vector s (Rodrigues about e3 x s).
Mat3 rotationTakingZTo(const Vec3& s) {
  const Vec3 axis(-s.y(), s.x(), 0.0);  // e3 x s
  const double sinAngle = axis.norm();
  const double cosAngle = s.z();
  if (sinAngle < 1e-14) return Mat3::Identity();
  const Mat3 K = skew(axis / sinAngle);
  Mat3 R = Mat3::Identity();
  R.noalias() += sinAngle * K;
  R.noalias() += (1.0 - cosAngle) * (K * K);
  return R;
}

// Largest singular value of a 2x2 matrix, closed form.
double largestSingularValue(const Mat2& C) {
  const double f = C.squaredNorm();
  const double d = C.determinant();
  const double disc = std::max(0.0, f * f - 4.0 * d * d);
  return std::sqrt(0.5 * (f + std::sqrt(disc)));
}

// IPPE (Collins & Bartoli 2014, Sec. 4): the two rotations of a plane from the Jacobian
// J of the homography at the model origin and the image v of that origin. With
// s = [v; 1]/|[v; 1]| and Rv e3 = s, J = (1/z) [I | -v] Rv M22 where M = Rv^T R: the
// top-left 2x2 block of the rotation M is C = ([I | -v] Rv(:, 0:1))^-1 J up to the
// scale gamma = sigma_max(C) (the block of a rotation has largest singular value 1).
// Completing its first two columns to unit, orthogonal 3-vectors leaves one sign free:
// that sign is the two-fold ambiguity.
bool ippeRotations(const Mat2& J, const Vec2& v, Mat3& R1, Mat3& R2) {
  const Vec3 s = Vec3(v.x(), v.y(), 1.0).normalized();
  const Mat3 Rv = rotationTakingZTo(s);
  Eigen::Matrix<double, 2, 3> P;
  P << 1.0, 0.0, -v.x(), 0.0, 1.0, -v.y();
  const Mat2 A = P * Rv.leftCols<2>();
  if (std::abs(A.determinant()) < 1e-14) return false;
  const Mat2 C = A.inverse() * J;
  const double gamma = largestSingularValue(C);
  if (!(gamma > 1e-14) || !std::isfinite(gamma)) return false;
  const Mat2 B = C / gamma;
  const double c0 = std::sqrt(std::max(0.0, 1.0 - B.col(0).squaredNorm()));
  double c1 = std::sqrt(std::max(0.0, 1.0 - B.col(1).squaredNorm()));
  if (B.col(0).dot(B.col(1)) > 0.0) c1 = -c1;  // orthogonal columns: c0 c1 = -b0.b1
  for (int k = 0; k < 2; ++k) {
    const double sign = k == 0 ? 1.0 : -1.0;
    const Vec3 m0(B(0, 0), B(1, 0), sign * c0);
    const Vec3 m1(B(0, 1), B(1, 1), sign * c1);
    Mat3 M;
    M.col(0) = m0;
    M.col(1) = m1;
    M.col(2) = m0.cross(m1);
    (k == 0 ? R1 : R2) = nearestRotation(Rv * M);
  }
  return true;
}

// Translation for a fixed rotation: the linear least-squares solution of
// [1 0 -qx; 0 1 -qy] (R p_i + t) = 0 over the four corners (q undistorted, normalised).
bool translationForRotation(const Mat3& R, const std::array<Vec3, 4>& corners_T,
                            const std::array<Vec2, 4>& q, Vec3& t) {
  Mat3 N = Mat3::Zero();
  Vec3 r = Vec3::Zero();
  for (int i = 0; i < 4; ++i) {
    Eigen::Matrix<double, 2, 3> A;
    A << 1.0, 0.0, -q[i].x(), 0.0, 1.0, -q[i].y();
    const Vec3 Rp = R * corners_T[i];
    const Vec2 b = -(A * Rp);
    N.noalias() += A.transpose() * A;
    r.noalias() += A.transpose() * b;
  }
  const Eigen::LDLT<Mat3> ldlt(N);
  if (ldlt.info() != Eigen::Success) return false;
  t = ldlt.solve(r);
  return t.allFinite();
}

}  // namespace

Vec3 tagCornerInTag(int i, double size_m) {
  const double h = 0.5 * size_m;
  return {kCanonical[i & 3][0] * h, kCanonical[i & 3][1] * h, 0.0};
}

bool projectPointWithJacobian(const CameraIntrinsics& K, const Vec3& p_C, Vec2& px,
                              Mat23& d_px_d_pC) {
  const double Z = p_C.z();
  if (!(Z > 0.0)) return false;
  const double invZ = 1.0 / Z;
  const double x = p_C.x() * invZ, y = p_C.y() * invZ;
  // d(x, y)/d(p_C) for the pinhole.
  Mat23 d_n_d_p;
  d_n_d_p << invZ, 0.0, -x * invZ, 0.0, invZ, -y * invZ;

  const double k1 = K.distortion[0], k2 = K.distortion[1], p1 = K.distortion[2],
               p2 = K.distortion[3], k3 = K.distortion[4];
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double dRadial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3);
  const double xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
  const double yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
  // d(xd, yd)/d(x, y) of OpenCV's model (dr2/dx = 2x, dr2/dy = 2y).
  Mat2 d_d_d_n;
  d_d_d_n(0, 0) = radial + 2.0 * x * x * dRadial_dr2 + 2.0 * p1 * y + 6.0 * p2 * x;
  d_d_d_n(0, 1) = 2.0 * x * y * dRadial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y;
  d_d_d_n(1, 0) = 2.0 * x * y * dRadial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y;
  d_d_d_n(1, 1) = radial + 2.0 * y * y * dRadial_dr2 + 6.0 * p1 * y + 2.0 * p2 * x;

  px = Vec2(K.fx * xd + K.cx, K.fy * yd + K.cy);
  const Mat2 F = Eigen::Vector2d(K.fx, K.fy).asDiagonal();
  d_px_d_pC.noalias() = F * d_d_d_n * d_n_d_p;
  return true;
}

double reprojectionCost(const CameraIntrinsics& K, const Vec3* points_X, const Vec2* observed_px,
                        int n, double huber_px, const Mat3& R_CX, const Vec3& t_CX,
                        const double* weights) {
  double cost = 0.0;
  for (int i = 0; i < n; ++i) {
    Vec3 p_C = t_CX;
    p_C.noalias() += R_CX * points_X[i];
    Vec2 px;
    if (!projectPoint(K, p_C, px)) return kInf;
    const double rho = huberCost((px - observed_px[i]).squaredNorm(), huber_px);
    cost += weights != nullptr ? weights[i] * rho : rho;
  }
  return cost;
}

bool posePointJacobian(const CameraIntrinsics& K, const Mat3& R_CX, const Vec3& t_CX,
                       const Vec3& p_X, Vec2& px, Mat26& J) {
  Vec3 p_C = t_CX;
  p_C.noalias() += R_CX * p_X;
  Mat23 Jp;
  if (!projectPointWithJacobian(K, p_C, px, Jp)) return false;
  J.leftCols<3>().noalias() = -Jp * R_CX * skew(p_X);
  J.rightCols<3>() = Jp;
  return true;
}

int refinePose(const CameraIntrinsics& K, const Vec3* points_X, const Vec2* observed_px, int n,
               const PoseRefineOptions& options, Mat3& R_CX, Vec3& t_CX) {
  double cost =
      reprojectionCost(K, points_X, observed_px, n, options.huber_px, R_CX, t_CX, options.weights);
  if (!std::isfinite(cost)) return -1;
  double lambda = 1e-4;  // Marquardt damping, relative to diag(H)
  int solves = 0;
  // Build the normal equations once per accepted pose; a rejected step only raises the
  // damping and solves again.
  Mat6 H;
  Vec6 g;
  bool rebuild = true;
  while (solves < options.max_iterations) {
    if (rebuild) {
      H.setZero();
      g.setZero();
      for (int i = 0; i < n; ++i) {
        Vec2 px;
        Mat26 J;
        if (!posePointJacobian(K, R_CX, t_CX, points_X[i], px, J)) return -1;
        const Vec2 e = px - observed_px[i];
        // IRLS weight of the Huber loss on the residual norm.
        const double r = e.norm();
        double w = (options.huber_px > 0.0 && r > options.huber_px) ? options.huber_px / r : 1.0;
        if (options.weights != nullptr) w *= options.weights[i];
        H.noalias() += w * (J.transpose() * J);
        g.noalias() += w * (J.transpose() * e);
      }
      rebuild = false;
    }
    Mat6 A = H;
    for (int k = 0; k < 6; ++k) A(k, k) += lambda * std::max(H(k, k), 1e-12);
    const Eigen::LLT<Mat6> llt(A);
    ++solves;
    if (llt.info() != Eigen::Success) break;
    const Vec6 delta = -llt.solve(g);
    if (!delta.allFinite()) break;
    // Converged: the step is below 1e-10 rad / 1e-10 m (rounding from here on).
    if (delta.head<3>().norm() < 1e-10 && delta.tail<3>().norm() < 1e-10) break;
    const Mat3 R_new = R_CX * expSO3(delta.head<3>());
    const Vec3 t_new = t_CX + delta.tail<3>();
    const double cost_new = reprojectionCost(K, points_X, observed_px, n, options.huber_px, R_new,
                                             t_new, options.weights);
    if (cost_new < cost) {
      R_CX = R_new;
      t_CX = t_new;
      const double decrease = cost - cost_new;
      cost = cost_new;
      lambda = std::max(lambda * 0.1, 1e-10);
      rebuild = true;
      // Converged: a step below 1e-9 rad / 1e-9 m, or the cost stalls.
      if (delta.head<3>().norm() < 1e-9 && delta.tail<3>().norm() < 1e-9) break;
      if (decrease <= 1e-10 * cost) break;
    } else {
      lambda *= 10.0;
      if (lambda > 1e8) break;
    }
  }
  // exp() keeps R on SO(3) up to rounding; clear what a few products accumulate.
  R_CX = nearestRotation(R_CX);
  return solves;
}

bool poseRotationCovariance(const CameraIntrinsics& K, const Vec3* points_X, int n,
                            const Mat3& R_CX, const Vec3& t_CX, Mat3& cov, const double* weights) {
  PoseCovariance full;
  if (!poseCovariance(K, points_X, n, R_CX, t_CX, full, weights)) return false;
  cov = full.topLeftCorner<3, 3>();
  return true;
}

bool poseInformation(const CameraIntrinsics& K, const Vec3* points_X, int n, const Mat3& R_CX,
                     const Vec3& t_CX, PoseCovariance& H, const double* weights) {
  H.setZero();
  for (int i = 0; i < n; ++i) {
    Vec2 px;
    Mat26 J;
    if (!posePointJacobian(K, R_CX, t_CX, points_X[i], px, J)) return false;
    if (weights != nullptr)
      H.noalias() += weights[i] * (J.transpose() * J);
    else
      H.noalias() += J.transpose() * J;
  }
  return true;
}

bool poseCovariance(const CameraIntrinsics& K, const Vec3* points_X, int n, const Mat3& R_CX,
                    const Vec3& t_CX, PoseCovariance& cov, const double* weights) {
  if (n < 3) return false;
  Mat6 H;
  if (!poseInformation(K, points_X, n, R_CX, t_CX, H, weights)) return false;
  const Eigen::LDLT<Mat6> ldlt(H);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
  // A pivot this small against the largest means a direction the points do not fix.
  const Vec6 d = ldlt.vectorD();
  if (!(d.minCoeff() > 1e-12 * d.maxCoeff())) return false;
  const Mat6 inverse = ldlt.solve(Mat6::Identity());
  if (!inverse.allFinite()) return false;
  cov = 0.5 * (inverse + inverse.transpose());
  return true;
}

bool solveTagPose(const CameraIntrinsics& K, const std::array<Vec2, 4>& corners_px,
                  double tag_size_m, TagPoseCandidates& out) {
  out.count = 0;
  if (!(tag_size_m > 0.0) || !std::isfinite(tag_size_m)) return false;
  std::array<Vec2, 4> q;
  std::array<Vec3, 4> corners_T;
  for (int i = 0; i < 4; ++i) {
    if (!corners_px[i].allFinite()) return false;
    q[i] = undistortPixel(K, corners_px[i]);
    corners_T[i] = tagCornerInTag(i, tag_size_m);
  }
  Mat3 H;
  if (!squareHomography(q, H)) return false;
  // Jacobian of the homography at the model origin (H(2,2) = 1) and the origin's image.
  const Vec2 v(H(0, 2), H(1, 2));
  Mat2 J;
  J << H(0, 0) - H(2, 0) * H(0, 2), H(0, 1) - H(2, 1) * H(0, 2), H(1, 0) - H(2, 0) * H(1, 2),
      H(1, 1) - H(2, 1) * H(1, 2);
  Mat3 R[2];
  if (!ippeRotations(J, v, R[0], R[1])) return false;

  // Raw IPPE candidates, then each refined by LM on the distorted-pixel error. Near a
  // frontal view the mirrored pose is often no local minimum of that error: its
  // refinement slides into the true one. Then the mirrored candidate is kept as IPPE
  // gave it, so the caller still sees the alternative and how well it fits (a lone
  // near-frontal tag under noise is genuinely ambiguous; BodyPoseSolver decides).
  TagPoseCandidate raw[2];
  TagPoseCandidate refined[2];
  bool valid[2] = {false, false};
  PoseRefineOptions refine;
  refine.max_iterations = 8;
  for (int k = 0; k < 2; ++k) {
    raw[k].R_CT = R[k];
    if (!translationForRotation(raw[k].R_CT, corners_T, q, raw[k].t_CT)) continue;
    refined[k] = raw[k];
    valid[k] = refinePose(K, corners_T.data(), corners_px.data(), 4, refine, refined[k].R_CT,
                          refined[k].t_CT) >= 0;
  }
  if (valid[0] && valid[1]) {
    const double separation = rotationAngleBetween(raw[0].R_CT, raw[1].R_CT);
    const double after = rotationAngleBetween(refined[0].R_CT, refined[1].R_CT);
    if (after < 0.25 * separation) {
      // Collapsed: the candidate that moved further keeps its IPPE value.
      const int moved = rotationAngleBetween(raw[0].R_CT, refined[0].R_CT) >
                                rotationAngleBetween(raw[1].R_CT, refined[1].R_CT)
                            ? 0
                            : 1;
      refined[moved] = raw[moved];
    }
  }
  for (int k = 0; k < 2; ++k) {
    if (!valid[k]) continue;
    TagPoseCandidate& c = refined[k];
    const double cost =
        reprojectionCost(K, corners_T.data(), corners_px.data(), 4, 0.0, c.R_CT, c.t_CT);
    if (!std::isfinite(cost)) continue;  // a corner behind the camera: not a physical pose
    // Only the printed face can be detected: a pose showing the tag's back (z_T away from
    // the camera) is the mirror image of the corners, not a physical solution.
    if (c.R_CT.col(2).dot(c.t_CT) >= 0.0) continue;
    c.reprojection_rms_px = std::sqrt(cost / 4.0);
    out.candidates[static_cast<std::size_t>(out.count++)] = c;
  }
  if (out.count == 2 &&
      out.candidates[1].reprojection_rms_px < out.candidates[0].reprojection_rms_px)
    std::swap(out.candidates[0], out.candidates[1]);
  return out.count > 0;
}

}  // namespace tagtruth::core
