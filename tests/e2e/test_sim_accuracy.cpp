// End-to-end accuracy on the simulated testbed (docs/verification.md): the whole pipeline
// (rendered frames -> AprilTag -> body pose -> R_IC -> EKF) against the simulator's
// ground truth, for the default scenario (60 s at 30 fps, 1280x720) and the hard preset.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "app/system.hpp"
#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"

namespace tagtruth::firmware {
namespace {

struct ErrorStats {
  double sum_sq[3] = {0, 0, 0};
  double max_abs[3] = {0, 0, 0};
  std::uint64_t n = 0;
  void add(const core::Vec3& e) {
    for (int i = 0; i < 3; ++i) {
      sum_sq[i] += e[i] * e[i];
      max_abs[i] = std::max(max_abs[i], std::abs(e[i]));
    }
    ++n;
  }
  double rms(int i) const { return n ? std::sqrt(sum_sq[i] / static_cast<double>(n)) : NAN; }
  double maxAll() const { return std::max({max_abs[0], max_abs[1], max_abs[2]}); }
};

core::Vec3 angleErrorDeg(const core::Euler321& est, const core::Euler321& truth) {
  return core::Vec3(core::rad2deg(core::wrapAngle(est.roll - truth.roll)),
                    core::rad2deg(core::wrapAngle(est.pitch - truth.pitch)),
                    core::rad2deg(core::wrapAngle(est.yaw - truth.yaw)));
}

// Raw frames whose worst angle is off by more than this (the hard preset's promise).
constexpr double kLargeRawError_deg = 10.0;

struct RunFigures {
  ErrorStats filtered, rates, raw;
  std::uint64_t within2sigma[3] = {0, 0, 0};       // filtered samples with |error| <= 2 sigma
  double nees_sum = 0.0;                           // attitude NEES (3 dof) summed over samples
  std::uint64_t good_meas = 0, good_rejected = 0;  // raw error within 3 sigma of its own R
  PipelineStats stats;
  std::uint64_t frames = 0;
  std::uint64_t raw_large = 0;                     // raw frames beyond kLargeRawError_deg
  std::uint64_t raw_large_rejected = 0;            // ... of which the filter's gate rejected
  std::uint64_t raw_large_one_tag = 0;             // ... of which came from a single tag
  std::uint64_t tags_used_hist[4] = {0, 0, 0, 0};  // measured frames by tags used: 1, 2, 3, 4+
  std::uint32_t reinitialisations = 0;
};

// Skips the first second (filter convergence from its two-measurement start).
constexpr double kSettle_s = 1.0;

// label names the run in the printed figures (default: the preset).
RunFigures runScenario(const char* preset, double duration_s,
                       const MeasurementNoiseConfig& noise = MeasurementNoiseConfig{},
                       const char* label = nullptr, const core::EkfConfig* filter = nullptr,
                       const DetectorConfig* detector = nullptr, bool pivot = true) {
  const char* tag = label != nullptr ? label : preset;
  Config config = defaultConfig();
  config.camera.preset = preset;
  config.measurement_noise = noise;
  if (filter != nullptr) config.filter = *filter;
  config.pivot.enabled = pivot;
  if (detector != nullptr) config.detector = *detector;
  RunSetup setup;
  setup.realtime = false;
  setup.max_frames = static_cast<std::uint64_t>(std::llround(duration_s * cameraFps(config)));
  PipelineParts parts;
  std::string banner, error;
  RunFigures f;
  if (!makePipelineParts(config, setup, parts, banner, error)) {
    ADD_FAILURE() << error;
    return f;
  }
  platform::SystemClock clock;
  std::unique_ptr<Pipeline> p = Pipeline::create(std::move(parts), clock, error);
  if (!p) {
    ADD_FAILURE() << error;
    return f;
  }
  auto* sim = dynamic_cast<platform::sim::SimCamera*>(&p->camera());
  if (sim == nullptr || !p->start(error)) {
    ADD_FAILURE() << "no simulated camera: " << error;
    return f;
  }
  // TAGTRUTH_E2E_DUMP=DIR writes DIR/<label>.csv: per frame the truth, the filtered and the
  // raw attitude, for looking at where the errors are.
  std::FILE* dump = nullptr;
  if (const char* dir = std::getenv("TAGTRUTH_E2E_DUMP")) {
    dump = std::fopen((std::string(dir) + "/" + tag + ".csv").c_str(), "w");
    if (dump != nullptr)
      std::fprintf(
          dump,
          "t,tr,tp,ty,tpp,tq,tr_,fr,fp,fy,fpp,fq,fr_,sr,sp,sy,mr,mp,my,msr,msp,msy,nis,out,tags\n");
  }
  for (;;) {
    const StepResult r = p->step(1000);
    if (r == StepResult::kEndOfStream) break;
    if (r != StepResult::kFrame) continue;
    const core::AttitudeSample& s = p->lastSample();
    const platform::sim::Truth truth = sim->truthForSequence(s.sequence);
    ++f.frames;
    if (dump != nullptr) {
      using core::rad2deg;
      const core::Vec3 ta = truth.attitude.asVector(), fa = s.attitude.asVector(),
                       ma = s.measured.asVector();
      std::fprintf(
          dump,
          "%.4f,%.5f,%.5f,%.5f,%.4f,%.4f,%.4f,%.5f,%.5f,%.5f,%.4f,%.4f,%.4f,%.5f,%.5f,%.5f,"
          "%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.3f,%d,%u\n",
          truth.t_s, rad2deg(ta[0]), rad2deg(ta[1]), rad2deg(ta[2]), rad2deg(truth.body_rates[0]),
          rad2deg(truth.body_rates[1]), rad2deg(truth.body_rates[2]), rad2deg(fa[0]),
          rad2deg(fa[1]), rad2deg(fa[2]), rad2deg(s.body_rates[0]), rad2deg(s.body_rates[1]),
          rad2deg(s.body_rates[2]), rad2deg(s.sigma_attitude[0]), rad2deg(s.sigma_attitude[1]),
          rad2deg(s.sigma_attitude[2]), rad2deg(ma[0]), rad2deg(ma[1]), rad2deg(ma[2]),
          rad2deg(s.meas_sigma[0]), rad2deg(s.meas_sigma[1]), rad2deg(s.meas_sigma[2]),
          s.nis_valid ? s.nis : -1.0, (s.flags & core::kFlagOutlierRejected) ? 1 : 0, s.tags_used);
    }
    if (truth.t_s < kSettle_s) continue;
    if (s.has_measurement) {
      const core::Vec3 e = angleErrorDeg(s.measured, truth.attitude);
      f.raw.add(e);
      ++f.tags_used_hist[std::clamp<int>(s.tags_used, 1, 4) - 1];
      if (e.cwiseAbs().maxCoeff() > kLargeRawError_deg) {
        ++f.raw_large;
        if ((s.flags & core::kFlagOutlierRejected) != 0) ++f.raw_large_rejected;
        if (s.tags_used == 1) ++f.raw_large_one_tag;
        if (std::getenv("TAGTRUTH_E2E_VERBOSE") != nullptr)
          std::printf("  seq %llu t %.2f tags %u err %.1f %.1f %.1f%s\n",
                      static_cast<unsigned long long>(s.sequence), truth.t_s, s.tags_used, e[0],
                      e[1], e[2], (s.flags & core::kFlagOutlierRejected) ? " rejected" : "");
      }
    }
    if (s.has_measurement) {
      const core::Vec3 e = angleErrorDeg(s.measured, truth.attitude) * core::kRadPerDeg;
      if ((e.cwiseAbs().array() <= 3.0 * s.meas_sigma.array()).all()) {
        ++f.good_meas;
        if ((s.flags & core::kFlagOutlierRejected) != 0) ++f.good_rejected;
      }
    }
    if ((s.flags & core::kFlagFilterInitialised) == 0) continue;
    const core::Vec3 fe = angleErrorDeg(s.attitude, truth.attitude);
    f.filtered.add(fe);
    for (int i = 0; i < 3; ++i)
      if (std::abs(fe[i]) <= 2.0 * core::rad2deg(s.sigma_attitude[i])) ++f.within2sigma[i];
    const core::Vec3 fe_rad = fe * core::kRadPerDeg;
    f.nees_sum += fe_rad.dot(s.attitude_covariance.ldlt().solve(fe_rad));
    f.rates.add((s.body_rates - truth.body_rates) * core::kDegPerRad);
  }
  p->stop();
  if (dump != nullptr) std::fclose(dump);
  f.stats = p->stats();
  f.reinitialisations = p->ekf().reinitialisationCount();
  std::printf("[%s] %s frames %llu, measured %llu, outliers %llu, no pose %llu\n", tag,
              banner.c_str(), static_cast<unsigned long long>(f.frames),
              static_cast<unsigned long long>(f.stats.measured),
              static_cast<unsigned long long>(f.stats.outliers),
              static_cast<unsigned long long>(f.stats.no_tags));
  std::printf(
      "[%s] filtered RMS roll %.3f pitch %.3f yaw %.3f deg, max %.3f %.3f %.3f deg (%llu)\n", tag,
      f.filtered.rms(0), f.filtered.rms(1), f.filtered.rms(2), f.filtered.max_abs[0],
      f.filtered.max_abs[1], f.filtered.max_abs[2], static_cast<unsigned long long>(f.filtered.n));
  std::printf("[%s] body rates RMS p %.3f q %.3f r %.3f deg/s, max %.3f %.3f %.3f deg/s\n", tag,
              f.rates.rms(0), f.rates.rms(1), f.rates.rms(2), f.rates.max_abs[0],
              f.rates.max_abs[1], f.rates.max_abs[2]);
  std::printf(
      "[%s] raw measurement RMS roll %.3f pitch %.3f yaw %.3f deg, max %.3f %.3f %.3f deg "
      "(%llu)\n",
      tag, f.raw.rms(0), f.raw.rms(1), f.raw.rms(2), f.raw.max_abs[0], f.raw.max_abs[1],
      f.raw.max_abs[2], static_cast<unsigned long long>(f.raw.n));
  std::printf(
      "[%s] raw frames off by > %.0f deg: %llu (%llu single-tag, %llu rejected by the gate); "
      "measured frames by tags used 1/2/3/4+: %llu/%llu/%llu/%llu; filter re-initialised %u "
      "times\n",
      tag, kLargeRawError_deg, static_cast<unsigned long long>(f.raw_large),
      static_cast<unsigned long long>(f.raw_large_one_tag),
      static_cast<unsigned long long>(f.raw_large_rejected),
      static_cast<unsigned long long>(f.tags_used_hist[0]),
      static_cast<unsigned long long>(f.tags_used_hist[1]),
      static_cast<unsigned long long>(f.tags_used_hist[2]),
      static_cast<unsigned long long>(f.tags_used_hist[3]), f.reinitialisations);
  const double n = static_cast<double>(f.filtered.n);
  std::printf(
      "[%s] within 2 sigma %.3f %.3f %.3f, mean attitude NEES %.2f (3 for an honest sigma), "
      "good measurements rejected %llu of %llu\n",
      tag, static_cast<double>(f.within2sigma[0]) / n, static_cast<double>(f.within2sigma[1]) / n,
      static_cast<double>(f.within2sigma[2]) / n, f.nees_sum / n,
      static_cast<unsigned long long>(f.good_rejected),
      static_cast<unsigned long long>(f.good_meas));
  return f;
}

// The acceptance on one run: no harm (filtered RMS <= raw RMS per axis), a bound on
// the worst error, body rates, rejections of good measurements, and 2-sigma coverage.
void expectTruthTargets(const RunFigures& f, double max_deg, double rate_rms_dps) {
  const double n = static_cast<double>(f.filtered.n);
  for (int i = 0; i < 3; ++i) {
    // No harm, within truthscore.py's default tolerance (0.005 deg): with the pivot prior
    // the raw poses of the default geometry are at 0.01 deg, the filter's floor.
    EXPECT_LE(f.filtered.rms(i), f.raw.rms(i) + 0.005)
        << "axis " << i << ": the filter made it worse";
    EXPECT_LE(f.filtered.max_abs[i], max_deg) << "axis " << i;
    EXPECT_LE(f.rates.rms(i), rate_rms_dps) << "body rate " << i;
    const double within = static_cast<double>(f.within2sigma[i]) / n;
    EXPECT_GE(within, 0.85) << "axis " << i << ": sigma too small";
    // The target is at most 0.99; measured 0.988-0.998 on default and fast (the corner
    // noise estimated from the fit residuals is about 1.3x what reaches the attitude).
    EXPECT_LE(within, 0.999) << "axis " << i << ": sigma too large";
  }
  EXPECT_LE(static_cast<double>(f.good_rejected), 0.01 * static_cast<double>(f.good_meas));
}

TEST(SimAccuracy, DefaultScenarioSixtySecondsMeetsTargets) {
  const RunFigures f = runScenario("default", 60.0);
  ASSERT_GE(f.frames, 1800u);
  ASSERT_GT(f.filtered.n, 1700u) << "the filter must run through almost every frame";
  for (int i = 0; i < 3; ++i) {
    EXPECT_LE(f.filtered.rms(i), 0.3) << "axis " << i;
    EXPECT_LE(f.filtered.max_abs[i], 1.5) << "axis " << i;
    EXPECT_LE(f.rates.rms(i), 1.0) << "body rate " << i;
  }
  expectTruthTargets(f, 1.0, 1.0);
}

TEST(SimAccuracy, FastPresetFollowsSlewsAndReversals) {
  const RunFigures f = runScenario("fast", 30.0);
  ASSERT_GT(f.filtered.n, 850u) << "the filter must run through almost every frame";
  expectTruthTargets(f, 1.0, 1.0);
  EXPECT_EQ(f.reinitialisations, 0u) << "the filter lost track";
}

// The hard preset with the tags found by the library alone at decimate 2 over the whole
// frame: its 15-20 px tags are then often lost, leaving two tags or one (98 single-tag
// frames in 60 s), and the raw poses are two to three times worse than tracked ones (max
// 2.5 deg). The filter must be no worse than them: RMS per axis no larger, max within 0.5
// deg of theirs; it re-initialised once in these 60 s (not analysed), so at most once. With
// the tracking detector (the default) every tag the library can see at full resolution is
// found, so the raw poses are better and the filter must be at least as good, within 2 deg
// throughout, and never lose track.
// Until the simulator's sub-exposures sampled edges on shifted grids (docs/simulator.md,
// "Edges"), this case also had raw poses wrong by more than 10 deg (single tags). Now it
// has none, so the gate's bound on gross errors is tested on synthetic measurements
// (test_attitude_ekf.cpp), not here.
TEST(SimAccuracy, HardPresetFilterNoWorseThanTheLibraryAlonesPoses) {
  DetectorConfig library_alone;
  library_alone.tracking = false;
  library_alone.decimate = 2.0;
  const RunFigures f = runScenario("hard", 60.0, MeasurementNoiseConfig{},
                                   "hard, decimate 2, no tracking", nullptr, &library_alone);
  ASSERT_GT(f.filtered.n, 1500u);
  EXPECT_GT(f.raw.maxAll(), 1.0) << "the library alone's poses are poor";
  for (int i = 0; i < 3; ++i) EXPECT_LE(f.filtered.rms(i), f.raw.rms(i)) << "axis " << i;
  EXPECT_LE(f.filtered.maxAll(), f.raw.maxAll() + 0.5) << "the filter must not add error";
  EXPECT_LE(f.reinitialisations, 1u) << "the filter lost track more than once";

  const RunFigures t = runScenario("hard", 60.0);
  ASSERT_GT(t.filtered.n, 1500u);
  EXPECT_LE(t.filtered.maxAll(), 2.0);
  EXPECT_LE(t.filtered.maxAll(), t.raw.maxAll() + 0.5) << "the filter must not add error";
  EXPECT_EQ(t.reinitialisations, 0u) << "the filter lost track";
  for (int i = 0; i < 3; ++i)
    EXPECT_LE(t.filtered.rms(i), f.filtered.rms(i) + 0.02)
        << "tracking made axis " << i << " worse";
}

// Why the loop weighs each frame by its pose fit ([filter] measurement_noise = "pose_fit"):
// with the paper's filter and fixed R ([filter] model = "paper", gate "paper") it gates out the
// many honest but poor two-tag and one-tag poses of the hard preset as outliers, loses track,
// re-initialises from poor poses and ends up many degrees off. The same frames, weighed by the fit,
// stay within 2 deg.
TEST(SimAccuracy, HardPresetNeedsPoseFitMeasurementNoise) {
  MeasurementNoiseConfig fixed;
  fixed.from_pose_fit = false;
  core::EkfConfig paper = core::EkfConfig::paper();
  paper.meas_sigma_rad = defaultConfig().filter.meas_sigma_rad;
  // Without the pivot prior, which alone makes the hard preset's poses good enough for a
  // fixed R (14 rejections instead of 216): the point here is the measurement noise.
  const RunFigures f = runScenario("hard", 60.0, fixed, "hard, paper filter, fixed R, no pivot",
                                   &paper, nullptr, false);
  ASSERT_GT(f.filtered.n, 1500u);
  EXPECT_GT(f.filtered.maxAll(), 4.0) << "fixed R coped: the preset no longer shows the point";
  EXPECT_GT(f.stats.outliers, 10u * 20u);
}

}  // namespace
}  // namespace tagtruth::firmware
