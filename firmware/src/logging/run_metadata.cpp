#include "logging/run_metadata.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <nlohmann/json.hpp>

#include "logging/json_text.hpp"
#include "tagtruth/version.hpp"

namespace tagtruth::firmware {

namespace {

using Json = nlohmann::ordered_json;

// A matrix as its rows.
template <typename Matrix>
Json matrix(const Matrix& M) {
  Json rows = Json::array();
  for (Eigen::Index r = 0; r < M.rows(); ++r) {
    Json row = Json::array();
    for (Eigen::Index c = 0; c < M.cols(); ++c) row.push_back(M(r, c));
    rows.push_back(row);
  }
  return rows;
}

// ISO 8601 UTC with microseconds: 2026-12-16T10:01:02.123456Z.
std::string isoUtc(std::int64_t unix_ns) {
  const std::time_t s = static_cast<std::time_t>(unix_ns / 1'000'000'000);
  std::tm tm{};
  ::gmtime_r(&s, &tm);
  char text[64];
  const std::size_t n = std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%S", &tm);
  std::snprintf(text + n, sizeof text - n, ".%06lldZ",
                static_cast<long long>((unix_ns % 1'000'000'000) / 1000));
  return text;
}

Json syncJson(const hal::ClockSyncState& s) {
  return Json{{"known", s.known},
              {"synchronised", s.synchronised},
              {"estimated_error_s", s.estimated_error_s},
              {"max_error_s", s.max_error_s},
              {"state", s.state},
              {"status", s.status}};
}

const char* calibrationSource(ResolvedCalibration::Source s) {
  switch (s) {
    case ResolvedCalibration::Source::kConfig:
      return "config";
    case ResolvedCalibration::Source::kSimulator:
      return "simulator";
    case ResolvedCalibration::Source::kStore:
      return "store";
    case ResolvedCalibration::Source::kNone:
      return "none";
  }
  return "none";
}

}  // namespace

std::string runMetadataPath(const std::string& csv_path) {
  return csv_path + ".json";
}

RunMetadata::RunMetadata(const std::string& command, const std::string& csv_path,
                         const Config& config, const PipelineParts& parts)
    : command_(command),
      csv_path_(csv_path),
      path_(runMetadataPath(csv_path)),
      config_(config),
      description_(parts.description),
      intrinsics_(parts.intrinsics),
      layout_(parts.layout),
      R_IC_(parts.R_IC),
      calibrated_(parts.calibrated) {}

bool RunMetadata::writeStart(const Pipeline& pipeline, const hal::Clock& clock,
                             std::string& error) {
  start_wall_ns_ = clock.wallNs();
  start_sync_ = clock.syncState();
  start_offset_ns_ = pipeline.wallClock().offsetNs();
  return write(pipeline, clock, false, 0, error);
}

bool RunMetadata::writeStop(const Pipeline& pipeline, const hal::Clock& clock,
                            std::uint64_t csv_rows, std::string& error) {
  return write(pipeline, clock, true, csv_rows, error);
}

bool RunMetadata::write(const Pipeline& pipeline, const hal::Clock& clock, bool stopped,
                        std::uint64_t csv_rows, std::string& error) {
  Json j;
  j["format"] = "tagtruth-run-metadata";
  j["format_version"] = kRunMetadataVersion;
  j["state"] = stopped ? "stopped" : "running";
  j["software"] = {{"name", "tagtruth"}, {"version", kVersion}};
  j["command"] = command_;
  j["csv"] = csv_path_;
  // The configuration as parsed, written back by the TOML library without the live
  // view's token (config.cpp, the same text a recording's config.toml holds).
  j["configuration"] = {{"file", config_.path.empty() ? Json(nullptr) : Json(config_.path)},
                        {"toml", config_.recording_toml}};

  const ResolvedCalibration& cal = description_.calibration;
  Json c;
  c["calibrated"] = calibrated_;
  c["source"] = calibrationSource(cal.source);
  c["origin"] = cal.origin;
  const bool from_store = cal.source == ResolvedCalibration::Source::kStore && cal.stored;
  c["store"] = from_store ? Json(config_.calibration.store) : Json(nullptr);
  c["sequence"] = from_store ? Json(cal.stored->sequence) : Json(nullptr);
  c["time_unix_s"] = from_store ? Json(cal.stored->time_unix_s) : Json(nullptr);
  c["time_utc"] =
      from_store ? Json(isoUtc(cal.stored->time_unix_s * 1'000'000'000)) : Json(nullptr);
  c["rms_deg"] = from_store ? Json(cal.stored->rms_deg) : Json(nullptr);
  c["camera"] = from_store ? Json(cal.stored->camera) : Json(nullptr);
  c["R_IC"] = matrix(R_IC_);
  j["calibration"] = c;

  const core::CameraIntrinsics& K = intrinsics_;
  j["intrinsics"] = {{"width", K.width},
                     {"height", K.height},
                     {"fx", K.fx},
                     {"fy", K.fy},
                     {"cx", K.cx},
                     {"cy", K.cy},
                     {"distortion", K.distortion},
                     {"source", description_.intrinsics_origin}};
  Json tags = Json::array();
  for (const core::TagPlacement& t : layout_)
    tags.push_back({{"id", t.id},
                    {"size_m", t.size_m},
                    {"position_m", {t.p_B.x(), t.p_B.y(), t.p_B.z()}},
                    {"R_body_tag", matrix(t.R_BT)}});
  j["tags"] = tags;
  j["tag_family"] = config_.detector.family;
  j["camera"] = {{"source", config_.camera.source}, {"description", description_.camera}};

  const std::int64_t now_ns = clock.wallNs();
  j["start_utc"] = isoUtc(start_wall_ns_);
  j["start_unix_s"] = static_cast<double>(start_wall_ns_) * 1e-9;
  j["stop_utc"] = stopped ? Json(isoUtc(now_ns)) : Json(nullptr);
  j["stop_unix_s"] = stopped ? Json(static_cast<double>(now_ns) * 1e-9) : Json(nullptr);

  const PipelineStats& st = pipeline.stats();
  j["counts"] = {{"frames", st.frames},   {"measured", st.measured}, {"outliers", st.outliers},
                 {"dropped", st.dropped}, {"skipped", st.skipped},   {"csv_rows", csv_rows}};

  // The pivot as the run left it: learnt (or given) with its covariance, so that it can be
  // reused, and how the smoothed columns were made.
  const core::PivotEstimator& pivot = pipeline.pivot();
  Json pv;
  pv["state"] = core::pivotStateName(pivot.state());
  pv["given"] = pivot.known();
  pv["origin"] = pivotOriginName(description_.pivot_origin);
  pv["moves"] = pivot.moves();
  if (pivot.fitted()) {
    const core::Vec3& b = pivot.pivotInBody();
    const core::Vec3& pc = pivot.pivotInCamera();
    pv["p_B_m"] = {b.x(), b.y(), b.z()};
    pv["p_C_m"] = {pc.x(), pc.y(), pc.z()};
    pv["covariance_m2"] = matrix(pivot.covariance());
  } else {
    pv["p_B_m"] = pv["p_C_m"] = pv["covariance_m2"] = nullptr;
  }
  j["pivot"] = pv;
  j["smoothing"] = smoothing_.empty() ? Json(nullptr) : Json(smoothing_);
  if (has_time_offset_) {
    const TimeOffset& t = time_offset_;
    j["time_offset"] = {
        {"rate_log", t.rate_log},
        {"estimated_s", t.ok ? Json(t.offset_s) : Json(nullptr)},
        {"sigma_s", t.ok ? Json(t.sigma_s) : Json(nullptr)},
        {"frames", t.frames},
        {"camera_time_offset_s", t.ok ? Json(t.time_offset_s) : Json(nullptr)},
        {"halves_s", t.halves ? Json{t.halves_s[0], t.halves_s[1]} : Json(nullptr)},
        {"halves_apart_sigma", t.halves ? Json(t.halves_apart_sigma) : Json(nullptr)},
        {"error", t.ok ? Json(nullptr) : Json(t.error)}};
  } else {
    j["time_offset"] = nullptr;
  }

  const WallClockMapping& w = pipeline.wallClock();
  Json steps = Json::array();
  for (std::size_t i = 0; i < w.recordedSteps(); ++i)
    steps.push_back({{"t_s", static_cast<double>(w.step(i).monotonic_ns) * 1e-9},
                     {"step_s", static_cast<double>(w.step(i).step_ns) * 1e-9}});
  j["clock"] = {
      {"start", syncJson(start_sync_)},
      {"stop", stopped ? syncJson(clock.syncState()) : Json(nullptr)},
      {"utc_source", pipeline.captureOnLoopClock() ? "loop clock mapped to UTC"
                                                   : "the frames' own (recording's utc_s), if any"},
      {"offset_start_s", static_cast<double>(start_offset_ns_) * 1e-9},
      {"offset_stop_s", stopped ? Json(static_cast<double>(w.offsetNs()) * 1e-9) : Json(nullptr)},
      {"step_threshold_s", static_cast<double>(WallClockMapping::kStepThresholdNs) * 1e-9},
      {"resample_period_s", static_cast<double>(WallClockMapping::kResamplePeriodNs) * 1e-9},
      {"steps_seen", w.stepCount()},
      {"steps", steps}};
  text_ = jsonText(j, 2) + "\n";

  const std::string tmp = path_ + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (f == nullptr) {
    error = tmp + ": cannot create the run metadata: " + std::strerror(errno);
    return false;
  }
  const bool ok = std::fwrite(text_.data(), 1, text_.size(), f) == text_.size();
  const bool closed = std::fclose(f) == 0;
  if (!ok || !closed || std::rename(tmp.c_str(), path_.c_str()) != 0) {
    error = path_ + ": writing the run metadata failed: " + std::strerror(errno);
    std::remove(tmp.c_str());
    return false;
  }
  return true;
}

}  // namespace tagtruth::firmware
