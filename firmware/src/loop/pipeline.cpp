#include "loop/pipeline.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "calibration/calibration_resolve.hpp"
#include "outputs/output_set.hpp"
#include "tagtruth/core/estimation/rigid_body_model.hpp"
#include "tagtruth/core/geometry/rolling_shutter.hpp"

namespace tagtruth::firmware {

namespace {
// A capture timestamp older than this (or in the future) is not on the loop's clock: the
// frame comes from a source with its own time base (see LatencyStage).
constexpr std::int64_t kMaxPlausibleFrameAgeNs = 10'000'000'000LL;
// Attitude uncertainty assumed for the previous frame's pose used as the tracker's
// prediction while the filter initialises: a frame's motion at the testbed's fastest
// slews (about 60 deg/s at 30 fps) is 2 deg.
constexpr double kUninitialisedSigmaDeg = 2.0;

// What a pipeline built without the platform's links answers for an [[outputs]] entry.
class NoOutputLinks final : public OutputLinks {
 public:
  UdpOutputLink createUdp(const OutputConfig&, std::string_view, int, std::string& error) override {
    error = "no network links in this build of the loop";
    return {};
  }
  std::unique_ptr<hal::SerialLink> createSerial(const OutputConfig&, std::size_t,
                                                std::string& error) override {
    error = "no serial links in this build of the loop";
    return nullptr;
  }
};
}  // namespace

const char* pivotOriginName(PivotOrigin origin) {
  switch (origin) {
    case PivotOrigin::kLearnt:
      return "learnt";
    case PivotOrigin::kConfig:
      return "config";
    case PivotOrigin::kStore:
      return "store";
  }
  return "learnt";
}

const char* latencyStageName(LatencyStage stage) {
  switch (stage) {
    case LatencyStage::kCapture:
      return "capture";
    case LatencyStage::kDetect:
      return "detect";
    case LatencyStage::kPose:
      return "pose";
    case LatencyStage::kFilter:
      return "filter";
    case LatencyStage::kSend:
      return "send";
    case LatencyStage::kTotal:
      return "total";
  }
  return "?";
}

Pipeline::Pipeline(const core::EkfConfig& filter, const core::BodyPoseOptions& pose)
    : solver_(pose), ekf_(filter) {}

void Pipeline::setHooks(const StageHooks& hooks) {
  hooks_ = hooks;
  LibraryHooks library;
  library.before = hooks.before_detect;
  library.after = hooks.after_detect;
  library.context = hooks.context;
  tracker_->setHooks(library);
}

Pipeline::~Pipeline() {
  stop();
}

std::unique_ptr<Pipeline> Pipeline::create(PipelineParts parts, const hal::Clock& clock,
                                           std::string& error) {
  if (!parts.camera) {
    error = "no camera";
    return nullptr;
  }
  if (parts.layout.empty()) {
    error = "no tags in the layout";
    return nullptr;
  }
  core::EkfConfig filter = parts.filter;
  // In the camera frame the tower's roll/pitch limits (which are about I) mean nothing.
  if (!parts.calibrated) filter.tower_limit_rad = core::deg2rad(89.0);
  core::BodyPoseOptions pose;
  pose.max_view_rad =
      parts.detector.max_view_deg < 90.0 ? core::deg2rad(parts.detector.max_view_deg) : 0.0;
  pose.min_width_px = parts.detector.min_width_px;
  std::unique_ptr<Pipeline> p(new Pipeline(filter, pose));
  p->clock_ = &clock;
  p->camera_ = std::move(parts.camera);
  p->K_ = parts.intrinsics;
  p->layout_ = parts.layout;
  p->R_IC_ = parts.R_IC;
  p->calibrated_ = parts.calibrated;
  p->measurement_noise_ = parts.measurement_noise;
  p->carried_enabled_ =
      parts.measurement_noise.from_pose_fit && parts.measurement_noise.carried_error;
  // Corners weighed by their tag's learnt noise, unless one fixed figure is configured.
  if (parts.measurement_noise.from_pose_fit && parts.measurement_noise.per_tag &&
      !(parts.measurement_noise.corner_sigma_px > 0.0)) {
    core::CornerNoiseOptions noise;
    noise.edge_bias = parts.measurement_noise.edge_bias;
    p->corner_noise_ = core::CornerNoiseModel(noise);
    p->solver_.setNoiseModel(&p->corner_noise_);
  }
  p->time_offset_s_ = parts.time_offset_s;
  p->time_offset_ns_ = std::llround(parts.time_offset_s * 1e9);
  p->readout_s_ = parts.readout_s;
  p->capture_on_loop_clock_ = parts.capture_on_loop_clock;
  // Taken now so that the outputs and the CSV share it from the first frame; start()
  // takes it again.
  p->wall_clock_.start(clock);
  p->pivot_enabled_ = parts.pivot.enabled;
  core::PivotEstimatorConfig pc;
  pc.lock_sigma_m = parts.pivot.lock_sigma_m;
  pc.moved_frames = parts.pivot.moved_frames;
  p->pivot_ = core::PivotEstimator(pc);
  if (parts.pivot.enabled && parts.pivot.body_m && parts.pivot.camera_m) {
    const double v = parts.pivot.sigma_m * parts.pivot.sigma_m;
    const core::PoseCovariance cov =
        parts.pivot.covariance.isZero() ? core::PoseCovariance(v * core::PoseCovariance::Identity())
                                        : parts.pivot.covariance;
    p->pivot_.setKnown(*parts.pivot.body_m, *parts.pivot.camera_m, cov);
    p->learning_beside_given_ = parts.learn_beside_given_pivot;
    if (p->learning_beside_given_) p->pivot_beside_ = core::PivotEstimator(pc);
  }
  if (!TagDetector::checkImageSize(parts.detector, parts.intrinsics.width, parts.intrinsics.height,
                                   error))
    return nullptr;
  p->tracker_ = TagTracker::create(parts.detector, parts.intrinsics, parts.layout, error);
  if (!p->tracker_) return nullptr;
  if (parts.lag_frames > 0) {
    p->lag_smoother_.configure(parts.lag_frames);
    p->pending_rows_.assign(static_cast<std::size_t>(p->lag_smoother_.lag() + 1), PendingRow{});
  }
  if (!parts.csv_path.empty() && !p->csv_.open(parts.csv_path, error, parts.lag_frames > 0))
    return nullptr;
  // The links come from the composition root (app/output_links.hpp); a pipeline built
  // without them (tests, replay tools) can have no [[outputs]].
  NoOutputLinks no_links;
  OutputLinks& links = parts.output_links != nullptr ? *parts.output_links : no_links;
  p->outputs_ = std::make_unique<OutputSet>();
  if (!p->outputs_->open(parts.outputs, links, clock, error, &p->wall_clock_)) return nullptr;
  p->observers_.reserve(8);
  return p;
}

bool Pipeline::start(std::string& error) {
  if (started_) return true;
  const hal::Status s = camera_->start();
  if (s != hal::Status::kOk) {
    const char* detail = camera_->lastError();
    error = std::string("camera start failed: ") + hal::statusName(s) +
            (detail != nullptr && detail[0] != '\0' ? std::string(": ") + detail : "");
    return false;
  }
  started_ = true;
  wall_clock_.start(*clock_);
  return true;
}

double Pipeline::frameUtcSeconds(const hal::Frame& frame) {
  // Every step the metadata records is printed; a clock that keeps stepping (one whose
  // realtime runs at another rate than its monotonic, as in some virtual machines) gets one
  // more line, not one a second for the rest of the run.
  if (wall_clock_.follow(*clock_) && log_ != nullptr) {
    const ClockStep& st = wall_clock_.lastStep();
    if (wall_clock_.stepCount() <= WallClockMapping::kMaxRecordedSteps)
      std::fprintf(log_,
                   "tagtruth: warning: the realtime clock stepped by %+.6f s at t_s %.6f; not "
                   "applied: utc_s keeps the run's start mapping (recorded in the run metadata)\n",
                   static_cast<double>(st.step_ns) * 1e-9,
                   static_cast<double>(st.monotonic_ns) * 1e-9);
    else if (wall_clock_.stepCount() == WallClockMapping::kMaxRecordedSteps + 1)
      std::fprintf(log_,
                   "tagtruth: warning: the realtime clock keeps stepping (%zu steps by t_s %.6f); "
                   "further steps are counted in the run metadata (clock.steps_seen), not "
                   "printed\n",
                   wall_clock_.stepCount(), static_cast<double>(st.monotonic_ns) * 1e-9);
  }
  sample_.capture_utc_ns = frame.utc_ns != 0        ? frame.utc_ns
                           : capture_on_loop_clock_ ? frame.capture_time_ns + wall_clock_.offsetNs()
                                                    : 0;
  if (sample_.capture_utc_ns == 0) return std::numeric_limits<double>::quiet_NaN();
  return static_cast<double>(sample_.capture_utc_ns) * 1e-9 + time_offset_s_;
}

void Pipeline::stop() {
  if (started_) camera_->stop();
  started_ = false;
  // The rows still waiting for their lag, smoothed with what there is.
  while (lag_smoother_.size() > 0) writeOldestPendingRow();
  csv_.flush();
}

void Pipeline::writeOldestPendingRow() {
  const core::SmoothedState st = lag_smoother_.oldest();
  PendingRow& row = pending_rows_[static_cast<std::size_t>(pending_head_)];
  SmoothedColumns c;
  c.valid = st.valid;
  if (st.valid) {
    c.attitude = core::Euler321::fromVector(st.x.segment<3>(core::ekf::kAngleIndex));
    c.body_rates = st.x.segment<3>(core::ekf::kRateIndex);
    c.sigma_attitude =
        core::reportedAttitudeCovariance(
            row.sample, st.P.block<3, 3>(core::ekf::kAngleIndex, core::ekf::kAngleIndex))
            .diagonal()
            .cwiseMax(0.0)
            .cwiseSqrt();
    c.sigma_body_rates =
        st.P.diagonal().segment<3>(core::ekf::kRateIndex).cwiseMax(0.0).cwiseSqrt();
  }
  c.outlier = (row.sample.flags & core::kFlagOutlierRejected) != 0;
  csv_.write(row.has_name ? row.name : nullptr, row.t_s, row.utc_s, row.sample, &c, &row.detection);
  lag_smoother_.pop();
  pending_head_ = (pending_head_ + 1) % static_cast<int>(pending_rows_.size());
}

StepResult Pipeline::step(int timeout_ms) {
  hal::Frame frame;
  const hal::Status s = camera_->acquire(frame, timeout_ms);
  switch (s) {
    case hal::Status::kOk:
      break;
    case hal::Status::kSkipped:
      ++stats_.skipped;
      return StepResult::kSkipped;
    case hal::Status::kTimeout:
    case hal::Status::kWouldBlock:
      ++stats_.timeouts;
      csv_.flushIfDue();  // rows already written reach the file even while frames stop
      return StepResult::kTimeout;
    case hal::Status::kEndOfStream:
      return StepResult::kEndOfStream;
    case hal::Status::kDeviceLost:
      ++stats_.device_lost;
      return StepResult::kDeviceLost;
    default:
      return StepResult::kError;
  }
  processFrame(frame, clock_->monotonicNs());
  camera_->release(frame);
  return StepResult::kFrame;
}

bool Pipeline::measurementNoise(const core::Mat3& M, core::Mat3& R) {
  if (!measurement_noise_.from_pose_fit || !pose_.has_covariance) return false;
  // Corner noise variance per coordinate: fixed by the configuration, or estimated from
  // the fits' residuals. One frame's residual has few degrees of freedom (a lone tag: 8
  // coordinates less 6 pose parameters = 2), so the sums of squares and the dof are
  // pooled over recent frames with a forgetting factor (about a second at 30 fps), which
  // still follows blur and lighting as they change.
  double variance_px2 = measurement_noise_.corner_sigma_px * measurement_noise_.corner_sigma_px;
  if (pose_.weighted) {
    // Weighed by tag (CornerNoiseModel): the covariance is per 1 px^2 of the model's
    // reference, which pools the image-only fits' residuals the same way.
    corner_noise_.update(pose_.tag_residuals.data(), pose_.tag_residual_count);
    corner_noise_.updateEdgeBias(pose_.edge_bias_px, pose_.edge_bias_projection,
                                 pose_.edge_bias_information);
    variance_px2 = corner_noise_.reference();
    if (!(variance_px2 > 0.0)) return false;
  } else {
    const int n = pose_.corners_used;
    if (n > 3) {
      const double rss = pose_.reprojection_rms_px * pose_.reprojection_rms_px * n;
      const double dof = 2.0 * n - 6.0;
      if (std::isfinite(rss)) {
        corner_rss_pool_ = kCornerPoolForgetting * corner_rss_pool_ + rss;
        corner_dof_pool_ = kCornerPoolForgetting * corner_dof_pool_ + dof;
      }
    }
    if (measurement_noise_.corner_modes && pose_.modes.valid && !(variance_px2 > 0.0)) {
      // A variance per kind of corner error (core/vision/corner_modes.hpp); a frame
      // without its modes falls back on the one variance below.
      corner_modes_.update(pose_.modes);
      core::Mat3 cov;
      if (corner_modes_.rotationCovariance(pose_.modes, cov)) {
        R.noalias() = M * cov * M.transpose();
        R = 0.5 * (R + R.transpose()).eval();
        return R.allFinite() && R.trace() > 0.0;
      }
    }
    if (!(variance_px2 > 0.0)) {
      if (!(corner_dof_pool_ > 0.0)) return false;
      variance_px2 = corner_rss_pool_ / corner_dof_pool_;
    }
  }
  R.noalias() = variance_px2 * (M * pose_.rotation_cov_per_px2 * M.transpose());
  R = 0.5 * (R + R.transpose()).eval();
  return R.allFinite() && R.trace() > 0.0;
}

const core::DetectionSet& Pipeline::rollingShutterCorrected(const core::Mat3* predicted_R_CB) {
  if (!(readout_s_ > 0.0) || predicted_R_CB == nullptr || detections_.count == 0)
    return detections_;
  // The body's position at the frame's time: on the pivot when it is known, else where
  // the last pose put it (it moves little between frames; the shift depends on it only
  // through the depth of the corners).
  core::Vec3 t_CB;
  core::Vec3 centre_B = core::Vec3::Zero();
  if (const core::PivotPrior* prior = pivot_enabled_ ? pivot_.prior() : nullptr) {
    centre_B = prior->p_B;
    t_CB = prior->p_C;
    t_CB.noalias() -= *predicted_R_CB * prior->p_B;
  } else if (have_last_t_CB_) {
    if (pivot_enabled_ && pivot_.fitted()) centre_B = pivot_.pivotInBody();
    t_CB = last_t_CB_;
  } else {
    return detections_;
  }
  corrected_.count = detections_.count;
  std::copy_n(detections_.items.begin(), detections_.count, corrected_.items.begin());
  (void)core::correctRollingShutter(K_, layout_, readout_s_, *predicted_R_CB, t_CB, centre_B,
                                    ekf_.bodyRates(), corrected_);
  return corrected_;
}

void Pipeline::reportPivot(core::PivotEvent event, double t_s) {
  if (event == core::PivotEvent::kNone || log_ == nullptr) return;
  const core::Vec3& b = pivot_.pivotInBody();
  const core::Vec3& c = pivot_.pivotInCamera();
  const core::Vec3 sb = pivot_.sigmaBody() * 1e3;
  const core::Vec3 sc = pivot_.sigmaCamera() * 1e3;
  if (event == core::PivotEvent::kLocked) {
    std::fprintf(log_,
                 "pivot: learnt at t %.2f s from %d frames: p_B [%.4f %.4f %.4f] m (sigma %.2f "
                 "%.2f %.2f mm), p_C [%.4f %.4f %.4f] m (sigma %.2f %.2f %.2f mm); prior on\n",
                 t_s, pivot_.framesInFit(), b.x(), b.y(), b.z(), sb.x(), sb.y(), sb.z(), c.x(),
                 c.y(), c.z(), sc.x(), sc.y(), sc.z());
  } else {
    std::fprintf(log_,
                 "pivot: MOVED at t %.2f s: the poses no longer turn about the learnt pivot "
                 "(camera moved or testbed bumped?); prior off, learning it again\n",
                 t_s);
  }
  std::fflush(log_);
}

void Pipeline::learnBesideGivenPivot(double t_s) {
  if (!pivot_.known()) {  // the given pivot moved: pivot_ learns it again itself
    learning_beside_given_ = false;
    return;
  }
  (void)pivot_beside_.addFrame(pose_);
  if (!pose_.ok || pivot_beside_.state() != core::PivotState::kLocked) return;
  // Tighter where it counts: the body's translation the pivot implies at this attitude
  // (a learnt pivot is loose along the yaw axis in p_B and p_C alike, which cancels there).
  const auto spread = [&](const core::PivotEstimator& e) {
    return core::pivotResidualCovariance(*e.prior(), pose_.R_CB).trace();
  };
  if (spread(pivot_beside_) >= spread(pivot_)) return;
  std::swap(pivot_, pivot_beside_);
  learning_beside_given_ = false;
  if (log_ == nullptr) return;
  const core::Vec3 sb = pivot_.sigmaBody() * 1e3, sc = pivot_.sigmaCamera() * 1e3;
  std::fprintf(log_,
               "pivot: at t %.2f s this run's own fit (%d frames; sigma p_B %.2f %.2f %.2f mm, "
               "p_C %.2f %.2f %.2f mm) is tighter than the given pivot: using it from now on\n",
               t_s, pivot_.framesInFit(), sb.x(), sb.y(), sb.z(), sc.x(), sc.y(), sc.z());
  std::fflush(log_);
}

void Pipeline::processFrame(const hal::Frame& frame, std::int64_t acquired_ns) {
  const std::int64_t age_ns = acquired_ns - frame.capture_time_ns;
  const bool on_loop_clock = age_ns >= 0 && age_ns <= kMaxPlausibleFrameAgeNs;
  if (on_loop_clock) latency_[LatencyStage::kCapture].record(age_ns);
  if (have_sequence_ && frame.sequence > last_sequence_ + 1)
    stats_.dropped += frame.sequence - last_sequence_ - 1;
  have_sequence_ = true;
  last_sequence_ = frame.sequence;
  ++stats_.frames;
  // The frame's time: its mid-exposure (the camera's stamp) plus the known constant offset.
  const double t_s = static_cast<double>(frame.capture_time_ns) * 1e-9 + time_offset_s_;
  const double utc_s = frameUtcSeconds(frame);
  last_utc_s_ = utc_s;

  // The filter's prediction at the capture time, R_CB = R_IC^T R_IB: where the tracking
  // detector looks for each tag, and what picks between mirror-ambiguous poses.
  core::Mat3 predicted_R_CB;
  const core::Mat3* prediction = nullptr;
  TrackingPrediction tracking;
  tracking.reinitialisations = ekf_.reinitialisationCount();
  if (ekf_.initialised()) {
    const core::Mat3 R_IB_pred = core::rotationFromEuler321(ekf_.predictAttitude(t_s));
    predicted_R_CB.noalias() = R_IC_.transpose() * R_IB_pred;
    prediction = &predicted_R_CB;
    tracking.valid = true;
    tracking.R_CB = predicted_R_CB;
    // The angle block of the covariance (indices 0..2 of the state): its trace bounds the
    // largest angle variance.
    const core::Mat3 P_angles = ekf_.covariance().topLeftCorner<3, 3>();
    tracking.sigma_rad = std::sqrt(std::max(0.0, P_angles.trace()));
  } else if (pose_.ok) {
    // The filter is (re)initialising: the previous frame's pose, held still, tells the
    // tracker where to look until the filter predicts (pose_ is still that frame's).
    tracking.valid = true;
    tracking.R_CB = pose_.R_CB;
    tracking.sigma_rad = core::deg2rad(kUninitialisedSigmaDeg);
  }
  const std::int64_t detect_start_ns = clock_->monotonicNs();
  tracker_->detect(frame, tracking, detections_);
  const std::int64_t pose_start_ns = clock_->monotonicNs();
  latency_[LatencyStage::kDetect].record(pose_start_ns - detect_start_ns);

  const core::PivotPrior* pivot_prior = pivot_enabled_ ? pivot_.prior() : nullptr;
  const bool have_pose =
      detections_.count > 0 && solver_.solve(K_, layout_, rollingShutterCorrected(prediction),
                                             prediction, pivot_prior, pose_);
  if (!have_pose) pose_.ok = false;
  tracker_->notePose(pose_);
  if (tracker_->adviceVersion() != advice_reported_) {
    // The tags' size decides the full-frame search's decimation and whether they can be
    // detected at all: say so when that changes (the first pose, a new distance).
    advice_reported_ = tracker_->adviceVersion();
    describeTagSize(tracker_->sizeAdvice(), advice_text_, sizeof(advice_text_));
    std::fprintf(stderr, "detector: %s\n", advice_text_);
  }
  if (have_pose) {
    last_t_CB_ = pose_.t_CB;
    have_last_t_CB_ = true;
  }
  if (pivot_enabled_) reportPivot(pivot_.addFrame(pose_), t_s);
  if (learning_beside_given_) learnBesideGivenPivot(t_s);
  core::Euler321 measured;
  if (have_pose) {
    measured = core::inertialAttitude(R_IC_, pose_.R_CB);
    ++stats_.measured;
  } else {
    ++stats_.no_tags;
  }
  const std::int64_t filter_start_ns = clock_->monotonicNs();
  latency_[LatencyStage::kPose].record(filter_start_ns - pose_start_ns);
  core::AttitudeMeasurement meas;
  if (have_pose) {
    meas.angles = measured;
    const core::Mat3 M = core::eulerFromBodyMatrix(measured.asVector());
    if (!measurementNoise(M, meas.R)) {
      const core::Vec3& sigma = ekf_.config().meas_sigma_rad;
      meas.R = sigma.cwiseProduct(sigma).asDiagonal();
    }
    // Several tags fix the attitude without the mirror ambiguity of a lone tag.
    meas.strong = pose_.tags_used >= 2 && !pose_.unrefined;
    // The pivot's own error: a bias the filter's estimate inherits whole (it is in
    // every measurement), so it joins the σ reported, not the filter's R.
    systematic_.setZero();
    if (pose_.pivot_used && pose_.has_covariance && measurement_noise_.from_pose_fit) {
      systematic_.noalias() = M * pose_.systematic_rotation_cov * M.transpose();
      if (!systematic_.allFinite()) systematic_.setZero();
    }
  }
  const std::uint32_t reinitialisations_before = ekf_.reinitialisationCount();
  ekf_step_ = ekf_.step(t_s, have_pose ? &meas : nullptr);
  const std::int64_t send_start_ns = clock_->monotonicNs();
  latency_[LatencyStage::kFilter].record(send_start_ns - filter_start_ns);
  if (ekf_step_.stale_timestamp) ++stats_.stale;
  if (ekf_step_.outlier) ++stats_.outliers;
  // The look-back found the previous frame's measurement was the outlier.
  if (ekf_step_.previous_revoked) ++stats_.outliers;
  if (ekf_step_.measurement_used) ++stats_.used;
  if (have_pose) carried_R_ = meas.R;
  if (carried_enabled_ && have_pose && ekf_step_.measurement_used && ekf_step_.innovation_valid)
    carried_.addInnovation(ekf_step_.nis);

  core::AttitudeSample& o = sample_;
  o.sequence = frame.sequence;
  o.capture_time_ns = frame.capture_time_ns;
  o.mid_exposure_ns = frame.capture_time_ns + time_offset_ns_;
  o.acquired_time_ns = acquired_ns;
  o.send_time_ns = 0;
  o.flags = 0;
  o.reinitialisations = ekf_.reinitialisationCount();
  if (o.reinitialisations != reinitialisations_before) o.flags |= core::kFlagReinitialised;
  if (ekf_.initialised()) {
    o.flags |= core::kFlagFilterInitialised;
    o.attitude = ekf_.attitude();
    o.euler_rates = ekf_.eulerRates();
    o.body_rates = ekf_.bodyRates();
    o.sigma_body_rates = ekf_.sigmaBodyRates();
    o.systematic_covariance = systematic_;
    o.carried_fraction = carried_enabled_ ? carried_.fraction() : 0.0;
    o.carried_reference = carried_R_;
    const core::Mat3 filter_cov = ekf_.attitudeCovariance();
    o.attitude_covariance = core::reportedAttitudeCovariance(o, filter_cov);
    o.sigma_attitude = o.attitude_covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
    ++budget_sum_.frames;
    budget_sum_.filter += filter_cov.diagonal();
    budget_sum_.pivot += systematic_.diagonal();
    budget_sum_.carried +=
        o.attitude_covariance.diagonal() - filter_cov.diagonal() - systematic_.diagonal();
    o.rate_covariance = ekf_.rateCovariance();
    o.q_IB = core::quaternionFromEuler321(o.attitude);
  } else {
    o.attitude = core::Euler321{};
    o.euler_rates.setZero();
    o.body_rates.setZero();
    o.sigma_attitude.setZero();
    o.sigma_body_rates.setZero();
    o.attitude_covariance.setZero();
    o.systematic_covariance.setZero();
    o.carried_fraction = 0.0;
    o.carried_reference.setZero();
    o.rate_covariance.setZero();
    o.q_IB = core::Quat::Identity();
  }
  o.has_measurement = have_pose;
  o.measured = have_pose ? measured : core::Euler321{};
  o.tags_used = have_pose ? pose_.tags_used : 0;
  o.reprojection_rms_px = have_pose ? pose_.reprojection_rms_px : 0.0;
  o.meas_sigma =
      have_pose ? core::Vec3(meas.R.diagonal().cwiseMax(0.0).cwiseSqrt()) : core::Vec3::Zero();
  o.meas_covariance = have_pose ? meas.R : core::Mat3::Zero();
  o.meas_strong = have_pose && meas.strong;
  o.nis_valid = ekf_step_.innovation_valid;
  o.nis = ekf_step_.innovation_valid ? ekf_step_.nis : 0.0;
  if (ekf_step_.measurement_used) o.flags |= core::kFlagMeasurementUsed;
  if (ekf_step_.outlier) o.flags |= core::kFlagOutlierRejected;
  if (!have_pose) o.flags |= core::kFlagNoTagsSeen;
  if (calibrated_) o.flags |= core::kFlagCalibrated;
  if (have_pose && pose_.pivot_used) {
    o.flags |= core::kFlagPivotPrior;
    ++stats_.pivot_prior;
  }
  if (pivot_.state() == core::PivotState::kMoved) o.flags |= core::kFlagPivotMoved;
  o.pivot_state = static_cast<std::uint8_t>(pivot_.state());

  if (frame.name != nullptr) {
    std::snprintf(frame_name_, sizeof(frame_name_), "%s", frame.name);
  } else {
    frame_name_[0] = '\0';
  }
  const TrackingFrame& tf = tracker_->lastFrame();
  CsvDetectionColumns detection;
  detection.tags_tracked = tf.tracked;
  detection.full_search = tf.full_search || tf.background_search;
  detection.tracking = trackingStateName(tf.state);
  static_assert(static_cast<int>(TrackingState::kSearching) == core::kTrackingSearching &&
                static_cast<int>(TrackingState::kTracked) == core::kTrackingTracked &&
                static_cast<int>(TrackingState::kLost) == core::kTrackingLost);
  o.tracking_state = static_cast<std::uint8_t>(tf.state);
  if (lag_smoother_.lag() > 0) {
    lag_smoother_.push(ekf_, ekf_step_.stale_timestamp);
    const int n = static_cast<int>(pending_rows_.size());
    PendingRow& row =
        pending_rows_[static_cast<std::size_t>((pending_head_ + lag_smoother_.size() - 1) % n)];
    row.has_name = frame.name != nullptr;
    if (row.has_name) std::snprintf(row.name, sizeof(row.name), "%s", frame.name);
    row.t_s = t_s;
    row.utc_s = utc_s;
    row.sample = o;
    row.detection = detection;
    if (lag_smoother_.size() > lag_smoother_.lag()) writeOldestPendingRow();
  } else {
    csv_.write(frame.name, t_s, utc_s, o, nullptr, &detection);
  }
  outputs_->publish(o);
  for (FrameObserver* obs : observers_) obs->onFrame(frame, detections_, pose_, o);
  const std::int64_t end_ns = clock_->monotonicNs();
  latency_[LatencyStage::kSend].record(end_ns - send_start_ns);
  if (on_loop_clock) latency_[LatencyStage::kTotal].record(end_ns - frame.capture_time_ns);
}

void Pipeline::printLatency(std::FILE* out) const {
  for (int i = 0; i < kLatencyStageCount; ++i) {
    const auto stage = static_cast<LatencyStage>(i);
    const core::LatencyHistogram& h = latency_[stage];
    std::fprintf(out, "latency %-7s n %llu  p50 %.3f  p99 %.3f  max %.3f ms\n",
                 latencyStageName(stage), static_cast<unsigned long long>(h.count()),
                 static_cast<double>(h.percentileNs(0.50)) * 1e-6,
                 static_cast<double>(h.percentileNs(0.99)) * 1e-6,
                 static_cast<double>(h.maxNs()) * 1e-6);
  }
}

void Pipeline::printCarried(std::FILE* out) const {
  if (!carried_enabled_) return;
  std::fprintf(out,
               "sigma: mean NIS %.2f over the last ~100 measurements (3 for white errors); "
               "%.0f %% of each measurement's R is shared with the frames before it and is in "
               "the reported sigma ([filter] carried_error)\n",
               carried_.meanNis(), 100.0 * carried_.fraction());
}

SigmaBudget Pipeline::sigmaBudget() const {
  SigmaBudget b;
  b.frames = budget_sum_.frames;
  if (b.frames == 0) return b;
  const double n = static_cast<double>(b.frames);
  b.filter = (budget_sum_.filter / n).cwiseMax(0.0).cwiseSqrt();
  b.pivot = (budget_sum_.pivot / n).cwiseMax(0.0).cwiseSqrt();
  b.carried = (budget_sum_.carried / n).cwiseMax(0.0).cwiseSqrt();
  return b;
}

void Pipeline::printSigmaBudget(std::FILE* out) const {
  const SigmaBudget b = sigmaBudget();
  if (b.frames == 0) return;
  const core::Vec3 f = b.filter * core::kDegPerRad, p = b.pivot * core::kDegPerRad,
                   c = b.carried * core::kDegPerRad;
  std::fprintf(out,
               "sigma budget (RMS over the frames, roll/pitch/yaw deg): filter %.4f %.4f %.4f, "
               "pivot %.4f %.4f %.4f, carried %.4f %.4f %.4f\n",
               f.x(), f.y(), f.z(), p.x(), p.y(), p.z(), c.x(), c.y(), c.z());
}

void Pipeline::printPivot(std::FILE* out) const {
  if (!pivot_enabled_) {
    std::fprintf(out, "pivot: off\n");
    return;
  }
  std::fprintf(out, "pivot: %s", core::pivotStateName(pivot_.state()));
  if (pivot_.fitted()) {  // learnt, or given (known)
    const core::Vec3& b = pivot_.pivotInBody();
    const core::Vec3& c = pivot_.pivotInCamera();
    const core::Vec3 sb = pivot_.sigmaBody() * 1e3;
    const core::Vec3 sc = pivot_.sigmaCamera() * 1e3;
    std::fprintf(out,
                 ", %sp_B [%.4f %.4f %.4f] m (sigma %.2f %.2f %.2f mm), p_C [%.4f %.4f %.4f] m "
                 "(sigma %.2f %.2f %.2f mm)",
                 pivot_.known() ? "as given: " : "", b.x(), b.y(), b.z(), sb.x(), sb.y(), sb.z(),
                 c.x(), c.y(), c.z(), sc.x(), sc.y(), sc.z());
    if (pivot_.known())
      std::fprintf(out, ", held");
    else
      std::fprintf(out, ", residual sigma %.2f mm, %d frames, chi2/dof %.2f, error inflation %.1f",
                   pivot_.residualSigma() * 1e3, pivot_.framesInFit(), pivot_.fitChi2PerDof(),
                   pivot_.errorInflation());
  }
  std::fprintf(out,
               "; %llu poses used the prior, %llu moves, %llu refits that explained poses "
               "which disagreed\n",
               static_cast<unsigned long long>(stats_.pivot_prior),
               static_cast<unsigned long long>(pivot_.moves()),
               static_cast<unsigned long long>(pivot_.refitsOnDisagreement()));
}

void Pipeline::printReadout(std::FILE* out) const {
  const core::AttitudeSample& s = sample_;
  const double t_s = static_cast<double>(s.capture_time_ns) * 1e-9;
  if ((s.flags & core::kFlagFilterInitialised) == 0) {
    std::fprintf(out, "frame %llu  t %.2f s  filter not initialised (%s)\n",
                 static_cast<unsigned long long>(s.sequence), t_s,
                 s.has_measurement ? "measuring" : "no tags");
    return;
  }
  using core::rad2deg;
  std::fprintf(out,
               "frame %llu  t %.2f s  rpy %7.2f %7.2f %8.2f deg  pqr %6.2f %6.2f %6.2f deg/s  "
               "sigma %.2f %.2f %.2f deg  tags %u%s%s\n",
               static_cast<unsigned long long>(s.sequence), t_s, rad2deg(s.attitude.roll),
               rad2deg(s.attitude.pitch), rad2deg(s.attitude.yaw), rad2deg(s.body_rates.x()),
               rad2deg(s.body_rates.y()), rad2deg(s.body_rates.z()), rad2deg(s.sigma_attitude.x()),
               rad2deg(s.sigma_attitude.y()), rad2deg(s.sigma_attitude.z()),
               static_cast<unsigned>(s.tags_used),
               (s.flags & core::kFlagOutlierRejected) ? "  outlier" : "",
               calibrated_ ? "" : "  [camera frame]");
}

bool Pipeline::run(const std::atomic<bool>* stop_flag, std::uint64_t max_frames, std::FILE* readout,
                   double readout_period_s, std::string& error) {
  if (!start(error)) return false;
  std::int64_t next_readout = clock_->monotonicNs();
  const auto period_ns = static_cast<std::int64_t>(readout_period_s * 1e9);
  const auto latency_period_ns = static_cast<std::int64_t>(latency_period_s_ * 1e9);
  std::int64_t next_latency = next_readout + latency_period_ns;
  bool ok = true;
  while (stop_flag == nullptr || !stop_flag->load(std::memory_order_relaxed)) {
    if (max_frames != 0 && stats_.frames >= max_frames) break;
    const StepResult r = step(200);
    const std::int64_t now = clock_->monotonicNs();
    if (listener_ != nullptr) listener_->onStep(r, now);
    if (readout != nullptr && latency_period_ns > 0 && now >= next_latency) {
      printLatency(readout);
      std::fflush(readout);
      next_latency = now + latency_period_ns;
    }
    if (r == StepResult::kEndOfStream) break;
    if (r == StepResult::kError) {
      const char* detail = camera_->lastError();
      error = std::string("camera error") +
              (detail != nullptr && detail[0] != '\0' ? std::string(": ") + detail : "");
      ok = false;
      break;
    }
    if (r == StepResult::kFrame && readout != nullptr && period_ns > 0) {
      if (now >= next_readout) {
        printReadout(readout);
        std::fflush(readout);
        next_readout = now + period_ns;
      }
    }
  }
  stop();
  return ok;
}

}  // namespace tagtruth::firmware
