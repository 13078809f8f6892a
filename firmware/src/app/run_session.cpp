// tagtruth run after its options: the real-time loop with the live page, the raw
// recording, real-time scheduling and the systemd notifications around it.
#include "app/run_session.hpp"

#include <algorithm>
#include <atomic>
#include <csignal>
#include <cstdio>
#include <memory>
#include <string>

#include "app/system.hpp"
#include "app/systemd_notify.hpp"
#include "calibration/stored_pivot.hpp"
#include "liveview/live_observer.hpp"
#include "liveview/live_view.hpp"
#include "logging/run_metadata.hpp"
#include "loop/pipeline.hpp"
#include "outputs/output_set.hpp"
#include "recording/raw_recorder.hpp"

namespace tagtruth::firmware {

namespace {

// Set by SIGINT, SIGTERM, SIGHUP (the terminal or ssh session closed) and SIGPIPE (the
// reader of stdout went away, `| head`); the loop checks it every frame and then stops
// cleanly, closing the CSV log and any recording. A second SIGINT/SIGTERM/SIGHUP while
// stopping restores the default action, so a stuck process still dies. SIGPIPE never
// does: it comes again at every later write to the closed pipe, not from the operator.
std::atomic<bool> g_stop_requested{false};

extern "C" void onStopSignal(int signal_number) {
  if (g_stop_requested.exchange(true) && signal_number != SIGPIPE) {
    std::signal(signal_number, SIG_DFL);
    std::raise(signal_number);
  }
}

// Feeds the systemd watchdog while the loop iterates and keeps `systemctl status` current.
// Runs on the loop thread: fixed buffers, no allocation.
class SystemdLoopListener final : public LoopListener {
 public:
  SystemdLoopListener(SystemdNotifier& notifier, const Pipeline& pipeline)
      : notifier_(notifier), pipeline_(pipeline) {}

  void onStep(StepResult result, std::int64_t now_ns) override {
    // A camera error ends the loop; every other result is the loop doing its job (an
    // unplugged camera is handled inside it, predict-only, with the device reopened).
    notifier_.feedIfHealthy(result == StepResult::kError ? 0 : 1, now_ns);
    if (now_ns - last_status_ns_ < 5'000'000'000LL) return;
    last_status_ns_ = now_ns;
    const PipelineStats& st = pipeline_.stats();
    char text[200];
    std::snprintf(
        text, sizeof(text),
        "%llu frames, %llu measured, %llu outliers, %llu dropped, %llu device lost",
        static_cast<unsigned long long>(st.frames), static_cast<unsigned long long>(st.measured),
        static_cast<unsigned long long>(st.outliers), static_cast<unsigned long long>(st.dropped),
        static_cast<unsigned long long>(st.device_lost));
    notifier_.status(text);
  }

 private:
  SystemdNotifier& notifier_;
  const Pipeline& pipeline_;
  std::int64_t last_status_ns_ = 0;
};

}  // namespace

int runSession(const Config& config, const RunSessionOptions& options) {
  std::string error;
  // What a raw recording carries as config.toml: the file as read, or a note that the
  // built-in configuration (which `tagtruth replay` uses without a file) was running.
  std::string config_text =
      options.config_path.empty()
          ? std::string("# tagtruth run without --config: the built-in simulated testbed.\n")
          : config.recording_toml;

  System system(config);
  RunSetup setup;
  setup.realtime = true;
  setup.camera_frame = options.camera_frame;
  setup.csv_path = options.csv_path;
  PipelineParts parts;
  std::string banner;
  if (!system.pipelineParts(setup, parts, banner, error)) {
    std::fprintf(stderr, "tagtruth run: %s\n", error.c_str());
    return kExitFailure;
  }
  // The store's pivot goes into a recording's config.toml, so that its replay starts from it.
  if (parts.description.pivot_origin == PivotOrigin::kStore)
    config_text = recordingTomlWithPivot(config_text, *parts.pivot.body_m, *parts.pivot.camera_m,
                                         parts.pivot.covariance);
  const core::CameraIntrinsics K = parts.intrinsics;
  const ResolvedCalibration calibration = parts.description.calibration;
  hal::Clock& clock = system.clock();
  // LOG.csv.json beside the CSV log (run_metadata.hpp), copied from the parts now.
  std::unique_ptr<RunMetadata> metadata;
  if (!options.csv_path.empty())
    metadata = std::make_unique<RunMetadata>("run", options.csv_path, config, parts);
  std::unique_ptr<Pipeline> pipeline = Pipeline::create(std::move(parts), clock, error);
  if (!pipeline) {
    std::fprintf(stderr, "tagtruth run: %s\n", error.c_str());
    return kExitFailure;
  }
  if (metadata && !metadata->writeStart(*pipeline, clock, error)) {
    std::fprintf(stderr, "tagtruth run: %s\n", error.c_str());
    return kExitFailure;
  }
  std::printf("tagtruth run%s%s\n%s",
              options.config_path.empty() ? " (no --config: built-in simulated testbed)" : " with ",
              options.config_path.c_str(), banner.c_str());

  // The live page. It is the operator's window, not the measurement: if it cannot start
  // (port taken, bad address), say so and run without it.
  std::unique_ptr<LiveView> live;
  std::unique_ptr<LiveViewObserver> live_observer;
  if (config.liveview.enabled) {
    LiveViewConfig lv = config.liveview;
    lv.max_width = std::max(lv.max_width, K.width);
    lv.max_height = std::max(lv.max_height, K.height);
    live = std::make_unique<LiveView>(lv, K, config_text);
    if (live->start(error)) {
      live_observer = std::make_unique<LiveViewObserver>(*live, pipeline.get());
      pipeline->addObserver(live_observer.get());
      const bool any = lv.bind_address == "0.0.0.0" || lv.bind_address == "::";
      const bool v6 = lv.bind_address.find(':') != std::string::npos;
      std::printf("live view: http://%s%s%s:%d/%s\n", v6 ? "[" : "",
                  any ? "localhost" : lv.bind_address.c_str(), v6 ? "]" : "", live->port(),
                  any ? " (and this machine's address: listening on all interfaces)" : "");
      if (lv.token.empty())
        std::printf("live view: no [liveview] token: photo, video and recording buttons are off\n");
    } else {
      std::fprintf(stderr,
                   "tagtruth run: live view not started: %s; running without it "
                   "(--live [ADDR:]PORT for another port, --no-live to silence)\n",
                   error.c_str());
      live.reset();
    }
  }

  // --record DIR: through the live view's recorder when there is one (the page then
  // shows the recording), else a recorder of its own.
  std::unique_ptr<RawRecorder> recorder;
  std::unique_ptr<RawRecordObserver> record_observer;
  if (!options.record_dir.empty()) {
    if (live) {
      const ActionResult r = live->startRaw(options.record_dir);
      if (!r.ok) {
        std::fprintf(stderr, "tagtruth run: --record: %s\n", r.message.c_str());
        return kExitFailure;
      }
    } else {
      recorder = std::make_unique<RawRecorder>(K.width, K.height, 32);
      if (!recorder->start(options.record_dir, config_text, error)) {
        std::fprintf(stderr, "tagtruth run: --record: %s\n", error.c_str());
        return kExitFailure;
      }
      record_observer = std::make_unique<RawRecordObserver>(*recorder);
      pipeline->addObserver(record_observer.get());
    }
    std::printf("recording raw frames into %s\n", options.record_dir.c_str());
  }

  // Real-time scheduling of the loop thread (the capture thread inherits it, then applies
  // [realtime] capture_priority / capture_cpu itself). Failures are reported, not fatal.
  system.applyLoopRealtime(stdout);

  SystemdNotifier notifier = SystemdNotifier::fromEnvironment();
  SystemdLoopListener listener(notifier, *pipeline);
  if (notifier.active()) pipeline->setLoopListener(&listener);
  std::fflush(stdout);

  g_stop_requested.store(false);
  struct sigaction sa {};
  sa.sa_handler = onStopSignal;
  sigemptyset(&sa.sa_mask);
  for (const int signal_number : {SIGINT, SIGTERM, SIGHUP, SIGPIPE})
    sigaction(signal_number, &sa, nullptr);

  // READY=1 once everything is built; the camera starts inside run().
  notifier.ready();
  const std::int64_t t0 = clock.monotonicNs();
  const bool ok = pipeline->run(&g_stop_requested, options.frames, stdout, 0.5, error);
  const double wall_s = static_cast<double>(clock.monotonicNs() - t0) * 1e-9;
  notifier.stopping();
  pipeline->csv().close();
  std::string metadata_error;
  const bool metadata_ok =
      !metadata || metadata->writeStop(*pipeline, clock, pipeline->csv().rows(), metadata_error);
  if (!metadata_ok) std::fprintf(stderr, "tagtruth run: %s\n", metadata_error.c_str());

  const PipelineStats& st = pipeline->stats();
  std::printf(
      "%s: %llu frames in %.1f s (%.1f fps), %llu measured, %llu outliers, %llu dropped, "
      "%llu skipped\n",
      g_stop_requested.load() ? "stopped" : "done", static_cast<unsigned long long>(st.frames),
      wall_s, wall_s > 0 ? static_cast<double>(st.frames) / wall_s : 0.0,
      static_cast<unsigned long long>(st.measured), static_cast<unsigned long long>(st.outliers),
      static_cast<unsigned long long>(st.dropped), static_cast<unsigned long long>(st.skipped));
  if (st.frames > 0) pipeline->printLatency(stdout);
  if (st.frames > 0) pipeline->printPivot(stdout);
  if (st.frames > 0) pipeline->printCarried(stdout);
  if (st.frames > 0) pipeline->printSigmaBudget(stdout);
  // The pivot this run learnt, for the next start (calibration/stored_pivot.hpp).
  std::string pivot_message;
  const PivotKeep kept = keepLearntPivot(config, calibration, pipeline->pivot(),
                                         clock.wallNs() / 1'000'000'000, pivot_message);
  if (kept == PivotKeep::kFailed)
    std::fprintf(stderr, "tagtruth run: %s\n", pivot_message.c_str());
  else if (!pivot_message.empty())
    std::printf("%s\n", pivot_message.c_str());
  if (!options.csv_path.empty())
    std::printf("csv: %llu rows in %s (metadata %s)\n",
                static_cast<unsigned long long>(pipeline->csv().rows()), options.csv_path.c_str(),
                metadata->path().c_str());
  if (pipeline->outputs() != nullptr && pipeline->outputs()->size() > 0)
    pipeline->outputs()->printStats(stdout);

  // Finish the recording: every frame still queued is written before we exit.
  bool record_failed = false;
  if (live) {
    if (!options.record_dir.empty()) {
      const ActionResult r = live->stopRaw();
      // 409: the operator already stopped it from the page (its result was shown there).
      std::printf("record: %s\n", r.message.c_str());
      record_failed = !r.ok && r.http_status != 409;
    }
    live->stop();
  } else if (recorder) {
    const std::uint64_t written = recorder->stop();
    const RawRecorderStatus rs = recorder->status();
    std::printf("record: %llu frames in %s, %llu dropped (writer behind)%s%s\n",
                static_cast<unsigned long long>(written), options.record_dir.c_str(),
                static_cast<unsigned long long>(rs.dropped), rs.error.empty() ? "" : ": ",
                rs.error.c_str());
    record_failed = !rs.error.empty();
  }
  std::fflush(stdout);
  signal(SIGINT, SIG_DFL);
  signal(SIGTERM, SIG_DFL);
  signal(SIGHUP, SIG_DFL);
  // stdout may be a closed pipe: the exit's own flush must not kill us with SIGPIPE.
  signal(SIGPIPE, SIG_IGN);

  if (!ok) {
    std::fprintf(stderr, "tagtruth run: %s\n", error.c_str());
    return kExitFailure;
  }
  return pipeline->csv().writeFailed() || record_failed || !metadata_ok ? kExitFailure : kExitOk;
}

}  // namespace tagtruth::firmware
