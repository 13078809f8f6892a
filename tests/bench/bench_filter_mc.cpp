// Rendered Monte-Carlo runs of the whole pipeline per simulator preset (DESIGN.md "Honest
// sigma"): for each preset, runs with different imaging seeds (sensor noise, background
// texture) and start times within the manoeuvre schedule, each through detection, pose,
// the default filter, and the replay smoother. Prints, for the filter and the smoother:
// the mean attitude NEES (3 for an honest sigma), the fraction of errors within 1/2/3
// sigma (68.3 / 95.4 / 99.7 % for a Gaussian), RMS and max error, body-rate RMS; and the
// raw measurement RMS beside them. A figure harness, not a test: it asserts nothing.
//
//   bench_filter_mc [RUNS [SECONDS [PRESET...]]]      defaults: 20 runs, 20 s, all presets
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "config.hpp"
#include "pipeline.hpp"
#include "smoothing/run_smoother.hpp"
#include "tagtruth/core/rotation.hpp"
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

bool runOnce(const std::string& preset, int run, double seconds, Figures& filtered, Figures& smoothed,
             double raw_sq[3], std::uint64_t& raw_n) {
  firmware::Config config = firmware::defaultConfig();
  config.camera.preset = preset;
  platform::sim::TestbedScenario scenario = firmware::simScenario(config);
  scenario.imaging.seed = 1000u + static_cast<std::uint32_t>(run);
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
  platform::sim::SimCameraOptions o;
  o.max_frames = frames;
  auto camera = std::make_unique<platform::sim::SimCamera>(scenario, o);
  platform::sim::SimCamera* sim = camera.get();
  parts.camera = std::move(camera);
  platform::SystemClock clock;
  std::unique_ptr<firmware::Pipeline> p = firmware::Pipeline::create(std::move(parts), clock, error);
  if (!p || !p->start(error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return false;
  }
  firmware::RunRecorder recorder;
  recorder.reserve(frames);
  p->addObserver(&recorder);
  std::vector<platform::sim::Truth> truth;
  truth.reserve(frames);
  for (;;) {
    const firmware::StepResult r = p->step(1000);
    if (r == firmware::StepResult::kEndOfStream) break;
    if (r != firmware::StepResult::kFrame) continue;
    truth.push_back(sim->truthForSequence(p->lastSample().sequence));
  }
  p->stop();
  firmware::SmoothingStats stats;
  const std::vector<firmware::SmoothedEstimate> s =
      firmware::smoothRun(recorder.frames(), p->ekf().config(), stats);
  for (std::size_t i = 0; i < truth.size() && i < s.size(); ++i) {
    if (truth[i].t_s < 1.0) continue;  // convergence
    const core::AttitudeSample& a = recorder.frames()[i].sample;
    if (a.has_measurement) {
      const core::Vec3 e = angleError(a.measured, truth[i].attitude);
      for (int k = 0; k < 3; ++k) raw_sq[k] += core::rad2deg(e[k]) * core::rad2deg(e[k]);
      ++raw_n;
    }
    if ((a.flags & core::kFlagFilterInitialised) != 0)
      filtered.add(angleError(a.attitude, truth[i].attitude), a.attitude_covariance,
                   a.body_rates - truth[i].body_rates);
    if (s[i].valid)
      smoothed.add(angleError(s[i].attitude, truth[i].attitude), s[i].attitude_covariance,
                   s[i].body_rates - truth[i].body_rates);
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  const int runs = argc > 1 ? std::atoi(argv[1]) : 20;
  const double seconds = argc > 2 ? std::atof(argv[2]) : 20.0;
  std::vector<std::string> presets;
  for (int i = 3; i < argc; ++i) presets.emplace_back(argv[i]);
  if (presets.empty()) presets = {"default", "fast", "hard"};
  for (const std::string& preset : presets) {
    Figures filtered, smoothed;
    double raw_sq[3] = {0, 0, 0};
    std::uint64_t raw_n = 0;
    for (int run = 0; run < runs; ++run)
      if (!runOnce(preset, run, seconds, filtered, smoothed, raw_sq, raw_n)) return 1;
    const double m = static_cast<double>(raw_n);
    std::printf("preset %s: %d rendered runs of %.0f s, default configuration; raw RMS %.3f %.3f %.3f deg\n",
                preset.c_str(), runs, seconds, std::sqrt(raw_sq[0] / m), std::sqrt(raw_sq[1] / m),
                std::sqrt(raw_sq[2] / m));
    filtered.print("filter");
    smoothed.print("smoother");
    std::fflush(stdout);
  }
  return 0;
}
