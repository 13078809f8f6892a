// Smoothed truth for post-processing (`tagtruth replay DIR --smooth`; README.md "Smoothed
// truth"): every frame of a run is kept, then the whole run is smoothed.
//
// 1. The loop's forward filter runs as usual; RunRecorder keeps each frame's sample (the
//    forward estimate, the measurement and its covariance).
// 2. Post-processing knows the whole run: when the loop learnt the pivot and it never
//    moved, the recording is processed again with that pivot held as given from the first
//    frame (wholeRunPivot), and the second pass's frames are the ones smoothed. The
//    forward columns stay those of the first pass, the loop's own.
// 3. smoothRun() runs the same filter again over the recorded measurements, collecting
//    its EkfStepRecords, and smooths them (core/rts_smoother.hpp).
// 4. Outlier decisions are revisited against the smoothed estimate: a rejected
//    measurement whose residual to the smoothed attitude passes the gate (with S = R + Ps)
//    is taken back, an accepted one that fails it is rejected, and steps 3-4 run once
//    more with those decisions forced.
// The replay smoother allocates once per run (the records); the live loop never calls it.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "loop/pipeline.hpp"
#include "tagtruth/core/estimation/attitude_ekf.hpp"
#include "tagtruth/core/estimation/attitude_sample.hpp"

namespace tagtruth::firmware {

struct RecordedFrame {
  std::string name;  // image file name (replay), empty live
  double t_s = 0.0;
  double utc_s = 0.0;  // the frame's own Unix time (replay: timestamps.csv's utc_s), else NaN
  core::AttitudeSample sample;
  // With the pivot prior used: the rotation from the image-only pose to the measured one
  // (BodyPoseResult::R_CB_image to R_CB), log(R_CB R_CB_image^T) in C (rad), and the
  // measured R_CB. A wrong pivot turns every measurement alike, so their mean over the run
  // shows it (smoothRun's prior disagreement).
  bool prior_vs_image = false;
  core::Vec3 prior_rotation_C = core::Vec3::Zero();
  core::Mat3 R_CB = core::Mat3::Identity();
};

// Keeps every processed frame (a FrameObserver of the loop).
class RunRecorder : public FrameObserver {
 public:
  void reserve(std::size_t frames) { frames_.reserve(frames); }
  void onFrame(const hal::Frame& frame, const core::DetectionSet& detections,
               const core::BodyPoseResult& pose, const core::AttitudeSample& sample) override;
  [[nodiscard]] const std::vector<RecordedFrame>& frames() const { return frames_; }

 private:
  std::vector<RecordedFrame> frames_;
};

// The smoothed estimate of one frame, in the CSV's terms.
struct SmoothedEstimate {
  bool valid = false;
  core::Euler321 attitude;
  core::Vec3 body_rates = core::Vec3::Zero();
  core::Vec3 sigma_attitude = core::Vec3::Zero();    // rad
  core::Vec3 sigma_body_rates = core::Vec3::Zero();  // rad/s
  core::Mat3 attitude_covariance = core::Mat3::Zero();
  bool outlier = false;  // the measurement was left out of the smoothed estimate
  // The fraction of the measurement's R the smoothed estimate shares with it, in its
  // attitude_covariance (learnt from the smoothed residuals; the filter's is its own).
  double carried_fraction = 0.0;
};

struct SmoothingStats {
  std::uint64_t measurements = 0;
  std::uint64_t forward_outliers = 0;   // rejected by the first pass
  std::uint64_t taken_back = 0;         // rejected forward, accepted against the smoothed
  std::uint64_t newly_rejected = 0;     // accepted forward, rejected against the smoothed
  std::uint64_t smoothed_outliers = 0;  // rejected in the final pass
  std::uint64_t smoothed_frames = 0;    // frames with a smoothed estimate
  double mean_carried_fraction = 0.0;   // SmoothedEstimate::carried_fraction over them
  // The scale the correlated twins gave the carried fractions, and the lag-one correlation
  // of the twin that matched the run (NaN: none matched; the scale is then 1).
  double carried_scale = 1.0;
  double twin_correlation = std::numeric_limits<double>::quiet_NaN();
  // The prior disagreement (docs/filter.md "Smoothed truth"): over the frames whose pose
  // used the pivot prior, the mean rotation from the image-only poses to the measured ones
  // (in C, rad), its sigma from batch means (rad, per axis), the mean's T^2 against their
  // covariance, and the largest rotation it adds to the smoothed sigma (rad: the root of
  // the largest eigenvalue of the mean's square less its covariance, 0 when none is above).
  std::uint64_t prior_frames = 0;  // 0: too few such frames to tell; nothing added
  core::Vec3 prior_rotation_mean_C = core::Vec3::Zero();
  core::Vec3 prior_rotation_sigma_C = core::Vec3::Zero();
  double prior_t2 = 0.0;
  double prior_added_rad = 0.0;
  // What the smoothed attitude sigma is made of, per Euler angle (rad): the root mean
  // square over the smoothed frames of each part's standard deviation. Their squares add up
  // to the mean of sigma^2 (the parts are added as covariances).
  struct SigmaBudget {
    core::Vec3 smoothing = core::Vec3::Zero();  // the smoother's own P (white errors)
    core::Vec3 pivot = core::Vec3::Zero();      // the pivot prior's own error (systematic)
    core::Vec3 carried = core::Vec3::Zero();    // the error the averaged frames share
    core::Vec3 prior = core::Vec3::Zero();      // the prior disagreement
  } budget;
};

// The pivot a second pass over the same recording may hold as given (README.md "Smoothed
// truth"): the one the first pass learnt, over the whole run, with its covariance. Only
// when it was learnt (not given), is locked at the end and never moved during the run:
// then it held for every frame, also those before it locked, which the first pass could
// only solve from the image alone. False otherwise (held untouched).
[[nodiscard]] bool wholeRunPivot(const core::PivotEstimator& pivot, PivotConfig& held);

struct SmoothingOptions {
  // The smoothed sigma counts the error the frames it averages share (its own fraction,
  // learnt from the smoothed residuals), as the loop's does when
  // Pipeline::carriedErrorEnabled().
  bool carried_error = true;
  // The carried fractions scaled by what twins of the run with correlated errors show
  // (docs/filter.md "Smoothed truth"); false: the white twin's deficit whole.
  bool correlated_twins = true;
  // The smoothed sigma counts the rotation by which the pivot prior's measurements differ
  // on average from the image-only poses beyond its own scatter: a wrong pivot turns every
  // measurement alike, which no averaging removes and the pivot's covariance may not cover.
  bool prior_disagreement = true;
};

// Smooths a recorded run with the filter configuration the loop used. One entry per frame.
[[nodiscard]] std::vector<SmoothedEstimate> smoothRun(const std::vector<RecordedFrame>& frames,
                                                      const core::EkfConfig& filter,
                                                      SmoothingStats& stats,
                                                      SmoothingOptions options = {});

}  // namespace tagtruth::firmware
