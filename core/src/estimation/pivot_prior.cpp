#include "tagtruth/core/estimation/pivot_prior.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

namespace tagtruth::core {

namespace {

using Mat36 = Eigen::Matrix<double, 3, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

// Keeps C_r invertible for a pivot given exactly (its covariance zero): 1 um.
constexpr double kMinResidualVariance = 1e-12;

double huberRho(double r2, double huber_px) {
  if (huber_px <= 0.0 || r2 <= huber_px * huber_px) return r2;
  return 2.0 * huber_px * std::sqrt(r2) - huber_px * huber_px;
}

// dr/d[w; dt] for r = R exp([w]x) p_B + t + dt - p_C.
Mat36 residualJacobian(const PivotPrior& prior, const Mat3& R_CB) {
  Mat36 A;
  A.leftCols<3>().noalias() = -R_CB * skew(prior.p_B);
  A.rightCols<3>() = Mat3::Identity();
  return A;
}

Mat3 residualInformation(const PivotPrior& prior, const Mat3& R_CB) {
  Mat3 C = pivotResidualCovariance(prior, R_CB);
  C.diagonal().array() += kMinResidualVariance;
  return C.inverse();
}

// Pixel cost plus the prior's (6-parameter form) or pixel cost alone (rotation only,
// where the prior holds exactly). +inf when a point is behind the camera.
double totalCost(const CameraIntrinsics& K, const Vec3* points_B, const Vec2* observed_px, int n,
                 double huber_px, const PivotPrior& prior, double sigma2, bool rotation_only,
                 const Mat3& R_CB, const Vec3& t_CB, const double* weights) {
  double cost = 0.0;
  for (int i = 0; i < n; ++i) {
    Vec3 p_C = t_CB;
    p_C.noalias() += R_CB * points_B[i];
    Vec2 px;
    if (!projectPoint(K, p_C, px)) return std::numeric_limits<double>::infinity();
    const double rho = huberRho((px - observed_px[i]).squaredNorm(), huber_px);
    cost += weights != nullptr ? weights[i] * rho : rho;
  }
  if (!rotation_only) {
    const Vec3 r = pivotResidual(prior, R_CB, t_CB);
    cost += sigma2 * r.dot(residualInformation(prior, R_CB) * r);
  }
  return cost;
}

// Normal equations of the constrained problem. Rotation only: the 3x3 block in w, with
// t = p_C - R p_B, so a point's Jacobian is -J_proj R [P - p_B]x.
template <int N>
bool normalEquations(const CameraIntrinsics& K, const Vec3* points_B, const Vec2* observed_px,
                     int n, double huber_px, const PivotPrior& prior, double sigma2,
                     const Mat3& R_CB, const Vec3& t_CB, bool weighted, const double* weights,
                     Eigen::Matrix<double, N, N>& H, Eigen::Matrix<double, N, 1>& g) {
  H.setZero();
  g.setZero();
  for (int i = 0; i < n; ++i) {
    Vec2 px;
    Mat26 J6;
    if (!posePointJacobian(K, R_CB, t_CB, points_B[i], px, J6)) return false;
    Eigen::Matrix<double, 2, N> J;
    if constexpr (N == 3) {
      J.noalias() = J6.rightCols<3>() * (-R_CB * skew(points_B[i] - prior.p_B));
    } else {
      J = J6;
    }
    // observed_px null: the information alone (covariance), unweighted.
    const Vec2 e = observed_px != nullptr ? Vec2(px - observed_px[i]) : Vec2::Zero();
    const double r = e.norm();
    double w = weighted && huber_px > 0.0 && r > huber_px ? huber_px / r : 1.0;  // Huber IRLS
    if (weights != nullptr) w *= weights[i];
    H.noalias() += w * (J.transpose() * J);
    g.noalias() += w * (J.transpose() * e);
  }
  if constexpr (N == 6) {
    const Mat36 A = residualJacobian(prior, R_CB);
    const Mat3 W = sigma2 * residualInformation(prior, R_CB);
    const Vec3 r = pivotResidual(prior, R_CB, t_CB);
    H.noalias() += A.transpose() * W * A;
    g.noalias() += A.transpose() * (W * r);
  }
  return true;
}

template <int N>
int refine(const CameraIntrinsics& K, const Vec3* points_B, const Vec2* observed_px, int n,
           double huber_px, int max_iterations, const PivotPrior& prior, double sigma_px,
           const double* weights, Mat3& R_CB, Vec3& t_CB) {
  constexpr bool kRotationOnly = N == 3;
  const double sigma2 = sigma_px * sigma_px;
  if (kRotationOnly) t_CB = prior.p_C - R_CB * prior.p_B;
  double cost = totalCost(K, points_B, observed_px, n, huber_px, prior, sigma2, kRotationOnly, R_CB,
                          t_CB, weights);
  if (!std::isfinite(cost)) return -1;
  double lambda = 1e-4;
  int solves = 0;
  Eigen::Matrix<double, N, N> H;
  Eigen::Matrix<double, N, 1> g;
  bool rebuild = true;
  while (solves < max_iterations) {
    if (rebuild) {
      if (!normalEquations<N>(K, points_B, observed_px, n, huber_px, prior, sigma2, R_CB, t_CB,
                              true, weights, H, g))
        return -1;
      rebuild = false;
    }
    Eigen::Matrix<double, N, N> A = H;
    for (int k = 0; k < N; ++k) A(k, k) += lambda * std::max(H(k, k), 1e-12);
    const Eigen::LLT<Eigen::Matrix<double, N, N>> llt(A);
    ++solves;
    if (llt.info() != Eigen::Success) break;
    const Eigen::Matrix<double, N, 1> delta = -llt.solve(g);
    if (!delta.allFinite()) break;
    const Mat3 R_new = R_CB * expSO3(delta.template head<3>());
    Vec3 t_new;
    if constexpr (kRotationOnly) {
      t_new = prior.p_C - R_new * prior.p_B;
    } else {
      t_new = t_CB + delta.template tail<3>();
    }
    const double cost_new = totalCost(K, points_B, observed_px, n, huber_px, prior, sigma2,
                                      kRotationOnly, R_new, t_new, weights);
    if (cost_new < cost) {
      R_CB = R_new;
      t_CB = t_new;
      const double decrease = cost - cost_new;
      cost = cost_new;
      lambda = std::max(lambda * 0.1, 1e-10);
      rebuild = true;
      if (delta.norm() < 1e-9 || decrease <= 1e-10 * cost) break;
    } else {
      lambda *= 10.0;
      if (lambda > 1e8) break;
    }
  }
  // Re-orthonormalise what the products accumulate.
  Quat q(R_CB);
  q.normalize();
  R_CB = q.toRotationMatrix();
  if (kRotationOnly) t_CB = prior.p_C - R_CB * prior.p_B;
  return solves;
}

}  // namespace

PivotCovarianceCheck checkPivotCovariance(const PoseCovariance& in, PoseCovariance& symmetric) {
  const double scale = in.diagonal().cwiseAbs().maxCoeff();
  if ((in - in.transpose()).cwiseAbs().maxCoeff() > 1e-6 * scale)
    return PivotCovarianceCheck::kNotSymmetric;
  const PoseCovariance sym = 0.5 * (in + in.transpose());
  if (!(scale > 0.0) || Eigen::LLT<PoseCovariance>(sym).info() != Eigen::Success)
    return PivotCovarianceCheck::kNotPositiveDefinite;
  symmetric = sym;
  return PivotCovarianceCheck::kOk;
}

Vec3 pivotResidual(const PivotPrior& prior, const Mat3& R_CB, const Vec3& t_CB) {
  Vec3 r = t_CB - prior.p_C;
  r.noalias() += R_CB * prior.p_B;
  return r;
}

Mat3 pivotResidualCovariance(const PivotPrior& prior, const Mat3& R_CB) {
  Mat36 J;
  J.leftCols<3>() = R_CB;
  J.rightCols<3>() = -Mat3::Identity();
  return J * prior.cov * J.transpose();
}

bool pivotNis(const PivotPrior& prior, const Mat3& R_CB, const Vec3& t_CB,
              const PoseCovariance& pose_cov, double& nis) {
  const Mat36 A = residualJacobian(prior, R_CB);
  Mat3 S = A * pose_cov * A.transpose();
  S.noalias() += pivotResidualCovariance(prior, R_CB);
  S.diagonal().array() += kMinResidualVariance;
  const Eigen::LDLT<Mat3> ldlt(S);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
  const Vec3 r = pivotResidual(prior, R_CB, t_CB);
  nis = r.dot(ldlt.solve(r));
  return std::isfinite(nis);
}

bool pivotPriorIsTight(const PivotPrior& prior, const Mat3& R_CB, const PoseCovariance& pose_cov) {
  // Image: the translation block; prior: C_r. Tight when C_r <= ratio^2 * the image's
  // smallest translation variance in every direction (the largest eigenvalue of C_r
  // against the smallest of the image's).
  const Eigen::SelfAdjointEigenSolver<Mat3> image(pose_cov.bottomRightCorner<3, 3>(),
                                                  Eigen::EigenvaluesOnly);
  const Eigen::SelfAdjointEigenSolver<Mat3> pivot(pivotResidualCovariance(prior, R_CB),
                                                  Eigen::EigenvaluesOnly);
  const double image_min = image.eigenvalues().minCoeff();
  const double pivot_max = pivot.eigenvalues().maxCoeff();
  return pivot_max <= prior.tight_ratio * prior.tight_ratio * image_min;
}

int refinePoseWithPivot(const CameraIntrinsics& K, const Vec3* points_B, const Vec2* observed_px,
                        int n, double huber_px, int max_iterations, const PivotPrior& prior,
                        double sigma_px, bool rotation_only, Mat3& R_CB, Vec3& t_CB,
                        const double* weights) {
  if (rotation_only)
    return refine<3>(K, points_B, observed_px, n, huber_px, max_iterations, prior, sigma_px,
                     weights, R_CB, t_CB);
  return refine<6>(K, points_B, observed_px, n, huber_px, max_iterations, prior, sigma_px, weights,
                   R_CB, t_CB);
}

bool pivotRotationCovariance(const CameraIntrinsics& K, const Vec3* points_B, int n,
                             const Mat3& R_CB, const Vec3& t_CB, const PivotPrior& prior,
                             double sigma_px, bool rotation_only, Mat3& cov, Mat3* systematic,
                             const double* weights, PoseCovariance* fit_map) {
  if (n < 3) return false;
  const double sigma2 = sigma_px * sigma_px;
  // The pixels' information alone, in [w; dt].
  PoseCovariance H_image;
  if (!poseInformation(K, points_B, n, R_CB, t_CB, H_image, weights)) return false;
  Mat3 result;
  Mat3 bias = Mat3::Zero();
  if (rotation_only) {
    // w moves t too (t = p_C - R exp([w]x) p_B): [w; dt] = T w, T = [I; R [p_B]x]. A
    // pivot error [dp_B; dp_C] moves t by dp_C - R dp_B: [w; dt] = U dpivot.
    Eigen::Matrix<double, 6, 3> T;
    T.topRows<3>() = Mat3::Identity();
    T.bottomRows<3>().noalias() = R_CB * skew(prior.p_B);
    PoseCovariance U = PoseCovariance::Zero();
    U.bottomLeftCorner<3, 3>() = -R_CB;
    U.bottomRightCorner<3, 3>() = Mat3::Identity();
    const Mat3 H = T.transpose() * H_image * T;
    const Eigen::LDLT<Mat3> ldlt(H);
    if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
    result = ldlt.solve(Mat3::Identity());
    // The fit turns to explain the pixels a wrong pivot puts elsewhere: w = -A dpivot.
    const Mat36 A = ldlt.solve(T.transpose() * H_image * U);
    bias.noalias() = A * prior.cov * A.transpose();
    if (fit_map != nullptr) *fit_map = T * ldlt.solve(T.transpose());
  } else {
    const Mat36 A = residualJacobian(prior, R_CB);
    const PoseCovariance H_prior = A.transpose() * (sigma2 * residualInformation(prior, R_CB)) * A;
    const PoseCovariance H = H_image + H_prior;
    const Eigen::LDLT<PoseCovariance> ldlt(H);
    if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
    const PoseCovariance inverse = ldlt.solve(PoseCovariance::Identity());
    // sigma^2 H^-1 = sigma^2 H^-1 H_image H^-1 (the pixels' noise) + sigma^2 H^-1 H_prior
    // H^-1 (the prior's error, the same in every frame).
    result = (inverse * H_image * inverse).topLeftCorner<3, 3>();
    bias = sigma2 * (inverse * H_prior * inverse).topLeftCorner<3, 3>();
    if (fit_map != nullptr) *fit_map = inverse;
  }
  if (!result.allFinite() || !bias.allFinite()) return false;
  cov = 0.5 * (result + result.transpose());
  if (systematic != nullptr) *systematic = 0.5 * (bias + bias.transpose());
  return true;
}

}  // namespace tagtruth::core
