// The real-time loop (DESIGN.md "Shape"): one composition at start-up, then per frame
//   acquire -> detect -> body pose -> R_IB = R_IC R_CB -> EKF -> AttitudeSample
//   -> CSV row -> outputs -> observers -> release.
//
// Everything is allocated in create(): the camera (built by camera_factory), the
// detector, the BodyPoseSolver, the AttitudeEkf, the CSV log and the outputs. step()
// allocates nothing itself; the AprilTag library allocates inside detect (its detection
// list, quads, decimated image) and frees it again the same frame.
// tests/alloc/test_loop_alloc.cpp proves both.
//
// The loop never queues frames: it holds one lent frame at a time, and a camera that
// produces faster than the loop consumes lends its newest frame (the sim camera in real
// time, V4L2's driver queue). Sequence gaps are counted as drops.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "calibration/calibration_resolve.hpp"
#include "config/config.hpp"
#include "detection/detector.hpp"
#include "detection/tag_tracker.hpp"
#include "logging/csv_log_writer.hpp"
#include "outputs/output_links.hpp"
#include "smoothing/fixed_lag_smoother.hpp"
#include "tagtruth/core/estimation/attitude_ekf.hpp"
#include "tagtruth/core/estimation/attitude_sample.hpp"
#include "tagtruth/core/estimation/carried_error.hpp"
#include "tagtruth/core/estimation/multi_model_ekf.hpp"
#include "tagtruth/core/estimation/pivot_estimator.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/realtime/latency_histogram.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/core/vision/tag_detection.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"
#include "tagtruth/hal/camera.hpp"
#include "tagtruth/hal/clock.hpp"
#include "timebase/wall_clock_mapping.hpp"

namespace tagtruth::firmware {

class OutputSet;

// Something that looks at every processed frame while it is still lent (live view,
// recorder). Called on the loop thread: must neither block nor allocate.
class FrameObserver {
 public:
  virtual ~FrameObserver() = default;
  virtual void onFrame(const hal::Frame& frame, const core::DetectionSet& detections,
                       const core::BodyPoseResult& pose, const core::AttitudeSample& sample) = 0;
};

// Where the calibration, the intrinsics and the camera came from.
// Where the pivot the loop starts with came from: none (learnt from the poses), [pivot]
// body_m and camera_m, or the calibration store (calibration/stored_pivot.hpp).
enum class PivotOrigin : std::uint8_t { kLearnt, kConfig, kStore };
[[nodiscard]] const char* pivotOriginName(PivotOrigin origin);

struct RunDescription {
  ResolvedCalibration calibration;
  PivotOrigin pivot_origin = PivotOrigin::kLearnt;
  std::string intrinsics_origin;
  std::string camera;  // makeCamera's description (app/system.hpp)
};

// What the loop is built from. The commands fill it from the Config (makePipelineParts,
// app/system.hpp);
// tests may fill it directly.
struct PipelineParts {
  std::unique_ptr<hal::Camera> camera;
  core::CameraIntrinsics intrinsics;
  core::TagLayout layout;
  core::Mat3 R_IC = core::Mat3::Identity();
  bool calibrated = true;  // false: camera frame (R_IC = I), tower-limit check off
  DetectorConfig detector;
  core::EkfConfig filter;
  MeasurementNoiseConfig measurement_noise;
  std::vector<OutputConfig> outputs;
  // Where the outputs' links come from: the platform's (the composition root sets it);
  // nullptr: no links, so any [[outputs]] entry is refused.
  OutputLinks* output_links = nullptr;
  std::string csv_path;  // empty: no CSV
  int lag_frames = 0;    // [filter] lag_frames: the CSV's fixed-lag smoothed columns
  // [camera] time_offset_s (added to every frame's time) and readout_s (rolling-shutter
  // correction of the corners, core/rolling_shutter.hpp; 0: off).
  double time_offset_s = 0.0;
  double readout_s = 0.0;
  PivotConfig pivot;  // [pivot]
  // With a given pivot (pivot.body_m, camera_m): learn the pivot from the poses beside it
  // and use this run's own once it is tighter (the trace of the body translation's
  // covariance it implies at the current attitude, core::pivotResidualCovariance). Set for
  // the pivot the calibration store keeps (calibration/stored_pivot.hpp), which a run that
  // sees more of the testbed's attitudes than the run that learnt it can better.
  bool learn_beside_given_pivot = false;
  // The camera stamps frames on the loop's monotonic clock (V4L2, libcamera, the simulator
  // in real time): utc_s then comes from the run's WallClockMapping. Otherwise (replay,
  // the simulator's own time) only a frame's own utc_ns gives one.
  bool capture_on_loop_clock = false;
  // What makePipelineParts chose, for the run metadata (run_metadata.hpp); create()
  // does not use it.
  RunDescription description;
};

// What the reported attitude sigma is made of over a run, per Euler angle (rad): the RMS,
// over the frames with an estimate, of each part's standard deviation. Their squares add
// up to the mean of sigma^2 (the parts are added as covariances).
struct SigmaBudget {
  std::uint64_t frames = 0;
  core::Vec3 filter = core::Vec3::Zero();   // the filter's own P
  core::Vec3 pivot = core::Vec3::Zero();    // the pivot prior's own error (systematic)
  core::Vec3 carried = core::Vec3::Zero();  // the error carried from frame to frame
};

struct PipelineStats {
  std::uint64_t frames = 0;       // frames processed
  std::uint64_t measured = 0;     // frames that gave a body pose
  std::uint64_t used = 0;         // measurements the filter took
  std::uint64_t outliers = 0;     // measurements the gate rejected
  std::uint64_t no_tags = 0;      // frames without a known tag (or no pose)
  std::uint64_t skipped = 0;      // bad input items the camera skipped (kSkipped)
  std::uint64_t dropped = 0;      // sequence gaps: frames lost before the loop saw them
  std::uint64_t timeouts = 0;     // acquire() timed out
  std::uint64_t device_lost = 0;  // kDeviceLost results
  std::uint64_t stale = 0;        // frames whose time did not advance (filter ignored them)
  std::uint64_t pivot_prior = 0;  // poses solved with the pivot prior
};

enum class StepResult { kFrame, kSkipped, kTimeout, kEndOfStream, kDeviceLost, kError };

// Where a frame's time goes (docs/board.md, latency). capture: the frame's age when acquire()
// hands it over (loop clock minus the frame's capture timestamp: driver queue, capture
// thread hand-over, rendering); detect: the AprilTag detector; pose: body pose and R_IB;
// filter: the EKF step; send: CSV row, outputs and observers; total: capture timestamp
// to the end of send. capture and total need the camera's timestamps on the loop's
// monotonic clock (V4L2, libcamera, the real-time simulator); frames from a source with
// its own time base (the simulator not in real time, replay) are left out of those two.
enum class LatencyStage { kCapture = 0, kDetect, kPose, kFilter, kSend, kTotal };
inline constexpr int kLatencyStageCount = 6;
[[nodiscard]] const char* latencyStageName(LatencyStage stage);

// One fixed-size histogram per stage (core::LatencyHistogram: no heap, O(1) a sample).
struct StageLatency {
  std::array<core::LatencyHistogram, kLatencyStageCount> histograms{};

  [[nodiscard]] const core::LatencyHistogram& operator[](LatencyStage stage) const {
    return histograms[static_cast<std::size_t>(stage)];
  }
  [[nodiscard]] core::LatencyHistogram& operator[](LatencyStage stage) {
    return histograms[static_cast<std::size_t>(stage)];
  }
  void reset() {
    for (core::LatencyHistogram& h : histograms) h.reset();
  }
};

// Told about every step run() makes, on the loop thread, right after it (whatever the
// result): the systemd watchdog is fed from here only while the loop is healthy. Must
// neither block nor allocate.
class LoopListener {
 public:
  virtual ~LoopListener() = default;
  virtual void onStep(StepResult result, std::int64_t now_ns) = 0;
};

// Test seam: called right before and after every call into the AprilTag library, on the
// thread that makes it (the tracking detector's regions run on several), so the
// allocation test can tell the library's allocations from the loop's.
struct StageHooks {
  void (*before_detect)(void* context) = nullptr;
  void (*after_detect)(void* context) = nullptr;
  void* context = nullptr;
};

class Pipeline {
 public:
  // Starts nothing yet; builds and sizes everything. nullptr with a message on failure.
  [[nodiscard]] static std::unique_ptr<Pipeline> create(PipelineParts parts,
                                                        const hal::Clock& clock,
                                                        std::string& error);
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  [[nodiscard]] bool start(std::string& error);
  void stop();

  // One acquire ... release. kFrame: a frame went through (lastSample() is its output).
  StepResult step(int timeout_ms = 1000);

  // Loops until end of stream, an error, max_frames processed (0: no limit) or *stop
  // becomes true. Every readout_period_s (0: never) prints one line of attitude, rates and
  // sigma to readout. Returns false on a camera error (message in error).
  bool run(const std::atomic<bool>* stop_flag, std::uint64_t max_frames, std::FILE* readout,
           double readout_period_s, std::string& error);

  void addObserver(FrameObserver* observer) { observers_.push_back(observer); }
  // nullptr: none. Borrowed; must outlive run().
  void setLoopListener(LoopListener* listener) { listener_ = listener; }
  // run() prints printLatency() to its readout stream every `seconds` (default 10;
  // 0: never). The caller prints it once more at exit if it wants the final figures.
  void setLatencyReportPeriod(double seconds) { latency_period_s_ = seconds; }
  void setHooks(const StageHooks& hooks);

  [[nodiscard]] const PipelineStats& stats() const { return stats_; }
  // Per-stage latency of every frame processed since create().
  [[nodiscard]] const StageLatency& latency() const { return latency_; }
  [[nodiscard]] const core::AttitudeSample& lastSample() const { return sample_; }
  [[nodiscard]] const core::BodyPoseResult& lastPose() const { return pose_; }
  [[nodiscard]] const core::DetectionSet& lastDetections() const { return detections_; }
  [[nodiscard]] const core::EkfStepResult& lastEkfStep() const { return ekf_step_; }
  [[nodiscard]] const char* lastFrameName() const { return frame_name_; }
  [[nodiscard]] hal::Camera& camera() { return *camera_; }
  [[nodiscard]] const core::MultiModelEkf& ekf() const { return ekf_; }
  // The error carried from frame to frame is in the reported sigma ([filter] carried_error
  // with the pose fit's noise).
  [[nodiscard]] bool carriedErrorEnabled() const { return carried_enabled_; }
  [[nodiscard]] CsvLog& csv() { return csv_; }
  [[nodiscard]] OutputSet* outputs() { return outputs_.get(); }
  [[nodiscard]] const TagTracker& tracker() const { return *tracker_; }
  // The tags' size assessment (decimation, "too small" warning), "" before the first pose.
  [[nodiscard]] const char* tagSizeText() const { return advice_text_; }
  [[nodiscard]] bool calibrated() const { return calibrated_; }
  [[nodiscard]] const core::PivotEstimator& pivot() const { return pivot_; }
  // The corner noise by mode, pooled over recent frames ([filter] corner_modes).
  [[nodiscard]] const core::CornerModePool& cornerModes() const { return corner_modes_; }
  // The pivot learnt beside a given one (PipelineParts::learn_beside_given_pivot) until it
  // is swapped in.
  [[nodiscard]] const core::PivotEstimator& pivotLearntBeside() const { return pivot_beside_; }
  // The loop clock's mapping to UTC, started by start() (timebase/wall_clock_mapping.hpp).
  [[nodiscard]] const WallClockMapping& wallClock() const { return wall_clock_; }
  [[nodiscard]] bool captureOnLoopClock() const { return capture_on_loop_clock_; }
  // Unix seconds of the last frame, NaN when its source gives none.
  [[nodiscard]] double lastUtcSeconds() const { return last_utc_s_; }
  // Where pivot events (learnt, moved) are written; stderr by default, nullptr: nowhere.
  void setLog(std::FILE* log) { log_ = log; }

  // One line on the air bearing's pivot: off, learning, locked or moved, with p_B, p_C
  // and their sigma when fitted, and how many frames used the prior.
  void printPivot(std::FILE* out) const;
  // One line on the error carried from frame to frame ([filter] carried_error): the
  // filter's recent mean NIS and the fraction of R in the reported sigma. Nothing when off.
  void printCarried(std::FILE* out) const;
  // The reported attitude sigma's parts over the frames processed so far.
  [[nodiscard]] SigmaBudget sigmaBudget() const;
  // One line of sigmaBudget() in degrees; nothing before the first estimate.
  void printSigmaBudget(std::FILE* out) const;
  // Writes one read-out line for the last sample.
  void printReadout(std::FILE* out) const;
  // Writes one line per stage, in LatencyStage order, in milliseconds:
  //   "latency detect   n 300  p50 12.345  p99 20.100  max 25.000 ms"
  void printLatency(std::FILE* out) const;

 private:
  Pipeline(const core::EkfConfig& filter, const core::BodyPoseOptions& pose);
  void processFrame(const hal::Frame& frame, std::int64_t acquired_ns);
  // This frame's measurement covariance from the pose fit (MeasurementNoiseConfig), in
  // the Euler angles through M (core::eulerFromBodyMatrix of the measured attitude); false: the
  // filter's fixed meas_sigma applies. Updates the pooled corner noise.
  [[nodiscard]] bool measurementNoise(const core::Mat3& M, core::Mat3& R);
  // Forgetting factor of the pooled corner-noise estimate, per frame.
  static constexpr double kCornerPoolForgetting = 0.97;
  // Moves the corners to the frame's time (rolling shutter); returns the set to solve on.
  [[nodiscard]] const core::DetectionSet& rollingShutterCorrected(const core::Mat3* predicted_R_CB);
  void reportPivot(core::PivotEvent event, double t_s);
  // PipelineParts::learn_beside_given_pivot, once per frame after pivot_ saw the pose.
  void learnBesideGivenPivot(double t_s);

  const hal::Clock* clock_ = nullptr;
  std::unique_ptr<hal::Camera> camera_;
  core::CameraIntrinsics K_;
  core::TagLayout layout_;
  core::Mat3 R_IC_ = core::Mat3::Identity();
  bool calibrated_ = true;
  std::unique_ptr<TagTracker> tracker_;
  std::uint32_t advice_reported_ = 0;  // tracker_->adviceVersion() last printed
  char advice_text_[512] = "";         // describeTagSize() of it
  core::BodyPoseSolver solver_;
  core::MultiModelEkf ekf_;
  MeasurementNoiseConfig measurement_noise_;
  core::CornerNoiseModel corner_noise_;  // each tag class's noise (per_tag)
  double corner_rss_pool_ = 0.0;         // pooled sum of squared corner residuals, px^2
  double corner_dof_pool_ = 0.0;         // and its degrees of freedom
  core::CornerModePool corner_modes_{kCornerPoolForgetting};  // corner_modes
  // The latest measurement's systematic part (AttitudeSample::systematic_covariance).
  core::Mat3 systematic_ = core::Mat3::Zero();
  // The error carried from frame to frame ([filter] carried_error), learnt from the
  // filter's NIS, and the latest measurement's R it applies to.
  bool carried_enabled_ = false;  // carriedErrorEnabled()
  core::CarriedErrorEstimator carried_;
  core::Mat3 carried_R_ = core::Mat3::Zero();
  // Sums over the frames with an estimate of the reported sigma's parts' variances
  // (sigmaBudget()).
  SigmaBudget budget_sum_;
  CsvLog csv_;
  // Fixed-lag smoothing of the CSV rows: rows wait lag_frames frames in this ring.
  struct PendingRow {
    char name[256] = "";
    bool has_name = false;
    double t_s = 0.0;
    double utc_s = 0.0;
    core::AttitudeSample sample;
    CsvDetectionColumns detection;
  };
  void writeOldestPendingRow();
  FixedLagSmoother lag_smoother_;
  std::vector<PendingRow> pending_rows_;
  int pending_head_ = 0;
  std::unique_ptr<OutputSet> outputs_;
  std::vector<FrameObserver*> observers_;
  StageHooks hooks_;
  LoopListener* listener_ = nullptr;
  double latency_period_s_ = 10.0;
  StageLatency latency_;

  core::DetectionSet detections_;
  core::DetectionSet corrected_;  // detections_ moved to the frame's time (readout_s > 0)
  double time_offset_s_ = 0.0;
  std::int64_t time_offset_ns_ = 0;  // the same, for the samples' mid-exposure time
  double readout_s_ = 0.0;
  bool capture_on_loop_clock_ = false;
  WallClockMapping wall_clock_;
  double last_utc_s_ = 0.0;
  // The frame's Unix time plus time_offset_s (frame.utc_ns, else the mapping when on the
  // loop clock; NaN when neither); sets sample_.capture_utc_ns. Follows the mapping.
  [[nodiscard]] double frameUtcSeconds(const hal::Frame& frame);
  bool pivot_enabled_ = true;
  core::PivotEstimator pivot_;
  // PipelineParts::learn_beside_given_pivot: learns while pivot_ holds the given pivot;
  // swapped in (no allocation) once tighter.
  bool learning_beside_given_ = false;
  core::PivotEstimator pivot_beside_;
  std::FILE* log_ = stderr;
  bool have_last_t_CB_ = false;
  core::Vec3 last_t_CB_ = core::Vec3::Zero();
  core::BodyPoseResult pose_;
  core::EkfStepResult ekf_step_;
  core::AttitudeSample sample_;
  char frame_name_[256] = "";
  PipelineStats stats_;
  bool have_sequence_ = false;
  std::uint64_t last_sequence_ = 0;
  bool started_ = false;
};

}  // namespace tagtruth::firmware
