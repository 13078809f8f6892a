#include "tagtruth/core/estimation/rts_smoother.hpp"

#include <Eigen/Cholesky>

namespace tagtruth::core {

namespace {

using ekf::StateMatrix;
using ekf::StateVector;

void wrapAngles(StateVector& x) {
  x(ekf::kRoll) = wrapAngle(x(ekf::kRoll));
  x(ekf::kYaw) = wrapAngle(x(ekf::kYaw));
}

}  // namespace

void rtsBackwardStep(const EkfStepRecord& k, const EkfStepRecord& next,
                     const SmoothedState& smoothed_next, SmoothedState& out) {
  // A revoked update: step k's posterior is its prior.
  const StateVector& x_post = next.revokes_previous ? k.x_prior : k.x_post;
  const StateMatrix& P_post = next.revokes_previous ? k.P_prior : k.P_post;
  // Cov(x_k, x_{k+1} | past) = P+_k Phi^T; the gain solves P-_{k+1} C^T = Phi P+_k.
  StateMatrix cross;
  cross.noalias() = next.transition * P_post;  // Phi P+_k
  StateMatrix prior = next.P_prior;
  for (int i = 0; i < ekf::kStateSize; ++i) {
    if (prior(i, i) <= 0.0) {
      // A state held exactly (no variance): it takes no correction.
      prior.row(i).setZero();
      prior.col(i).setZero();
      prior(i, i) = 1.0;
      cross.row(i).setZero();
    }
  }
  const Eigen::LDLT<StateMatrix> ldlt(prior);
  if (ldlt.info() != Eigen::Success) {
    out.valid = true;
    out.x = x_post;
    out.P = P_post;
    return;
  }
  const StateMatrix Ct = ldlt.solve(cross);
  StateVector dx = smoothed_next.x - next.x_prior;
  dx(ekf::kRoll) = wrapAngle(dx(ekf::kRoll));
  dx(ekf::kYaw) = wrapAngle(dx(ekf::kYaw));
  out.valid = true;
  out.x = x_post;
  out.x.noalias() += Ct.transpose() * dx;
  wrapAngles(out.x);
  const StateMatrix dP = smoothed_next.P - next.P_prior;
  StateMatrix CdP;
  CdP.noalias() = Ct.transpose() * dP;
  out.P = P_post;
  out.P.noalias() += CdP * Ct;
  const StateMatrix Pt = out.P.transpose();
  out.P = 0.5 * (out.P + Pt);
}

void rtsSmooth(const EkfStepRecord* records, std::size_t n, SmoothedState* out) {
  for (std::size_t i = n; i-- > 0;) {
    const EkfStepRecord& r = records[i];
    if (!r.valid) {
      out[i] = SmoothedState{};
      continue;
    }
    const bool last_of_segment =
        i + 1 == n || !records[i + 1].valid || records[i + 1].segment_start;
    if (last_of_segment) {
      out[i].valid = true;
      out[i].x = r.x_post;
      out[i].P = r.P_post;
      continue;
    }
    rtsBackwardStep(r, records[i + 1], out[i + 1], out[i]);
  }
}

}  // namespace tagtruth::core
