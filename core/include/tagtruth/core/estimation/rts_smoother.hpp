// Rauch-Tung-Striebel fixed-interval smoother over the attitude EKF's steps (Rauch, Tung
// and Striebel 1965; Simo Sarkka, "Bayesian Filtering and Smoothing", 2013, sec. 8.2 and
// 9.1 for the extended form). DESIGN.md "Post-processed truth beats real-time truth".
//
// The forward filter leaves one EkfStepRecord per step: prior x-, P- at the step's time,
// the transition Phi from the previous posterior, posterior x+, P+. Backwards, within each
// segment (from a (re-)initialisation to the next):
//   C_k   = P+_k Phi_{k+1}^T (P-_{k+1})^-1
//   xs_k  = x+_k + C_k (xs_{k+1} - x-_{k+1})        (roll and yaw differences wrapped)
//   Ps_k  = P+_k + C_k (Ps_{k+1} - P-_{k+1}) C_k^T
// A state with no variance at all (the paper's acceleration states, held at zero) is left
// out of the inverse: its rows of Phi P+ are zero, so it takes no correction.
#pragma once

#include <cstddef>

#include "tagtruth/core/estimation/attitude_ekf.hpp"

namespace tagtruth::core {

struct SmoothedState {
  bool valid = false;  // the filter had a state at this step
  ekf::StateVector x = ekf::StateVector::Zero();
  ekf::StateMatrix P = ekf::StateMatrix::Zero();
};

// Smooths records[0..n) into out[0..n) (caller-allocated). first..last may be a window of
// a longer run (the fixed-lag smoother): the newest record's smoothed state is its
// posterior. No heap allocation.
void rtsSmooth(const EkfStepRecord* records, std::size_t n, SmoothedState* out);

// One backward step: the smoothed state at k from the filter's record k, the record k+1
// that follows it, and the smoothed state at k+1. For callers that walk a ring buffer.
void rtsBackwardStep(const EkfStepRecord& k, const EkfStepRecord& next,
                     const SmoothedState& smoothed_next, SmoothedState& out);

}  // namespace tagtruth::core
