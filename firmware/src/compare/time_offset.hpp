// The frames' time offset against a reference rate log (`tagtruth replay DIR
// --estimate-time-offset RATES.csv`; docs/board.md "Time").
//
// A constant offset of every frame's time cannot be seen in the frames alone: shifting
// all of them gives the same motion a little earlier, which fits them as well (the
// attitude filter's innovations stay zero-mean). Against a second clock it can: a gyro on
// the testbed, logging body rates on the clock the truth is to be compared on.
//
// Model: frame i, at time t_i (the loop's, [camera] time_offset_s included), measured the
// attitude the testbed had at the reference's time t_i + tau. A Kalman filter driven by
// the reference's rates (state: the Euler angles and the reference's bias; the rates
// interpolated linearly, integrated by the midpoint rule through eq. 1) takes each frame's
// measured angles with their R as its measurement at t_i + tau. The innovations are
// white when tau is right; a wrong tau leaves in them the rate change over tau. tau is
// the maximum of the innovations' log-likelihood L(tau): a scan over +- search_s, then a
// golden-section search around its best point. The likelihood is Gaussian up to an NIS of
// 11.34 (chi-square, 3 dof, 0.99) and Huber's beyond it, with the update weighed down to
// match: a few poses far off, which the loop's gate let through, cannot pull tau.
//
// Its 1-sigma is the sandwich of the likelihood: sigma^2 = M / H^2, with H = -L''(tau)
// and M the long-run variance of the per-frame scores d l_i / d tau (Andrews and
// Monahan: AR(1) prewhitening, then Newey-West with Andrews' bandwidth). That
// stays honest when the frames' R is off or their errors are correlated from frame to
// frame (which the plain 1 / H is not). Only changes of the rate inform tau: under a
// constant rate a time shift is a constant attitude offset, which the bias absorbs.
//
// The reference's noise per sample is taken from the log itself (the spread of its
// second differences), unless given; its bias may wander as a random walk of
// bias_walk rad/s per sqrt(s).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::firmware {

// One row of the reference rate log: body rates p, q, r in B (rad/s).
struct RateSample {
  double t_s = 0.0;
  core::Vec3 rate = core::Vec3::Zero();
  int line = 0;  // in its file
};

// One frame's attitude measurement (the pose fit's angles and R); valid false: none, or
// an outlier.
struct FrameAttitude {
  double t_s = 0.0;
  bool valid = false;
  core::Euler321 measured;
  core::Mat3 R = core::Mat3::Identity();  // rad^2, of roll, pitch, yaw
};

struct TimeOffsetOptions {
  double search_s = 0.5;       // tau is searched in +- this
  double step_s = 0.005;       // the scan's step
  double rate_noise = 0.0;     // the reference's white noise per sample (rad/s); 0: estimated
  double bias_walk = 1e-5;     // the reference bias's random walk, rad/s per sqrt(s)
  double initial_bias = 0.02;  // the reference bias's 1-sigma at the start (rad/s, ~1 deg/s)
};

struct TimeOffsetResult {
  bool ok = false;
  std::string error;  // why not, when !ok
  double offset_s = 0.0;
  double sigma_s = 0.0;        // the sandwich's
  double model_sigma_s = 0.0;  // 1 / sqrt(H): what the frames' R and the rate noise alone say
  core::Vec3 bias = core::Vec3::Zero();  // the reference's at the end of the run, rad/s
  double rate_noise = 0.0;               // the reference's noise used, rad/s per sample
  double mean_nis = 0.0;                 // of the frames' innovations at tau (3 expected)
  std::size_t frames = 0;                // frames in the fit
  int bandwidth = 0;                     // Newey-West lags (after prewhitening)
  // The scan's highest other local maximum, further than 3 sigma from the best (NaN when
  // none), and how far its log-likelihood lies below the best's: a motion that repeats
  // gives one nearly as high.
  double other_maximum_s = 0.0;
  double other_maximum_drop = 0.0;
  std::vector<double> scan_offset_s, scan_log_likelihood;
};

// Frames whose search window reaches past either end of the reference or across a gap in
// it (over kGapIntervals median intervals) are left out; the filter starts again after
// such a stretch.
inline constexpr double kGapIntervals = 5.0;
inline constexpr std::size_t kMinFrames = 20;

[[nodiscard]] TimeOffsetResult estimateTimeOffset(const std::vector<FrameAttitude>& frames,
                                                  const std::vector<RateSample>& reference,
                                                  const TimeOffsetOptions& options = {});

// The same estimate from each half of the frames (split at the middle frame in time): a
// check of the whole run's sigma. Errors the sigma does not count (pose errors that move
// with the attitude and so with the motion) differ from one half to the other; they show
// as halves further apart than their sigmas allow.
struct TimeOffsetHalves {
  TimeOffsetResult first, second;
  bool ok = false;                // both halves estimated
  double difference_sigma = 0.0;  // |first - second| / sqrt(sigma1^2 + sigma2^2)
};
[[nodiscard]] TimeOffsetHalves estimateTimeOffsetHalves(const std::vector<FrameAttitude>& frames,
                                                        const std::vector<RateSample>& reference,
                                                        const TimeOffsetOptions& options = {});

// The reference's white noise per sample, from the spread of its second differences
// (rad/s): the median absolute deviation of w[k+1] - 2 w[k] + w[k-1] over sqrt(6), over
// the three axes. The motion's own curvature adds to it; at 100 Hz and more it is small.
[[nodiscard]] double estimateRateNoise(const std::vector<RateSample>& reference);

}  // namespace tagtruth::firmware
