// The maths of `tagtruth compare` (docs/reports-and-compare.md "Comparing an attitude log with the
// truth"): a testbed's own attitude estimate against tagtruth's truth log.
//
// For every estimate sample at time t (its own clock) the truth is interpolated at
// t + offset: slerp between the two truth rows around it, the truth's 1-sigma linearly.
// A sample before the first or after the last truth row is flagged "outside"; one whose
// two truth rows are further apart than gap_intervals median frame intervals is flagged
// "gap" (a stretch without truth is never bridged).
//
// The error of a sample is the rotation from the truth's body axes to the estimate's,
// E = R_IB,truthᵀ · R_IB,estimate, written as a rotation vector in the body frame
// (e = log E, core::logSO3): |e| is the error angle, e_x, e_y, e_z its parts about the
// body's x, y, z axes. The bias is the mean error rotation (the Karcher mean on SO(3):
// M with Σ log(Mᵀ E_j) = 0), reported as an angle and a body axis; the noise is what is
// left, r_j = log(Mᵀ E_j). These are the figures an ADCS acceptance test quotes (RMS,
// 95th percentile, max, bias), beside the truth's own sigma over the same samples.
//
// The clock offset (estimate_offset) minimises the noise spread J(τ) = mean |r_j(τ)|²:
// a coarse scan, a fine scan around its minimum and a least-squares parabola through
// the fine points near the best one. Its 1-sigma is from the curvature: for the
// linearised residuals r_j(τ) = r_j + g_j (τ - τ̂), J'' = 2 mean |g_j|², and with the
// residual variance σ² per component, var τ̂ = σ² / Σ|g_j|² = 2σ² / (n J'')
// (the Gauss-Newton covariance of a least-squares parameter). Only
// changes of the rate inform the offset: under a constant rate a clock offset is a
// constant rotation, indistinguishable from the bias.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::firmware {

struct TruthSample {
  double t_s = 0.0;
  core::Quat q_IB = core::Quat::Identity();
  core::Vec3 sigma_rad = core::Vec3::Zero();  // 1-sigma of roll, pitch, yaw
};

struct EstimateSample {
  double t_s = 0.0;  // the estimate's own clock
  core::Quat q_IB = core::Quat::Identity();
  int line = 0;  // in its file, for the errors CSV
};

struct CompareOptions {
  double offset_s = 0.0;  // truth time = estimate time + offset (the scan's centre when estimating)
  bool estimate_offset = false;
  double offset_search_s = 2.0;  // the coarse scan covers offset_s ± this
  double coarse_step_s = 0.005;
  double fine_step_s = 0.0005;
  double gap_intervals = 3.0;  // a truth gap: rows further apart than this × median interval
};

enum class SampleFlag { kCompared, kOutside, kGap };
[[nodiscard]] const char* sampleFlagName(SampleFlag flag);

struct SampleError {
  double t_s = 0.0;        // the estimate's time
  double truth_t_s = 0.0;  // t_s + offset
  int line = 0;
  SampleFlag flag = SampleFlag::kCompared;
  core::Vec3 error_rad = core::Vec3::Zero();  // log(R_truthᵀ R_estimate), body axes
  core::Vec3 noise_rad = core::Vec3::Zero();  // log(Mᵀ E): the error without the bias
  core::Vec3 truth_sigma_rad = core::Vec3::Zero();
};

// RMS, 95th percentile and max of a magnitude over the compared samples.
struct ErrorStats {
  double rms = 0.0, p95 = 0.0, max = 0.0;
};

struct CompareResult {
  std::vector<SampleError> samples;  // one per estimate sample, in order
  std::size_t compared = 0, outside = 0, gap = 0;
  double gap_threshold_s = 0.0;
  double truth_interval_s = 0.0;  // median truth frame interval
  double offset_s = 0.0;
  bool offset_estimated = false;
  double offset_sigma_s = 0.0;  // valid when offset_estimated
  // The offset scan (estimate_offset): τ and J(τ) in rad², the coarse scan (on at most
  // kCoarseScanSamples samples) and the fine one (every sample compared near its minimum).
  std::vector<double> scan_offset_s, scan_cost;
  std::vector<double> fine_offset_s, fine_cost;

  core::Vec3 bias_rad = core::Vec3::Zero();    // log M, body axes
  double bias_angle = 0.0;                     // |log M|
  core::Vec3 bias_axis = core::Vec3::UnitX();  // log M / |log M| (x when there is no bias)
  ErrorStats angle;                            // of |e|, radians
  ErrorStats axis[3];                          // of |e_x|, |e_y|, |e_z|
  double noise_rms = 0.0;                      // RMS |r|
  core::Vec3 noise_rms_axis = core::Vec3::Zero();
  double truth_sigma_rms = 0.0;  // RMS over samples of |σ_truth| (root sum of squares)
  core::Vec3 truth_sigma_rms_axis = core::Vec3::Zero();
};

// truth: strictly increasing times (compareAttitude drops later rows with a repeated
// time); estimate: strictly increasing times. False with a message when no estimate
// sample falls within the truth's coverage.
[[nodiscard]] bool compareAttitude(const std::vector<TruthSample>& truth,
                                   const std::vector<EstimateSample>& estimate,
                                   const CompareOptions& options, CompareResult& result,
                                   std::string& error);

// The truth at time t: slerp of the bracketing rows. kOutside / kGap as described above.
[[nodiscard]] SampleFlag interpolateTruth(const std::vector<TruthSample>& truth, double t,
                                          double gap_threshold_s, core::Quat& q,
                                          core::Vec3& sigma_rad);

// The Karcher (geodesic L2) mean of rotations given as rotation matrices, by the
// fixed-point iteration M ← M exp(mean log(Mᵀ R)) (Buss & Fillmore, "Spherical averages",
// ACM TOG 2001). Returns log of the mean.
[[nodiscard]] core::Vec3 meanRotation(const std::vector<core::Mat3>& rotations);

// The rotation of a 3-axis Euler sequence ("321", "313", ...): R = R_a(c3)·R_b(c2)·R_c(c1)
// for sequence "abc" and angles c1, c2, c3 in the order of the columns (321 with
// roll, pitch, yaw gives R_IB = Rz(yaw) Ry(pitch) Rx(roll), DESIGN.md). False for a
// sequence that is not three axes 1..3 with neighbours different.
[[nodiscard]] bool validEulerSequence(const std::string& sequence);
[[nodiscard]] core::Mat3 rotationFromEulerSequence(const std::string& sequence,
                                                   const core::Vec3& angles_rad);

}  // namespace tagtruth::firmware
