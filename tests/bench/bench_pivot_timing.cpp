// Measures, on the simulated testbed (rendered frames, the real AprilTag detector, the
// whole pipeline, not in real time), what the air bearing's pivot prior and the
// rolling-shutter correction do to the per-frame pose:
//   - pivot: the hard preset (most frames from one or two tags) with [pivot] off and on,
//     the raw attitude error split by the number of tags used, the learnt pivot against
//     the simulator's (it turns about B's origin, the origin of I: p_B = 0,
//     p_C = -R_IC^T p_I_camera), and the frames the watch flagged (none should be);
//   - rolling shutter: a preset rendered with a 25 ms readout, solved without and with
//     [camera] readout_s (the simulator renders what readout_s says; the correction is
//     switched off by zeroing the pipeline's copy).
// Not a Google Benchmark: one run prints the table. Usage: bench_pivot_timing [seconds]
// (default 40).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>

#include "app/system.hpp"
#include "config/config.hpp"
#include "loop/pipeline.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"
#include "tagtruth/platform/sim/scenario.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"

namespace {

using namespace tagtruth;

struct Rms {
  double sq[3] = {0, 0, 0};
  double max = 0.0;
  long n = 0;
  void add(const core::Vec3& e) {
    for (int i = 0; i < 3; ++i) sq[i] += e[i] * e[i];
    max = std::max(max, e.cwiseAbs().maxCoeff());
    ++n;
  }
  double rms(int i) const { return n ? std::sqrt(sq[i] / static_cast<double>(n)) : NAN; }
};

core::Vec3 errorDeg(const core::Euler321& a, const core::Euler321& b) {
  return core::Vec3(core::rad2deg(core::wrapAngle(a.roll - b.roll)),
                    core::rad2deg(core::wrapAngle(a.pitch - b.pitch)),
                    core::rad2deg(core::wrapAngle(a.yaw - b.yaw)));
}

struct Run {
  Rms raw_by_tags[3];  // 1, 2, 3+ tags
  Rms raw, filtered;
  long prior_frames = 0;
  long moved_frames = 0;
};

void print(const char* label, const Run& r) {
  std::printf(
      "%-28s raw RMS r/p/y %.3f %.3f %.3f deg (max %.2f, %ld frames); filtered %.3f %.3f "
      "%.3f\n",
      label, r.raw.rms(0), r.raw.rms(1), r.raw.rms(2), r.raw.max, r.raw.n, r.filtered.rms(0),
      r.filtered.rms(1), r.filtered.rms(2));
  const char* names[3] = {"1 tag", "2 tags", "3+ tags"};
  for (int k = 0; k < 3; ++k)
    if (r.raw_by_tags[k].n > 0)
      std::printf("%-28s   %-7s raw RMS %.3f %.3f %.3f deg (max %.2f, %ld frames)\n", "", names[k],
                  r.raw_by_tags[k].rms(0), r.raw_by_tags[k].rms(1), r.raw_by_tags[k].rms(2),
                  r.raw_by_tags[k].max, r.raw_by_tags[k].n);
  std::printf("%-28s   pose with the pivot prior in %ld frames, pivot flagged moved in %ld\n", "",
              r.prior_frames, r.moved_frames);
}

Run runSim(const char* preset, double seconds, bool pivot, double readout_render_s,
           bool correct_readout, std::FILE* pivot_log) {
  firmware::Config config = firmware::defaultConfig();
  config.camera.preset = preset;
  config.camera.readout_s = readout_render_s;
  config.pivot.enabled = pivot;
  firmware::RunSetup setup;
  setup.realtime = false;
  setup.max_frames =
      static_cast<std::uint64_t>(std::llround(seconds * firmware::cameraFps(config)));
  firmware::PipelineParts parts;
  std::string banner, error;
  Run run;
  if (!firmware::makePipelineParts(config, setup, parts, banner, error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    std::exit(1);
  }
  if (!correct_readout) parts.readout_s = 0.0;
  platform::SystemClock clock;
  std::unique_ptr<firmware::Pipeline> p =
      firmware::Pipeline::create(std::move(parts), clock, error);
  if (!p || !p->start(error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    std::exit(1);
  }
  p->setLog(pivot_log);
  auto* sim = dynamic_cast<platform::sim::SimCamera*>(&p->camera());
  for (;;) {
    const firmware::StepResult r = p->step(1000);
    if (r == firmware::StepResult::kEndOfStream) break;
    if (r != firmware::StepResult::kFrame) continue;
    const core::AttitudeSample& s = p->lastSample();
    const platform::sim::Truth truth = sim->truthForSequence(s.sequence);
    if (truth.t_s < 1.0) continue;
    if ((s.flags & core::kFlagPivotMoved) != 0) ++run.moved_frames;
    if ((s.flags & core::kFlagPivotPrior) != 0) ++run.prior_frames;
    if (s.has_measurement) {
      const core::Vec3 e = errorDeg(s.measured, truth.attitude);
      run.raw.add(e);
      run.raw_by_tags[std::clamp<int>(s.tags_used, 1, 3) - 1].add(e);
    }
    if ((s.flags & core::kFlagFilterInitialised) != 0)
      run.filtered.add(errorDeg(s.attitude, truth.attitude));
  }
  p->stop();
  if (pivot) {
    const platform::sim::TestbedScenario sc = firmware::simScenario(config);
    const core::Vec3 p_C_true = -(sc.R_IC.transpose() * sc.p_I_camera);
    std::printf("  truth: p_B [0 0 0] m, p_C [%.4f %.4f %.4f] m; ", p_C_true.x(), p_C_true.y(),
                p_C_true.z());
    p->printPivot(stdout);
  }
  return run;
}

}  // namespace

int main(int argc, char** argv) {
  const double seconds = argc > 1 ? std::atof(argv[1]) : 40.0;
  std::printf("bench_pivot_timing: %.0f s per run, simulated testbed, not in real time\n\n",
              seconds);
  std::printf("pivot prior, hard preset:\n");
  print("hard, [pivot] off", runSim("hard", seconds, false, 0.0, false, nullptr));
  print("hard, [pivot] on", runSim("hard", seconds, true, 0.0, false, stdout));
  std::printf("\npivot prior, default preset:\n");
  print("default, [pivot] off", runSim("default", seconds, false, 0.0, false, nullptr));
  print("default, [pivot] on", runSim("default", seconds, true, 0.0, false, stdout));
  std::printf("\nrolling shutter, rendered with a 25 ms readout ([pivot] off):\n");
  print("default, not corrected", runSim("default", seconds, false, 0.025, false, nullptr));
  print("default, readout_s = 0.025", runSim("default", seconds, false, 0.025, true, nullptr));
  print("hard, not corrected", runSim("hard", seconds, false, 0.025, false, nullptr));
  print("hard, readout_s = 0.025", runSim("hard", seconds, false, 0.025, true, nullptr));
  return 0;
}
