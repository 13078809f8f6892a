// tagtruth replay DIR [--config FILE] [--csv OUT]: every recorded frame, as fast as it
// goes, deterministically (the filter runs on the recorded capture times).
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "app/args.hpp"
#include "app/commands.hpp"
#include "app/system.hpp"
#include "compare/estimate_log.hpp"
#include "compare/time_offset.hpp"
#include "config/config.hpp"
#include "logging/run_metadata.hpp"
#include "loop/pipeline.hpp"
#include "smoothing/run_smoother.hpp"

namespace tagtruth::firmware {

namespace {

void printReplayHelp(std::FILE* out) {
  std::fprintf(
      out,
      "usage: tagtruth replay DIR [--config FILE] [--csv OUT] [--smooth]\n"
      "                       [--estimate-time-offset RATES.csv [--rates UNIT:P,Q,R]\n"
      "                        [--rates-time NAME] [--rates-clock t_s|utc_s]\n"
      "                        [--offset-search S] [--rate-noise DPS]]\n\n"
      "Processes a folder of recorded frames (8-bit grey or colour PGM/PPM, PNG or\n"
      "JPEG, lexical order; optional timestamps.csv with the header frame,t_s) as\n"
      "fast as possible, and prints a summary. The same folder and configuration\n"
      "always give the same CSV.\n\n"
      "  --config FILE  the configuration of the recording (camera intrinsics, tags,\n"
      "                 [calibration] R_inertial_camera, filter); default DIR/config.toml\n"
      "                 when present, else the built-in simulated testbed's geometry\n"
      "  --csv OUT      write the CSV log (one row per frame, frame = file name), and\n"
      "                 the run metadata to OUT.json\n"
      "  --smooth       also smooth the whole run (Rauch-Tung-Striebel) and add the\n"
      "                 smoothed_* columns to the CSV; outlier decisions are revisited\n"
      "                 against the smoothed estimate (the CSV is written at the end);\n"
      "                 when the run learnt the testbed's pivot and it never moved, the\n"
      "                 frames are solved again with that pivot from the first frame\n"
      "                 and those measurements are smoothed\n"
      "  --estimate-time-offset RATES.csv  estimate the frames' time offset against a\n"
      "                 log of the testbed's body rates on another clock (a gyro; a CSV\n"
      "                 with a header row): prints tau with its sigma, where frame time\n"
      "                 t shows the log's time t + tau, and the [camera] time_offset_s\n"
      "                 that puts the frames on the log's clock; implies --smooth (its\n"
      "                 measurements and outlier decisions are the ones used)\n"
      "  --rates UNIT:P,Q,R  the log's body-rate columns about the body's x, y, z, UNIT\n"
      "                 dps or radps (default dps:p_dps,q_dps,r_dps)\n"
      "  --rates-time NAME   the log's time column, seconds (default t_s)\n"
      "  --rates-clock t_s|utc_s  which of the frames' times the log's are on (default\n"
      "                 t_s, the recording's timestamps.csv t_s)\n"
      "  --offset-search S   tau is searched in +- S seconds (default 0.5)\n"
      "  --rate-noise DPS    the log's white noise per sample, deg/s (default: estimated\n"
      "                 from the log)\n\n"
      "Unreadable, corrupt or wrong-sized images and timestamps that go backwards are\n"
      "reported with the file name, counted and skipped.\n");
}

// The second pass of --smooth (run_smoother.hpp, step 2): the same recording with the
// first pass's pivot held as given; its frames into recorder. False (error set) when it
// could not run.
bool replayWithHeldPivot(const Config& config, const RunSetup& setup, RunRecorder& recorder,
                         std::string& error) {
  System system(config);
  PipelineParts parts;
  std::string banner;
  if (!system.pipelineParts(setup, parts, banner, error)) return false;
  std::unique_ptr<Pipeline> pipeline = Pipeline::create(std::move(parts), system.clock(), error);
  if (!pipeline) return false;
  pipeline->addObserver(&recorder);
  return pipeline->run(nullptr, 0, nullptr, 0.0, error);
}

bool parsePositiveSeconds(const std::string& text, double& out) {
  char* end = nullptr;
  errno = 0;
  out = std::strtod(text.c_str(), &end);
  return end != text.c_str() && *end == '\0' && errno != ERANGE && std::isfinite(out) && out > 0.0;
}

struct TimeOffsetRequest {
  std::string rate_log;
  RateFormat rates{true, {"p_dps", "q_dps", "r_dps"}};  // --rates dps:p_dps,q_dps,r_dps
  std::string time_column = "t_s";
  std::string clock = "t_s";
  TimeOffsetOptions options;
};

// replay --estimate-time-offset, on the frames that were smoothed and their smoothed
// outlier decisions. Prints the estimate (or why not) and fills meta. False when it failed.
bool estimateAndPrintTimeOffset(const TimeOffsetRequest& request,
                                const std::vector<RateSample>& reference,
                                const std::vector<RecordedFrame>& frames,
                                const std::vector<SmoothedEstimate>& smoothed,
                                double configured_offset_s, RunMetadata::TimeOffset& meta) {
  meta.rate_log = request.rate_log;
  std::string error;
  const bool utc = request.clock == "utc_s";
  std::vector<FrameAttitude> attitudes;
  attitudes.reserve(frames.size());
  std::size_t without_utc = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const core::AttitudeSample& s = frames[i].sample;
    FrameAttitude a;
    a.t_s = utc ? frames[i].utc_s : frames[i].t_s;
    a.valid = s.has_measurement && i < smoothed.size() && !smoothed[i].outlier;
    if (utc && !std::isfinite(a.t_s)) {
      a.valid = false;
      ++without_utc;
    }
    a.measured = s.measured;
    a.R = s.meas_covariance;
    attitudes.push_back(a);
  }
  if (utc && without_utc == frames.size())
    error =
        "--rates-clock utc_s: the recording's frames have no utc_s (timestamps.csv "
        "without the column); use --rates-clock t_s";
  TimeOffsetResult r;
  if (error.empty()) {
    r = estimateTimeOffset(attitudes, reference, request.options);
    if (!r.ok) error = r.error;
  }
  meta.frames = r.frames;
  if (!error.empty()) {
    meta.error = error;
    std::fprintf(stderr, "tagtruth replay: --estimate-time-offset: %s\n", error.c_str());
    return false;
  }
  meta.ok = true;
  meta.offset_s = r.offset_s;
  meta.sigma_s = r.sigma_s;
  meta.time_offset_s = configured_offset_s + r.offset_s;
  std::printf(
      "time offset: frame time t shows %s's time t %+.2f ms +- %.2f ms (1 sigma; %zu frames; "
      "from the frames' R and the rates' noise alone +- %.2f ms; the rates' noise %.3f deg/s "
      "per sample, mean NIS %.2f)\n",
      request.rate_log.c_str(), 1e3 * r.offset_s, 1e3 * r.sigma_s, r.frames, 1e3 * r.model_sigma_s,
      core::rad2deg(r.rate_noise), r.mean_nis);
  std::printf("time offset: the rate log's bias at the end of the run %+.4f %+.4f %+.4f deg/s\n",
              core::rad2deg(r.bias.x()), core::rad2deg(r.bias.y()), core::rad2deg(r.bias.z()));
  if (std::isfinite(r.other_maximum_s) && r.other_maximum_drop < 10.0)
    std::printf(
        "time offset: warning: %+.1f ms fits almost as well (log-likelihood %.1f lower): the "
        "motion repeats itself; check the estimate with a shorter --offset-search\n",
        1e3 * r.other_maximum_s, r.other_maximum_drop);
  // The check by halves: errors the sigma does not count differ between them.
  const TimeOffsetHalves halves = estimateTimeOffsetHalves(attitudes, reference, request.options);
  if (halves.ok) {
    meta.halves = true;
    meta.halves_s[0] = halves.first.offset_s;
    meta.halves_s[1] = halves.second.offset_s;
    meta.halves_apart_sigma = halves.difference_sigma;
    std::printf(
        "time offset: each half of the run alone: %+.2f ms +- %.2f ms and %+.2f ms +- %.2f ms, "
        "%.1f sigma apart\n",
        1e3 * halves.first.offset_s, 1e3 * halves.first.sigma_s, 1e3 * halves.second.offset_s,
        1e3 * halves.second.sigma_s, halves.difference_sigma);
    if (halves.difference_sigma > 3.0)
      std::printf(
          "time offset: warning: the halves disagree by more than their sigmas allow: errors "
          "the sigma does not count are at work (pose errors that move with the attitude); "
          "take half their difference, %.2f ms, as the uncertainty, or record a run with "
          "brisker slews\n",
          0.5e3 * std::abs(halves.first.offset_s - halves.second.offset_s));
  } else {
    std::printf("time offset: the halves of the run could not be estimated alone (%s)\n",
                (halves.first.ok ? halves.second.error : halves.first.error).c_str());
  }
  std::printf(
      "time offset: to put the frames on the rate log's clock, set [camera] time_offset_s = "
      "%.6f (now %.6f)\n",
      meta.time_offset_s, configured_offset_s);
  return true;
}

}  // namespace

int cmdReplay(int argc, char** argv) {
  std::string dir, config_path, csv_path;
  bool smooth = false;
  TimeOffsetRequest offset_request;
  std::vector<std::string> dirs;
  ArgParser args("tagtruth replay", " (try tagtruth replay --help)");
  args.help(printReplayHelp)
      .flag({"--smooth"}, smooth)
      .option({"--config"}, config_path)
      .option({"--csv"}, csv_path)
      .option({"--estimate-time-offset"}, offset_request.rate_log)
      .option({"--rates"},
              [&](const std::string&, const std::string& v) -> std::string {
                std::string error;
                return parseRateFormat(v, offset_request.rates, error) ? "" : error;
              })
      .option({"--rates-time"}, offset_request.time_column)
      .option({"--rates-clock"},
              [&](const std::string&, const std::string& v) -> std::string {
                offset_request.clock = v;
                if (v != "t_s" && v != "utc_s")
                  return "--rates-clock: expected t_s or utc_s, got '" + v + "'";
                return "";
              })
      .option({"--offset-search"},
              [&](const std::string&, const std::string& v) -> std::string {
                if (!parsePositiveSeconds(v, offset_request.options.search_s) ||
                    offset_request.options.search_s > 60.0)
                  return "--offset-search: '" + v + "' is not a number of seconds in (0, 60]";
                offset_request.options.step_s =
                    std::min(offset_request.options.step_s, offset_request.options.search_s);
                return "";
              })
      .option({"--rate-noise"},
              [&](const std::string&, const std::string& v) -> std::string {
                double dps = 0.0;
                if (!parsePositiveSeconds(v, dps))
                  return "--rate-noise: '" + v + "' is not a positive number of deg/s";
                offset_request.options.rate_noise = core::deg2rad(dps);
                return "";
              })
      .positionals(dirs, 1, [](const std::vector<std::string>& have, const std::string& extra) {
        return "one folder only (got '" + have[0] + "' and '" + extra + "')";
      });
  int exit_code = kExitOk;
  if (!args.parseOrExit(argc, argv, exit_code)) return exit_code;
  if (!dirs.empty()) dir = dirs[0];
  const bool estimate_offset = !offset_request.rate_log.empty();
  // The rate log is read before the run: a bad one fails at once, not after the replay. A
  // log that cannot be read at all is a runtime failure (exit 1, as for compare); anything
  // wrong inside it is bad input (exit 2).
  std::vector<RateSample> rate_log;
  if (estimate_offset) {
    smooth = true;
    std::string error;
    std::error_code exists_ec;
    if (!std::filesystem::is_regular_file(offset_request.rate_log, exists_ec)) {
      std::fprintf(stderr, "tagtruth replay: --estimate-time-offset: %s: no such file\n",
                   offset_request.rate_log.c_str());
      return kExitFailure;
    }
    if (!readRateLog(offset_request.rate_log, offset_request.time_column, offset_request.rates,
                     rate_log, error)) {
      std::fprintf(stderr, "tagtruth replay: --estimate-time-offset: %s\n", error.c_str());
      return kExitBadConfig;
    }
  }
  if (dir.empty()) {
    std::fprintf(stderr,
                 "tagtruth replay: missing the folder of recorded frames "
                 "(usage: tagtruth replay DIR [--config FILE] [--csv OUT])\n");
    return kExitBadConfig;
  }
  std::error_code ec;
  if (config_path.empty()) {
    const std::filesystem::path recorded = std::filesystem::path(dir) / "config.toml";
    if (std::filesystem::is_regular_file(recorded, ec)) config_path = recorded.string();
  }
  Config config = defaultConfig();
  std::string error;
  if (!config_path.empty()) {
    if (!loadConfig(config_path, config, error)) {
      std::fprintf(stderr, "tagtruth replay: %s\n", error.c_str());
      return kExitBadConfig;
    }
  } else {
    std::fprintf(stderr,
                 "tagtruth replay: no --config and no %s/config.toml: using the "
                 "built-in simulated testbed's camera, tags and calibration\n",
                 dir.c_str());
  }
  RunSetup setup;
  setup.realtime = false;
  setup.replay_directory = dir;
  // Smoothing writes the CSV itself at the end; it is opened now so a bad path fails
  // before the run.
  setup.csv_path = smooth ? std::string() : csv_path;
  CsvLog smoothed_csv;
  if (smooth && !csv_path.empty() && !smoothed_csv.open(csv_path, error, true)) {
    std::fprintf(stderr, "tagtruth replay: %s\n", error.c_str());
    return kExitFailure;
  }
  // A recording is replayed as it was recorded: in the camera frame if there is no
  // calibration at all (camera_frame in the file still decides for run).
  setup.camera_frame = config.calibration.camera_frame;
  System system(config);
  PipelineParts parts;
  std::string banner;
  if (!system.pipelineParts(setup, parts, banner, error)) {
    std::fprintf(stderr, "tagtruth replay: %s\n", error.c_str());
    return kExitFailure;
  }
  hal::Clock& clock = system.clock();
  std::unique_ptr<RunMetadata> metadata;
  if (!csv_path.empty())
    metadata = std::make_unique<RunMetadata>("replay", csv_path, config, parts);
  std::unique_ptr<Pipeline> pipeline = Pipeline::create(std::move(parts), clock, error);
  if (!pipeline) {
    std::fprintf(stderr, "tagtruth replay: %s\n", error.c_str());
    return kExitFailure;
  }
  if (metadata && !metadata->writeStart(*pipeline, clock, error)) {
    std::fprintf(stderr, "tagtruth replay: %s\n", error.c_str());
    return kExitFailure;
  }
  std::fprintf(stderr, "%s", banner.c_str());
  RunRecorder recorder;
  // The detector's columns of each frame, for the smoothed log's forward part.
  class DetectionColumnsRecorder final : public FrameObserver {
   public:
    explicit DetectionColumnsRecorder(const Pipeline& p) : pipeline_(p) {}
    void onFrame(const hal::Frame&, const core::DetectionSet&, const core::BodyPoseResult&,
                 const core::AttitudeSample&) override {
      const TrackingFrame& tf = pipeline_.tracker().lastFrame();
      CsvDetectionColumns d;
      d.tags_tracked = tf.tracked;
      d.full_search = tf.full_search || tf.background_search;
      d.tracking = trackingStateName(tf.state);
      columns.push_back(d);
    }
    std::vector<CsvDetectionColumns> columns;

   private:
    const Pipeline& pipeline_;
  } detection_columns(*pipeline);
  if (smooth) {
    pipeline->addObserver(&recorder);
    pipeline->addObserver(&detection_columns);
  }
  const std::int64_t t0 = clock.monotonicNs();
  const bool ok = pipeline->run(nullptr, 0, nullptr, 0.0, error);
  const double wall_s = static_cast<double>(clock.monotonicNs() - t0) * 1e-9;
  pipeline->csv().close();
  bool offset_failed = false;
  if (smooth) {
    // Step 2 of run_smoother.hpp: the pivot learnt over the whole run, held from the first
    // frame, when the loop learnt one that never moved.
    const std::vector<RecordedFrame>* to_smooth = &recorder.frames();
    std::string how = "one pass: the loop's own measurements";
    RunRecorder second;
    Config held_config = config;
    if (ok && wholeRunPivot(pipeline->pivot(), held_config.pivot)) {
      RunSetup second_setup = setup;
      second_setup.csv_path.clear();
      second.reserve(recorder.frames().size());
      std::string second_error;
      if (!replayWithHeldPivot(held_config, second_setup, second, second_error)) {
        std::fprintf(stderr,
                     "tagtruth replay: the second pass with the learnt pivot failed (%s): "
                     "smoothing the first\n",
                     second_error.c_str());
      } else if (second.frames().size() != recorder.frames().size()) {
        std::fprintf(stderr,
                     "tagtruth replay: the second pass read %zu frames, the first %zu: "
                     "smoothing the first\n",
                     second.frames().size(), recorder.frames().size());
      } else {
        to_smooth = &second.frames();
        how = "second pass: the pivot learnt over the whole run held from the first frame";
        std::printf(
            "smoothed: a second pass held the pivot learnt over the whole run from the first "
            "frame\n");
      }
    }
    if (metadata) metadata->setSmoothing(how);
    SmoothingStats ss;
    const std::vector<SmoothedEstimate> smoothed =
        smoothRun(*to_smooth, pipeline->ekf().config(), ss,
                  SmoothingOptions{pipeline->carriedErrorEnabled()});
    for (std::size_t i = 0; i < smoothed.size(); ++i) {
      const RecordedFrame& f = recorder.frames()[i];
      SmoothedColumns c;
      c.valid = smoothed[i].valid;
      c.attitude = smoothed[i].attitude;
      c.body_rates = smoothed[i].body_rates;
      c.sigma_attitude = smoothed[i].sigma_attitude;
      c.sigma_body_rates = smoothed[i].sigma_body_rates;
      c.outlier = smoothed[i].outlier;
      const CsvDetectionColumns* d =
          i < detection_columns.columns.size() ? &detection_columns.columns[i] : nullptr;
      smoothed_csv.write(f.name.empty() ? nullptr : f.name.c_str(), f.t_s, f.utc_s, f.sample, &c,
                         d);
    }
    smoothed_csv.close();
    std::printf(
        "smoothed: %llu measurements, %llu rejected forward, %llu taken back, %llu newly "
        "rejected, %llu rejected in the smoothed run\n",
        static_cast<unsigned long long>(ss.measurements),
        static_cast<unsigned long long>(ss.forward_outliers),
        static_cast<unsigned long long>(ss.taken_back),
        static_cast<unsigned long long>(ss.newly_rejected),
        static_cast<unsigned long long>(ss.smoothed_outliers));
    if (pipeline->carriedErrorEnabled()) {
      std::printf(
          "smoothed sigma: on average %.0f %% of each measurement's R is shared by the frames "
          "the smoothed estimate averages (learnt from its residuals",
          100.0 * ss.mean_carried_fraction);
      if (std::isfinite(ss.twin_correlation))
        std::printf(", times %.2f: they look like errors of lag-one correlation %.2f",
                    ss.carried_scale, ss.twin_correlation);
      std::printf(")\n");
    }
    if (ss.prior_frames > 0) {
      const core::Vec3 m = ss.prior_rotation_mean_C * core::kDegPerRad;
      const core::Vec3 sm = ss.prior_rotation_sigma_C * core::kDegPerRad;
      std::printf(
          "smoothed sigma: the pivot prior turns the %llu measurements that used it by [%+.4f "
          "%+.4f %+.4f] deg in C on average from the image-only poses (sigma of that mean "
          "%.4f %.4f %.4f deg, T^2 %.1f); up to %.4f deg added\n",
          static_cast<unsigned long long>(ss.prior_frames), m.x(), m.y(), m.z(), sm.x(), sm.y(),
          sm.z(), ss.prior_t2, core::rad2deg(ss.prior_added_rad));
    }
    if (ss.smoothed_frames > 0) {
      const SmoothingStats::SigmaBudget& b = ss.budget;
      const auto deg = [](const core::Vec3& v) { return v * core::kDegPerRad; };
      const core::Vec3 s = deg(b.smoothing), p = deg(b.pivot), c = deg(b.carried), r = deg(b.prior);
      std::printf(
          "smoothed sigma budget (RMS over the frames, roll/pitch/yaw deg): smoothing %.4f "
          "%.4f %.4f, pivot %.4f %.4f %.4f, carried %.4f %.4f %.4f, prior disagreement %.4f "
          "%.4f %.4f\n",
          s.x(), s.y(), s.z(), p.x(), p.y(), p.z(), c.x(), c.y(), c.z(), r.x(), r.y(), r.z());
    }
    if (estimate_offset) {
      RunMetadata::TimeOffset t;
      offset_failed = !estimateAndPrintTimeOffset(offset_request, rate_log, *to_smooth, smoothed,
                                                  config.camera.time_offset_s, t);
      if (metadata) metadata->setTimeOffset(t);
    }
  }
  const PipelineStats& st = pipeline->stats();
  std::printf(
      "replay %s: %llu frames, %llu measured, %llu outliers, %llu skipped, %.1f fps "
      "(%.2f s)\n",
      dir.c_str(), static_cast<unsigned long long>(st.frames),
      static_cast<unsigned long long>(st.measured), static_cast<unsigned long long>(st.outliers),
      static_cast<unsigned long long>(st.skipped),
      wall_s > 0 ? static_cast<double>(st.frames) / wall_s : 0.0, wall_s);
  pipeline->printPivot(stdout);
  pipeline->printCarried(stdout);
  pipeline->printSigmaBudget(stdout);
  CsvLog& written = smooth ? smoothed_csv : pipeline->csv();
  if (metadata && !metadata->writeStop(*pipeline, clock, written.rows(), error)) {
    std::fprintf(stderr, "tagtruth replay: %s\n", error.c_str());
    return kExitFailure;
  }
  if (!csv_path.empty())
    std::printf("csv: %llu rows in %s (metadata %s)\n",
                static_cast<unsigned long long>(written.rows()), csv_path.c_str(),
                metadata->path().c_str());
  if (!ok) {
    std::fprintf(stderr, "tagtruth replay: %s\n", error.c_str());
    return kExitFailure;
  }
  if (st.frames == 0) {
    std::fprintf(stderr, "tagtruth replay: no frame of %s could be read\n", dir.c_str());
    return kExitFailure;
  }
  return written.writeFailed() || offset_failed ? kExitFailure : kExitOk;
}

}  // namespace tagtruth::firmware
