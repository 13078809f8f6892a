// The part of the measurement error that carries over from frame to frame, and what it
// adds to the filter's sigma (docs/filter.md "Error carried from frame to frame").
//
// The pose fit's errors are not white in time: the same tags seen from nearly the same
// view err nearly alike in consecutive frames (bench_filter_mc: 60-85 % of the raw error
// carries over to the next frame). The filter takes them as white, so it believes that
// averaging N frames divides the error by N, and its P is too small by the part that
// does not average. Its innovations show it: consecutive measurements agree with each
// other better than their R says, and the mean NIS falls below 3 (0.3 on the default
// preset, 0.8 on the hard one).
//
// The model: a fraction c of each measurement's error covariance R is common to the
// frames the filter averages, the rest white. A filter's estimate is a weighted average of
// recent measurements with weights summing to one: the white part averages to the
// filter's own P (scaled by 1 - c), the common part passes through whole. So the estimate's
// error covariance is (1 - c) P + c R = P + c (R - P). The innovation r = y - h(x-) loses
// the common part too (the prediction carries it): E[r r^T] = (1 - c) S, so the mean NIS
// is 3 (1 - c), whatever the share of P- in S, and c = 1 - mean NIS / 3. The estimate is
// unchanged; only its reported covariance grows. For white errors and an honest filter
// the mean NIS is 3 and c is 0; a filter more cautious than its motion needs (a P- larger
// than the prediction's error) also shows a NIS below 3, and gains a little more sigma.
#pragma once

#include "tagtruth/core/estimation/attitude_sample.hpp"
#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

struct CarriedErrorConfig {
  double forgetting = 0.99;   // per measurement: the NIS is averaged over about 100 frames
  double prior_count = 10.0;  // pseudo-measurements at NIS 3 (c = 0) before any evidence
  double max_fraction = 0.95;
};

class CarriedErrorEstimator {
 public:
  explicit CarriedErrorEstimator(CarriedErrorConfig config = {});

  // The NIS (3 dof) of a measurement the filter accepted. Non-finite or negative values
  // are ignored.
  void addInnovation(double nis);

  // c: the fraction of R that carries over, in [0, max_fraction].
  [[nodiscard]] double fraction() const { return fraction_; }
  // The faded mean NIS it was learnt from (3 before any evidence).
  [[nodiscard]] double meanNis() const { return nis_sum_ / count_; }

  void reset();

 private:
  CarriedErrorConfig config_;
  double nis_sum_ = 0.0;
  double count_ = 0.0;
  double fraction_ = 0.0;
};

// What the carried part adds to an estimate of covariance P whose latest measurement had
// covariance R: c (R - P), with negative directions dropped (an estimate already less
// certain than one measurement gains nothing). Symmetric, positive semi-definite.
[[nodiscard]] Mat3 carriedCovariance(double fraction, const Mat3& R, const Mat3& P);

// The attitude covariance an estimate of covariance P reports for sample s's frame: P plus
// the biases it cannot average (s.systematic_covariance) plus the carried part of
// s.carried_fraction and s.carried_reference. The forward filter's and the fixed-lag
// smoother's; the replay smoother learns its own fraction from its residuals
// (firmware/src/smoothing/run_smoother.cpp) and adds carriedCovariance with it.
[[nodiscard]] inline Mat3 reportedAttitudeCovariance(const AttitudeSample& s, const Mat3& P) {
  return P + s.systematic_covariance +
         carriedCovariance(s.carried_fraction, s.carried_reference, P);
}

}  // namespace tagtruth::core
