// Rendered Monte-Carlo runs of the whole pipeline per simulator preset (DESIGN.md "Honest
// sigma"): for each preset, runs with different imaging seeds (sensor noise, background
// texture) over the preset's manoeuvres from their start (with --vary-motion, each run's
// wobble phases and initial yaw differ too), each through detection, pose, the default
// filter, and the replay smoother (its second pass with the learnt pivot held from the first
// frame, as replay --smooth does; "raw 2nd" is that pass's measurements). Prints, for the filter
// and the smoother: the mean attitude NEES (3 for an honest sigma), the fraction of errors within
// 1/2/3 sigma (68.3 / 95.4 / 99.7 % for a Gaussian), RMS and max error, body-rate RMS; and the raw
// measurement RMS beside them; on stderr, the learnt pivot against the simulator's truth (and on
// stdout the mean NEES of its error against its own covariance, 6 dof). The
// smoothed error is also split into each run's one constant rotation in I and the rest ("less
// it", with the second pass's measurements beside it): the constant is what an error common to
// every frame leaves (a camera-placement error; on the hard preset the held pivot's, docs/filter.md
// "How well it does"). A figure harness, not a test: it asserts nothing.
//
//   bench_filter_mc [--full-frame=D] [--no-pivot] [RUNS [SECONDS [PRESET...]]]
//                                     defaults: 20 runs, 20 s, all presets, tracking detector
//   --full-frame=D   the library's full-frame detection at decimate D instead of tracking
//   --no-pivot       without the pivot prior ([pivot] enabled = false)
//   --edge-search=PX [detector] edge_search_px (0: the library's corners as they come)
//   --max-view=DEG   [detector] max_view_deg (90: every tag in the pose fit)
//   --min-width=PX   [detector] min_width_px (0: every tag in the pose fit, however narrow)
//   --upsample-below=PX [detector] upsample_below_px (0: regions never upsampled)
//   --per-tag-noise  [filter] corner_noise = "per_tag" (each tag weighed by its class's noise)
//   --edge-bias      [filter] edge_bias = true (the tags' edge bias learnt and corrected)
//   --no-carried     [filter] carried_error = false (sigma without the error carried over)
//   --white-twin     the smoother's carried fractions as the white twin's deficit gives them,
//                    not scaled by the correlated twins (firmware::SmoothingOptions)
//   --no-prior-disagreement  the smoother's sigma without the prior disagreement (the
//                    rotation from the image-only poses to the pivot prior's measurements)
//   --no-corner-modes [filter] corner_modes = false (one variance for every corner coordinate)
//   --known-pivot=M  [pivot] body_m, camera_m: the simulator's true pivot, given as known with
//                    sigma_m = M (a facility that measured it)
//   --stored-pivot   each run starts with the pivot an earlier run learnt (run k + 100's seed,
//                    and with --vary-motion its motion) held from the first frame, as the
//                    calibration store keeps it for `tagtruth run` (learnt beside, the run's own
//                    fit used once tighter: calibration/stored_pivot.hpp)
//   --one-pass-smoother  smooth the loop's own pass (not replay --smooth's second pass with
//                    the pivot learnt over the run held from the first frame)
//   --vary-motion    run k: roll and pitch wobble phases shifted by k golden-angle steps,
//                    initial yaw by k x 97 deg (the same amplitudes and yaw schedule)
//   --split=T        also print the filter's and raw R's figures before and after T seconds of
//                    the run
//   --angle-psd=Q    [filter] angle_psd = Q deg^2/s (the manoeuvring model's; the quiet one's
//                    is quiet_angle_ratio of it)
//   --quiet-ratio=R  [filter] quiet_accel_ratio = R
//   --dump=FILE      one CSV row per frame: the truth, the first pass's measurement, sigma and
//                    filter, the smoother and the smoothed pass's measurement
//   --time-offset=MS also estimate each run's time offset against a simulated gyro (100 Hz,
//                    0.05 deg/s white noise, a bias of 0.1 -0.05 0.08 deg/s) whose clock runs MS
//                    behind the frames', as replay --estimate-time-offset does: the smoothed
//                    pass's measurements and outlier decisions (compare/time_offset.hpp)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "app/system.hpp"
#include "compare/time_offset.hpp"
#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "smoothing/run_smoother.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"

namespace {

using namespace tagtruth;

struct Figures {
  double sum_sq[3] = {0, 0, 0}, max_abs[3] = {0, 0, 0}, rate_sq[3] = {0, 0, 0};
  double nees = 0.0;
  std::uint64_t within[3] = {0, 0, 0};  // all three angles within 1, 2, 3 sigma (per axis)
  std::uint64_t axis_samples = 0, n = 0;
  void add(const core::Vec3& e_rad, const core::Mat3& P, const core::Vec3& rate_err) {
    const core::Vec3 sigma = P.diagonal().cwiseMax(0.0).cwiseSqrt();
    for (int i = 0; i < 3; ++i) {
      const double e = core::rad2deg(e_rad[i]);
      sum_sq[i] += e * e;
      max_abs[i] = std::max(max_abs[i], std::abs(e));
      const double r = core::rad2deg(rate_err[i]);
      rate_sq[i] += r * r;
      for (int k = 0; k < 3; ++k)
        if (std::abs(e_rad[i]) <= (k + 1) * sigma[i]) ++within[k];
      ++axis_samples;
    }
    nees += e_rad.dot(P.ldlt().solve(e_rad));
    ++n;
  }
  void print(const char* what) const {
    const double m = static_cast<double>(n), a = static_cast<double>(axis_samples);
    std::printf(
        "  %-8s NEES %.2f  within 1/2/3 sigma %.3f %.3f %.3f  RMS %.3f %.3f %.3f  max %.2f %.2f "
        "%.2f deg  rates RMS %.2f %.2f %.2f deg/s\n",
        what, nees / m, static_cast<double>(within[0]) / a, static_cast<double>(within[1]) / a,
        static_cast<double>(within[2]) / a, std::sqrt(sum_sq[0] / m), std::sqrt(sum_sq[1] / m),
        std::sqrt(sum_sq[2] / m), max_abs[0], max_abs[1], max_abs[2], std::sqrt(rate_sq[0] / m),
        std::sqrt(rate_sq[1] / m), std::sqrt(rate_sq[2] / m));
  }
};

core::Vec3 angleError(const core::Euler321& est, const core::Euler321& truth) {
  return {core::wrapAngle(est.roll - truth.roll), core::wrapAngle(est.pitch - truth.pitch),
          core::wrapAngle(est.yaw - truth.yaw)};
}

struct Options {
  double full_frame_decimate = 0.0;  // 0: the default tracking detector
  bool pivot = true;
  double edge_search_px = -1.0;      // < 0: the default
  double upsample_below_px = -1.0;   // < 0: the default
  double max_view_deg = -1.0;        // < 0: the default
  double min_width_px = -1.0;        // < 0: the default
  bool per_tag_noise = false;        // [filter] corner_noise
  bool edge_bias = false;            // [filter] edge_bias
  bool carried_error = true;         // [filter] carried_error
  bool correlated_twins = true;      // the smoother's carried term scaled by its twins
  bool prior_disagreement = true;    // the smoother's sigma counts the prior disagreement
  bool corner_modes = true;          // [filter] corner_modes
  double known_pivot_sigma_m = 0.0;  // > 0: [pivot] the true pivot, known to this
  bool vary_motion = false;          // a different motion phase per run
  bool two_pass_smoother = true;     // the replay smoother's second pass with the learnt pivot
  bool stored_pivot = false;         // hold a pivot learnt by an earlier run (another seed)
  double split_s = 0.0;              // > 0: the filter's figures before and after this time
  double quiet_ratio = -1.0;         // >= 0: [filter] quiet_accel_ratio
  double angle_psd = -1.0;           // >= 0: [filter] angle_psd (deg^2/s)
  std::FILE* dump = nullptr;         // --dump=FILE: one row per frame of the first pass
  bool time_offset = false;          // --time-offset=MS
  double time_offset_s = 0.0;
};

// --time-offset: the estimates against the truth.
struct OffsetFigures {
  double sum = 0.0, sq = 0.0, sigma = 0.0, model_sigma = 0.0, normalised = 0.0;
  int within2 = 0, n = 0, failed = 0;
  int halves_apart = 0;  // runs whose halves' estimates lie over 3 sigma apart
};

constexpr double kGyroInterval = 0.01;
constexpr double kGyroNoiseDps = 0.05;

// The run's offset against its simulated gyro (Options::time_offset).
void estimateRunOffset(const Options& options, const std::vector<firmware::RecordedFrame>& frames,
                       const std::vector<firmware::SmoothedEstimate>& smoothed,
                       const platform::sim::MotionProfile& motion, int run, OffsetFigures& out) {
  if (frames.empty()) return;
  std::mt19937 rng(5000u + static_cast<std::uint32_t>(run));
  std::normal_distribution<double> noise(0.0, core::deg2rad(kGyroNoiseDps));
  const core::Vec3 bias = core::deg2rad(1.0) * core::Vec3(0.1, -0.05, 0.08);
  std::vector<firmware::RateSample> gyro;
  for (double t = frames.front().t_s - 1.0; t < frames.back().t_s + 1.0; t += kGyroInterval)
    gyro.push_back({t + options.time_offset_s,
                    motion.at(t).body_rates + bias + core::Vec3(noise(rng), noise(rng), noise(rng)),
                    0});
  std::vector<firmware::FrameAttitude> attitudes;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const core::AttitudeSample& a = frames[i].sample;
    attitudes.push_back(
        {frames[i].t_s, a.has_measurement && !smoothed[i].outlier, a.measured, a.meas_covariance});
  }
  const firmware::TimeOffsetResult r = firmware::estimateTimeOffset(attitudes, gyro);
  if (!r.ok) {
    std::fprintf(stderr, "  run %d time offset: %s\n", run, r.error.c_str());
    ++out.failed;
    return;
  }
  const double e = r.offset_s - options.time_offset_s;
  const firmware::TimeOffsetHalves halves = firmware::estimateTimeOffsetHalves(attitudes, gyro);
  std::fprintf(stderr,
               "  run %d time offset %+.3f ms +- %.3f ms (model %.3f), error %+.3f ms; halves "
               "%+.3f / %+.3f ms, %.1f sigma apart\n",
               run, 1e3 * r.offset_s, 1e3 * r.sigma_s, 1e3 * r.model_sigma_s, 1e3 * e,
               1e3 * halves.first.offset_s, 1e3 * halves.second.offset_s, halves.difference_sigma);
  if (halves.ok && halves.difference_sigma > 3.0) ++out.halves_apart;
  out.sum += e;
  out.sq += e * e;
  out.sigma += r.sigma_s;
  out.model_sigma += r.model_sigma_s;
  out.normalised += (e / r.sigma_s) * (e / r.sigma_s);
  if (std::abs(e) <= 2.0 * r.sigma_s) ++out.within2;
  ++out.n;
}

// How much of the raw measurement error carries over from one frame to the next: per
// axis, sum e_k e_(k-1) / sum e_k^2 over consecutive measured frames (0 for white noise,
// near 1 for an error that moves slowly with the geometry).
struct Carryover {
  double cross[3] = {0, 0, 0}, square[3] = {0, 0, 0};
  double nis_sum = 0.0;      // the filter's NIS over its measurements (3 for a consistent filter)
  double carried_sum = 0.0;  // and the carried fraction learnt from it
  std::uint64_t nis_n = 0;
  core::Vec3 systematic_sq = core::Vec3::Zero();  // and the systematic sigma's mean square
  std::uint64_t systematic_n = 0;
  // The same for the smoother's second pass.
  core::Vec3 second_systematic_sq = core::Vec3::Zero();
  double second_nis_sum = 0.0, second_carried_sum = 0.0;
  double smoothed_carried_sum = 0.0;  // the smoother's own (SmoothedEstimate::carried_fraction)
  double twin_scale_sum = 0.0;        // SmoothingStats::carried_scale, summed over runs
  double twin_correlation_sum = 0.0;  // SmoothingStats::twin_correlation (where one matched)
  int twin_runs = 0, twin_matched = 0;
  double pivot_nees_sum = 0.0;  // the learnt pivots' 6-dof NEES, summed over runs
  int pivot_runs = 0;
  std::uint64_t smoothed_n = 0;
  std::uint64_t second_n = 0;
  void add(const core::Vec3& e, const core::Vec3& previous) {
    for (int k = 0; k < 3; ++k) {
      cross[k] += e[k] * previous[k];
      square[k] += e[k] * e[k];
    }
  }
  [[nodiscard]] double of(int k) const { return square[k] > 0 ? cross[k] / square[k] : 0.0; }
};

// One pass of the pipeline over a run's frames, recorded.
// The image-only attitude of every frame (BodyPoseResult::R_CB_image), in I.
class ImageAttitudes : public firmware::FrameObserver {
 public:
  core::Mat3 R_IC = core::Mat3::Identity();
  std::vector<core::Mat3> R_IB;  // identity where the frame had no pose
  std::vector<bool> ok;
  void onFrame(const hal::Frame&, const core::DetectionSet&, const core::BodyPoseResult& pose,
               const core::AttitudeSample&) override {
    ok.push_back(pose.ok && pose.has_pose_cov);
    R_IB.push_back(pose.ok ? core::Mat3(R_IC * pose.R_CB_image) : core::Mat3::Identity());
  }
};

struct Pass {
  firmware::RunRecorder recorder;
  ImageAttitudes image;
  std::vector<platform::sim::Truth> truth;
  core::EkfConfig filter;
  core::PivotEstimator pivot;
  platform::sim::MotionProfile motion = platform::sim::MotionProfile::paperManeuvers();
  double pivot_nees = -1.0;  // the learnt pivot's error against its covariance (6 dof); < 0: none
};

// held (may be null): the pivot a first pass learnt, held as given (replay --smooth's
// second pass, run_smoother.hpp).
// stored: held is the pivot the calibration store keeps (an earlier run's), learnt beside
// as `tagtruth run` does (PipelineParts::learn_beside_given_pivot).
bool runPass(const Options& options, const std::string& preset, int run, double seconds,
             const firmware::PivotConfig* held, Pass& out, bool stored = false) {
  firmware::Config config = firmware::defaultConfig();
  config.camera.preset = preset;
  if (options.full_frame_decimate > 0.0) {
    config.detector.tracking = false;
    config.detector.decimate = options.full_frame_decimate;
  }
  config.pivot.enabled = options.pivot;
  if (options.angle_psd >= 0.0)
    config.filter.angle_psd =
        core::Vec3::Constant(options.angle_psd * core::kRadPerDeg * core::kRadPerDeg);
  if (options.quiet_ratio >= 0.0) config.filter.quiet_accel_ratio = options.quiet_ratio;
  config.measurement_noise.per_tag = options.per_tag_noise;
  config.measurement_noise.edge_bias = options.edge_bias;
  config.measurement_noise.carried_error = options.carried_error;
  config.measurement_noise.corner_modes = options.corner_modes;
  if (options.edge_search_px >= 0.0) config.detector.edge_search_px = options.edge_search_px;
  if (options.upsample_below_px >= 0.0)
    config.detector.upsample_below_px = options.upsample_below_px;
  if (options.max_view_deg > 0.0) config.detector.max_view_deg = options.max_view_deg;
  if (options.min_width_px >= 0.0) config.detector.min_width_px = options.min_width_px;
  platform::sim::TestbedScenario scenario = firmware::simScenario(config);
  scenario.imaging.seed = 1000u + static_cast<std::uint32_t>(run);
  if (options.vary_motion) {
    platform::sim::MotionSpec spec = scenario.motion.spec();
    const double golden = core::kPi * (3.0 - std::sqrt(5.0));  // about 137.5 deg
    for (std::size_t k = 0; k < spec.roll_terms; ++k)
      spec.roll[k].phase_rad += golden * run * static_cast<double>(k + 1);
    for (std::size_t k = 0; k < spec.pitch_terms; ++k)
      spec.pitch[k].phase_rad += golden * run * static_cast<double>(k + 2);
    spec.initial_yaw_rad = core::wrapAngle(spec.initial_yaw_rad + core::deg2rad(97.0) * run);
    scenario.motion = platform::sim::MotionProfile(spec);
  }
  if (options.known_pivot_sigma_m > 0.0) {
    config.pivot.body_m = core::Vec3::Zero();  // B turns about its origin
    config.pivot.camera_m = core::Vec3(scenario.R_IC.transpose() * (-scenario.p_I_camera));
    config.pivot.sigma_m = options.known_pivot_sigma_m;
  }
  if (held != nullptr) config.pivot = *held;
  const double fps = scenario.fps;
  const auto frames = static_cast<std::uint64_t>(seconds * fps);
  firmware::RunSetup setup;
  setup.realtime = false;
  setup.max_frames = frames;
  firmware::PipelineParts parts;
  std::string banner, error;
  if (!firmware::makePipelineParts(config, setup, parts, banner, error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return false;
  }
  parts.learn_beside_given_pivot = stored;
  out.image.R_IC = parts.R_IC;
  platform::sim::SimCameraOptions o;
  o.max_frames = frames;
  auto camera = std::make_unique<platform::sim::SimCamera>(scenario, o);
  platform::sim::SimCamera* sim = camera.get();
  parts.camera = std::move(camera);
  platform::SystemClock clock;
  std::unique_ptr<firmware::Pipeline> p =
      firmware::Pipeline::create(std::move(parts), clock, error);
  if (!p || !p->start(error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return false;
  }
  out.recorder.reserve(frames);
  p->addObserver(&out.recorder);
  p->addObserver(&out.image);
  out.truth.reserve(frames);
  for (;;) {
    const firmware::StepResult r = p->step(1000);
    if (r == firmware::StepResult::kEndOfStream) break;
    if (r != firmware::StepResult::kFrame) continue;
    out.truth.push_back(sim->truthForSequence(p->lastSample().sequence));
  }
  p->stop();
  out.filter = p->ekf().config();
  out.pivot = p->pivot();
  out.motion = scenario.motion;
  if (const core::PivotEstimator& pivot = p->pivot(); held == nullptr && pivot.prior() != nullptr) {
    // The simulator turns B about its origin: the truth is p_B = 0, p_C = R_CI (0 - p_cam).
    const core::Vec3 eB = pivot.pivotInBody() * 1e3;
    const core::Vec3 eC =
        (pivot.pivotInCamera() - scenario.R_IC.transpose() * (-scenario.p_I_camera)) * 1e3;
    const core::Vec3 sB = pivot.sigmaBody() * 1e3, sC = pivot.sigmaCamera() * 1e3;
    Eigen::Matrix<double, 6, 1> e6;
    e6 << eB * 1e-3, eC * 1e-3;
    const double nees6 = e6.dot(pivot.covariance().ldlt().solve(e6));
    out.pivot_nees = nees6;
    std::fprintf(stderr,
                 "  run %d pivot error p_B %.1f %.1f %.1f mm (sigma %.1f %.1f %.1f), p_C %.1f %.1f "
                 "%.1f mm (sigma %.1f %.1f %.1f); NEES %.2f (6 for an honest covariance)\n",
                 run, eB.x(), eB.y(), eB.z(), sB.x(), sB.y(), sB.z(), eC.x(), eC.y(), eC.z(),
                 sC.x(), sC.y(), sC.z(), nees6);
  }
  return true;
}

// One --dump row: the truth, the first pass's measurement with its sigma, its filter, the
// smoother and the smoothed pass's measurement (b; angles in deg, rates in deg/s, sigmas in deg).
void dumpRow(std::FILE* f, const std::string& preset, int run, const platform::sim::Truth& t,
             const core::AttitudeSample& a, const core::AttitudeSample& b,
             const firmware::SmoothedEstimate& s) {
  const auto deg = [](double x) { return core::rad2deg(x); };
  const core::Vec3 em = angleError(a.measured, t.attitude), ef = angleError(a.attitude, t.attitude),
                   es = angleError(s.attitude, t.attitude), eb = angleError(b.measured, t.attitude);
  const core::Vec3 sm = a.meas_sigma, sf = a.sigma_attitude,
                   ss = s.attitude_covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
  std::fprintf(f,
               "%s,%d,%.4f,%d,%d,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.3f,%.4f,%.4f,%.4f,%.4f,%.4f,"
               "%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%d,%.4f,%.4f,%.4f,"
               "%.2f,%u,%d\n",
               preset.c_str(), run, t.t_s, a.has_measurement ? 1 : 0, a.tags_used,
               deg(t.attitude.roll), deg(t.attitude.pitch), deg(t.attitude.yaw),
               deg(t.body_rates.x()), deg(t.body_rates.y()), deg(t.body_rates.z()),
               a.reprojection_rms_px, deg(em.x()), deg(em.y()), deg(em.z()), deg(sm.x()),
               deg(sm.y()), deg(sm.z()), deg(ef.x()), deg(ef.y()), deg(ef.z()), deg(sf.x()),
               deg(sf.y()), deg(sf.z()), deg(es.x()), deg(es.y()), deg(es.z()), deg(ss.x()),
               deg(ss.y()), deg(ss.z()), b.has_measurement ? 1 : 0, deg(eb.x()), deg(eb.y()),
               deg(eb.z()), a.nis_valid ? a.nis : -1.0, a.flags, static_cast<int>(a.pivot_state));
}

// Each run's constant rotation of the smoothed attitude in I, about x_I, y_I, z_I (rad).
// Beside it the smoothed pass's measurements' and image-only poses' (the pivot prior's
// effect is their difference), and the rotation the prior disagreement added to the sigma.
struct ConstantRotation {
  core::Vec3 sum = core::Vec3::Zero(), sq = core::Vec3::Zero();
  core::Vec3 measured_sum = core::Vec3::Zero(), image_sum = core::Vec3::Zero();
  double prior_added_sum = 0.0, prior_t2_sum = 0.0;
  int runs = 0, prior_runs = 0, prior_counted = 0;
  // The smoothed sigma's parts (SmoothingStats::budget), their variances summed over runs.
  firmware::SmoothingStats::SigmaBudget budget_var;
};

// Pass 1 gives the forward figures, the smoother those of pass 2 when there is one (as
// replay --smooth does).
bool runOnce(const Options& options, const std::string& preset, int run, double seconds,
             Figures& filtered, Figures& smoothed, Figures& raw, Figures& raw_second,
             Figures split[4], Carryover& carryover, double raw_sq[3], std::uint64_t& raw_n,
             std::vector<double> raw_abs[3], int& second_passes, Figures& smoothed_rest,
             Figures& raw_second_rest, ConstantRotation& constant, OffsetFigures& offset) {
  Pass first;
  firmware::PivotConfig stored;
  bool have_stored = false;
  if (options.stored_pivot) {
    Pass earlier;  // the run that learnt the pivot a later start holds
    if (!runPass(options, preset, run + 100, seconds, nullptr, earlier)) return false;
    have_stored = firmware::wholeRunPivot(earlier.pivot, stored);
  }
  if (!runPass(options, preset, run, seconds, have_stored ? &stored : nullptr, first, have_stored))
    return false;
  const std::vector<platform::sim::Truth>& truth = first.truth;
  const firmware::RunRecorder& recorder = first.recorder;
  if (first.pivot_nees >= 0.0) {
    carryover.pivot_nees_sum += first.pivot_nees;
    ++carryover.pivot_runs;
  }
  Pass second;
  const Pass* smoothed_pass = &first;
  firmware::PivotConfig held;
  if (options.two_pass_smoother && firmware::wholeRunPivot(first.pivot, held)) {
    if (!runPass(options, preset, run, seconds, &held, second)) return false;
    if (second.recorder.frames().size() == recorder.frames().size()) {
      smoothed_pass = &second;
      ++second_passes;
    }
  }
  firmware::SmoothingStats stats;
  const std::vector<firmware::SmoothedEstimate> s = firmware::smoothRun(
      smoothed_pass->recorder.frames(), smoothed_pass->filter, stats,
      firmware::SmoothingOptions{options.carried_error, options.correlated_twins,
                                 options.prior_disagreement});
  if (options.carried_error && options.correlated_twins) {
    carryover.twin_scale_sum += stats.carried_scale;
    ++carryover.twin_runs;
    if (std::isfinite(stats.twin_correlation)) {
      carryover.twin_correlation_sum += stats.twin_correlation;
      ++carryover.twin_matched;
    }
  }
  if (options.time_offset)
    estimateRunOffset(options, smoothed_pass->recorder.frames(), s, first.motion, run, offset);
  bool previous_measured = false;
  core::Vec3 previous_error = core::Vec3::Zero();
  for (std::size_t i = 0; i < truth.size() && i < s.size(); ++i) {
    if (options.dump != nullptr)
      dumpRow(options.dump, preset, run, truth[i], recorder.frames()[i].sample,
              smoothed_pass->recorder.frames()[i].sample, s[i]);
    if (truth[i].t_s < 1.0) continue;  // convergence
    const core::AttitudeSample& a = recorder.frames()[i].sample;
    if (!a.has_measurement) previous_measured = false;
    if (a.has_measurement) {
      const core::Vec3 e = angleError(a.measured, truth[i].attitude);
      raw.add(e, a.meas_covariance + a.systematic_covariance, core::Vec3::Zero());
      if (options.split_s > 0.0)
        split[truth[i].t_s < options.split_s ? 2 : 3].add(
            e, a.meas_covariance + a.systematic_covariance, core::Vec3::Zero());
      carryover.systematic_sq += a.systematic_covariance.diagonal();
      ++carryover.systematic_n;
      if (previous_measured) carryover.add(e, previous_error);
      previous_measured = true;
      previous_error = e;
      for (int k = 0; k < 3; ++k) {
        raw_sq[k] += core::rad2deg(e[k]) * core::rad2deg(e[k]);
        raw_abs[k].push_back(std::abs(core::rad2deg(e[k])));
      }
      ++raw_n;
    }
    if (a.nis_valid && a.has_measurement) {
      carryover.nis_sum += a.nis;
      carryover.carried_sum += a.carried_fraction;
      ++carryover.nis_n;
    }
    if ((a.flags & core::kFlagFilterInitialised) != 0) {
      const core::Vec3 e = angleError(a.attitude, truth[i].attitude);
      const core::Vec3 rate_error = a.body_rates - truth[i].body_rates;
      filtered.add(e, a.attitude_covariance, rate_error);
      if (options.split_s > 0.0)
        split[truth[i].t_s < options.split_s ? 0 : 1].add(e, a.attitude_covariance, rate_error);
    }
    if (smoothed_pass != &first && smoothed_pass->recorder.frames()[i].sample.has_measurement) {
      const core::AttitudeSample& b = smoothed_pass->recorder.frames()[i].sample;
      raw_second.add(angleError(b.measured, truth[i].attitude),
                     b.meas_covariance + b.systematic_covariance, core::Vec3::Zero());
      if (b.nis_valid) {
        carryover.second_systematic_sq += b.systematic_covariance.diagonal();
        carryover.second_nis_sum += b.nis;
        carryover.second_carried_sum += b.carried_fraction;
        ++carryover.second_n;
      }
    }
    if (s[i].valid) {
      carryover.smoothed_carried_sum += s[i].carried_fraction;
      ++carryover.smoothed_n;
    }
    if (s[i].valid)
      smoothed.add(angleError(s[i].attitude, truth[i].attitude), s[i].attitude_covariance,
                   s[i].body_rates - truth[i].body_rates);
  }
  // The smoothed error split into the run's one constant rotation in I (R_est = exp([d]x)
  // R_true, d averaged over the run) and the rest: an error common to every frame of the run,
  // as a camera-placement (R_IC) error or a held pivot's error leaves, which no filtering
  // removes.
  core::Vec3 d = core::Vec3::Zero();
  std::uint64_t dn = 0;
  for (std::size_t i = 0; i < truth.size() && i < s.size(); ++i)
    if (truth[i].t_s >= 1.0 && s[i].valid) {
      d += core::logSO3(core::rotationFromEuler321(s[i].attitude) *
                        core::rotationFromEuler321(truth[i].attitude).transpose());
      ++dn;
    }
  if (dn == 0) return true;
  d /= static_cast<double>(dn);
  {
    const Pass& q = *smoothed_pass;
    core::Vec3 di = core::Vec3::Zero(), dm = core::Vec3::Zero();
    int ni = 0, nm = 0;
    for (std::size_t i = 0; i < truth.size() && i < q.image.ok.size(); ++i) {
      if (truth[i].t_s < 1.0) continue;
      const core::Mat3 Rt = core::rotationFromEuler321(truth[i].attitude).transpose();
      if (q.image.ok[i]) {
        di += core::logSO3(q.image.R_IB[i] * Rt);
        ++ni;
      }
      if (const core::AttitudeSample& b = q.recorder.frames()[i].sample; b.has_measurement) {
        dm += core::logSO3(core::rotationFromEuler321(b.measured) * Rt);
        ++nm;
      }
    }
    if (ni > 0) constant.image_sum += di / ni;
    if (nm > 0) constant.measured_sum += dm / nm;
    if (stats.prior_frames > 0) {
      constant.prior_added_sum += stats.prior_added_rad;
      constant.prior_t2_sum += stats.prior_t2;
      if (stats.prior_added_rad > 0.0) ++constant.prior_counted;
      ++constant.prior_runs;
    }
  }
  constant.sum += d;
  constant.sq += d.cwiseProduct(d);
  ++constant.runs;
  {
    const firmware::SmoothingStats::SigmaBudget& b = stats.budget;
    firmware::SmoothingStats::SigmaBudget& v = constant.budget_var;
    v.smoothing += b.smoothing.cwiseProduct(b.smoothing);
    v.pivot += b.pivot.cwiseProduct(b.pivot);
    v.carried += b.carried.cwiseProduct(b.carried);
    v.prior += b.prior.cwiseProduct(b.prior);
  }
  const core::Mat3 undo = core::expSO3(-d);
  const auto lessConstant = [&undo](const core::Euler321& e, const core::Euler321& t) {
    return angleError(core::euler321FromRotation(undo * core::rotationFromEuler321(e)), t);
  };
  for (std::size_t i = 0; i < truth.size() && i < s.size(); ++i) {
    if (truth[i].t_s < 1.0) continue;
    if (s[i].valid)
      smoothed_rest.add(lessConstant(s[i].attitude, truth[i].attitude), s[i].attitude_covariance,
                        s[i].body_rates - truth[i].body_rates);
    const core::AttitudeSample& b = smoothed_pass->recorder.frames()[i].sample;
    if (smoothed_pass != &first && b.has_measurement)
      raw_second_rest.add(lessConstant(b.measured, truth[i].attitude),
                          b.meas_covariance + b.systematic_covariance, core::Vec3::Zero());
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  Options options;
  std::vector<const char*> args;
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--full-frame=", 13) == 0) {
      options.full_frame_decimate = std::atof(argv[i] + 13);
    } else if (std::strncmp(argv[i], "--max-view=", 11) == 0) {
      options.max_view_deg = std::atof(argv[i] + 11);
    } else if (std::strncmp(argv[i], "--min-width=", 12) == 0) {
      options.min_width_px = std::atof(argv[i] + 12);
    } else if (std::strncmp(argv[i], "--upsample-below=", 17) == 0) {
      options.upsample_below_px = std::atof(argv[i] + 17);
    } else if (std::strncmp(argv[i], "--edge-search=", 14) == 0) {
      options.edge_search_px = std::atof(argv[i] + 14);
    } else if (std::strcmp(argv[i], "--edge-bias") == 0) {
      options.edge_bias = true;
    } else if (std::strcmp(argv[i], "--per-tag-noise") == 0) {
      options.per_tag_noise = true;
    } else if (std::strcmp(argv[i], "--vary-motion") == 0) {
      options.vary_motion = true;
    } else if (std::strncmp(argv[i], "--known-pivot=", 14) == 0) {
      options.known_pivot_sigma_m = std::atof(argv[i] + 14);
    } else if (std::strcmp(argv[i], "--no-corner-modes") == 0) {
      options.corner_modes = false;
    } else if (std::strcmp(argv[i], "--no-carried") == 0) {
      options.carried_error = false;
    } else if (std::strcmp(argv[i], "--white-twin") == 0) {
      options.correlated_twins = false;
    } else if (std::strcmp(argv[i], "--no-prior-disagreement") == 0) {
      options.prior_disagreement = false;
    } else if (std::strcmp(argv[i], "--one-pass-smoother") == 0) {
      options.two_pass_smoother = false;
    } else if (std::strncmp(argv[i], "--split=", 8) == 0) {
      options.split_s = std::atof(argv[i] + 8);
    } else if (std::strncmp(argv[i], "--quiet-ratio=", 14) == 0) {
      options.quiet_ratio = std::atof(argv[i] + 14);
    } else if (std::strncmp(argv[i], "--angle-psd=", 12) == 0) {
      options.angle_psd = std::atof(argv[i] + 12);
    } else if (std::strncmp(argv[i], "--dump=", 7) == 0) {
      options.dump = std::fopen(argv[i] + 7, "w");
      if (options.dump == nullptr) {
        std::fprintf(stderr, "cannot write %s\n", argv[i] + 7);
        return 1;
      }
      std::fprintf(options.dump,
                   "preset,run,t_s,measured,tags,roll,pitch,yaw,p_dps,q_dps,r_dps,reproj_px,"
                   "em_roll,em_pitch,em_yaw,sm_roll,sm_pitch,sm_yaw,ef_roll,ef_pitch,ef_yaw,"
                   "sf_roll,sf_pitch,sf_yaw,es_roll,es_pitch,es_yaw,ss_roll,ss_pitch,ss_yaw,"
                   "measured2,e2_roll,e2_pitch,e2_yaw,nis,"
                   "flags,pivot_state\n");
    } else if (std::strncmp(argv[i], "--time-offset=", 14) == 0) {
      options.time_offset = true;
      options.time_offset_s = 1e-3 * std::atof(argv[i] + 14);
    } else if (std::strcmp(argv[i], "--stored-pivot") == 0) {
      options.stored_pivot = true;
    } else if (std::strcmp(argv[i], "--no-pivot") == 0) {
      options.pivot = false;
    } else {
      args.push_back(argv[i]);
    }
  }
  const int runs = !args.empty() ? std::atoi(args[0]) : 20;
  const double seconds = args.size() > 1 ? std::atof(args[1]) : 20.0;
  std::vector<std::string> presets;
  for (std::size_t i = 2; i < args.size(); ++i) presets.emplace_back(args[i]);
  if (presets.empty()) presets = {"default", "fast", "hard"};
  for (const std::string& preset : presets) {
    Figures filtered, smoothed, raw;
    Carryover carryover;
    double raw_sq[3] = {0, 0, 0};
    std::uint64_t raw_n = 0;
    std::vector<double> raw_abs[3];
    Figures raw_second;
    Figures split[4];  // the filter before and after --split, then raw R
    Figures smoothed_rest, raw_second_rest;
    ConstantRotation constant;
    OffsetFigures offset;
    int second_passes = 0;
    for (int run = 0; run < runs; ++run)
      if (!runOnce(options, preset, run, seconds, filtered, smoothed, raw, raw_second, split,
                   carryover, raw_sq, raw_n, raw_abs, second_passes, smoothed_rest, raw_second_rest,
                   constant, offset))
        return 1;
    double p50[3] = {0, 0, 0}, p95[3] = {0, 0, 0};
    for (int k = 0; k < 3; ++k) {
      std::vector<double>& v = raw_abs[k];
      if (v.empty()) continue;
      std::sort(v.begin(), v.end());
      p50[k] = v[v.size() / 2];
      p95[k] = v[static_cast<std::size_t>(0.95 * static_cast<double>(v.size() - 1))];
    }
    const double m = static_cast<double>(raw_n);
    char detector[48] = "tracking";
    if (options.full_frame_decimate > 0.0)
      std::snprintf(detector, sizeof detector, "full-frame decimate %g",
                    options.full_frame_decimate);
    std::printf(
        "preset %s: %d rendered runs of %.0f s, default configuration (%s, pivot %s, edge "
        "search %g px, max view %g deg, min width %g px, upsampled below %g px, corner noise "
        "%s%s%s); raw RMS %.3f "
        "%.3f %.3f deg\n",
        preset.c_str(), runs, seconds, detector,
        !options.pivot ? "off" : (options.known_pivot_sigma_m > 0.0 ? "known" : "on"),
        options.edge_search_px >= 0.0 ? options.edge_search_px
                                      : firmware::DetectorConfig{}.edge_search_px,
        options.max_view_deg > 0.0 ? options.max_view_deg : firmware::DetectorConfig{}.max_view_deg,
        options.min_width_px >= 0.0 ? options.min_width_px
                                    : firmware::DetectorConfig{}.min_width_px,
        options.upsample_below_px >= 0.0 ? options.upsample_below_px
                                         : firmware::DetectorConfig{}.upsample_below_px,
        options.per_tag_noise ? "per tag" : (options.corner_modes ? "by mode" : "uniform"),
        options.per_tag_noise && options.edge_bias ? ", edge bias learnt" : "",
        options.vary_motion ? "; motion varied per run" : "", std::sqrt(raw_sq[0] / m),
        std::sqrt(raw_sq[1] / m), std::sqrt(raw_sq[2] / m));
    std::printf("  raw      |error| median %.3f %.3f %.3f  95th percentile %.3f %.3f %.3f deg\n",
                p50[0], p50[1], p50[2], p95[0], p95[1], p95[2]);
    std::printf(
        "  raw      error carried over to the next frame %.2f %.2f %.2f (0 white, 1 constant)\n",
        carryover.of(0), carryover.of(1), carryover.of(2));
    const double sn =
        carryover.systematic_n > 0 ? static_cast<double>(carryover.systematic_n) : 1.0;
    std::printf("  raw      systematic sigma (the pivot's own error) RMS %.4f %.4f %.4f deg\n",
                core::rad2deg(std::sqrt(carryover.systematic_sq[0] / sn)),
                core::rad2deg(std::sqrt(carryover.systematic_sq[1] / sn)),
                core::rad2deg(std::sqrt(carryover.systematic_sq[2] / sn)));
    const double nis_n = carryover.nis_n > 0 ? static_cast<double>(carryover.nis_n) : 1.0;
    std::printf(
        "  filter   mean NIS %.2f over %llu measurements (3 for a consistent filter); carried "
        "fraction %.2f (%s)\n",
        carryover.nis_sum / nis_n, static_cast<unsigned long long>(carryover.nis_n),
        carryover.carried_sum / nis_n, options.carried_error ? "in sigma" : "off");
    if (carryover.pivot_runs > 0)
      std::printf(
          "  pivot    learnt in %d runs: mean NEES of its error %.2f (6 dof: 6 for an honest "
          "covariance)\n",
          carryover.pivot_runs, carryover.pivot_nees_sum / carryover.pivot_runs);
    raw.print("raw R");
    filtered.print("filter");
    if (options.split_s > 0.0) {
      std::printf("  filter before and after %.1f s:\n", options.split_s);
      split[0].print("before");
      split[1].print("after");
      std::printf("  raw R before and after %.1f s:\n", options.split_s);
      split[2].print("before");
      split[3].print("after");
    }
    if (second_passes > 0) {
      const double n2 = carryover.second_n > 0 ? static_cast<double>(carryover.second_n) : 1.0;
      std::printf(
          "  smoother: %d of %d runs smoothed a second pass with the learnt pivot held; its "
          "filter's mean NIS %.2f, carried fraction %.2f, systematic sigma RMS %.4f %.4f %.4f "
          "deg\n",
          second_passes, runs, carryover.second_nis_sum / n2, carryover.second_carried_sum / n2,
          core::rad2deg(std::sqrt(carryover.second_systematic_sq[0] / n2)),
          core::rad2deg(std::sqrt(carryover.second_systematic_sq[1] / n2)),
          core::rad2deg(std::sqrt(carryover.second_systematic_sq[2] / n2)));
      raw_second.print("raw 2nd");
    }
    std::printf("  smoother its own carried fraction %.2f (in sigma)\n",
                carryover.smoothed_n > 0
                    ? carryover.smoothed_carried_sum / static_cast<double>(carryover.smoothed_n)
                    : 0.0);
    if (carryover.twin_runs > 0)
      std::printf(
          "  smoother correlated twins: mean scale %.2f; in %d of %d runs a twin matched, at a "
          "mean lag-one correlation of %.2f\n",
          carryover.twin_scale_sum / carryover.twin_runs, carryover.twin_matched,
          carryover.twin_runs,
          carryover.twin_matched > 0 ? carryover.twin_correlation_sum / carryover.twin_matched
                                     : 0.0);
    smoothed.print("smoother");
    if (smoothed.n > 0 && raw_n > 0) {
      double ratio[3];
      for (int k = 0; k < 3; ++k)
        ratio[k] = std::sqrt(smoothed.sum_sq[k] / static_cast<double>(smoothed.n)) /
                   std::sqrt(raw_sq[k] / m);
      std::printf("  smoother RMS / raw RMS %.2f %.2f %.2f (the issue asks 0.6 or less)\n",
                  ratio[0], ratio[1], ratio[2]);
    }
    if (constant.runs > 0) {
      const double r = constant.runs;
      const core::Vec3 mean = constant.sum / r;
      const core::Vec3 rms = (constant.sq / r).cwiseSqrt();
      std::printf(
          "  smoother each run's constant rotation in I (about x_I y_I z_I): mean %+.4f %+.4f "
          "%+.4f deg, RMS %.4f %.4f %.4f deg\n",
          core::rad2deg(mean.x()), core::rad2deg(mean.y()), core::rad2deg(mean.z()),
          core::rad2deg(rms.x()), core::rad2deg(rms.y()), core::rad2deg(rms.z()));
      const core::Vec3 m_mean = constant.measured_sum / r, i_mean = constant.image_sum / r;
      std::printf(
          "  its measurements' mean %+.4f %+.4f %+.4f deg, the image-only poses' (no pivot "
          "prior) %+.4f %+.4f %+.4f deg\n",
          core::rad2deg(m_mean.x()), core::rad2deg(m_mean.y()), core::rad2deg(m_mean.z()),
          core::rad2deg(i_mean.x()), core::rad2deg(i_mean.y()), core::rad2deg(i_mean.z()));
      std::printf(
          "  smoother prior disagreement: %d of %d runs had enough frames (mean T^2 %.1f), %d "
          "added to "
          "the sigma, a rotation of %.4f deg on average over those runs\n",
          constant.prior_runs, constant.runs,
          constant.prior_runs > 0 ? constant.prior_t2_sum / constant.prior_runs : 0.0,
          constant.prior_counted,
          constant.prior_runs > 0 ? core::rad2deg(constant.prior_added_sum / constant.prior_runs)
                                  : 0.0);
      const firmware::SmoothingStats::SigmaBudget& v = constant.budget_var;
      const auto deg = [r](const core::Vec3& var) {
        return core::Vec3((var / r).cwiseSqrt() * core::kDegPerRad);
      };
      const core::Vec3 bs = deg(v.smoothing), bp = deg(v.pivot), bc = deg(v.carried),
                       bd = deg(v.prior);
      std::printf(
          "  smoother sigma budget (RMS over frames and runs, roll/pitch/yaw deg): smoothing "
          "%.4f %.4f %.4f, pivot %.4f %.4f %.4f, carried %.4f %.4f %.4f, prior disagreement "
          "%.4f %.4f %.4f\n",
          bs.x(), bs.y(), bs.z(), bp.x(), bp.y(), bp.z(), bc.x(), bc.y(), bc.z(), bd.x(), bd.y(),
          bd.z());
      if (raw_second_rest.n > 0) raw_second_rest.print("raw 2nd less it");
      smoothed_rest.print("smoother less it");
    }
    if (options.time_offset) {
      const double k = offset.n > 0 ? offset.n : 1;
      std::printf(
          "  time offset against a gyro %+.1f ms behind (%d runs, %d failed): mean error %+.3f "
          "ms, RMS error %.3f ms, mean sigma %.3f ms (the model's alone %.3f), mean "
          "(error/sigma)^2 %.2f (1 for an honest sigma), within 2 sigma %.2f; %d runs' halves "
          "over 3 sigma apart\n",
          1e3 * options.time_offset_s, offset.n, offset.failed, 1e3 * offset.sum / k,
          1e3 * std::sqrt(offset.sq / k), 1e3 * offset.sigma / k, 1e3 * offset.model_sigma / k,
          offset.normalised / k, offset.within2 / k, offset.halves_apart);
    }
    std::fflush(stdout);
  }
  return 0;
}
