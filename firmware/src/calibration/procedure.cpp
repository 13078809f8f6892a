#include "calibration/procedure.hpp"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "calibration/calibration_store_access.hpp"

namespace tagtruth::firmware {

std::vector<PlacementSpec> towerPlacements() {
  std::vector<PlacementSpec> out;
  for (int k = 0; k < kTowerSlots; ++k) out.push_back({0.0, 0.0, kTowerSlotYawDeg * k});
  return out;
}

int towerSlotOf(const PlacementSpec& p) {
  return static_cast<int>(std::lround(p.yaw_deg / kTowerSlotYawDeg));
}

PlateCapturer::PlateCapturer(const core::TagLayout& plate, const core::CameraIntrinsics& K,
                             TagDetector& detector)
    : plate_(plate), K_(K), detector_(detector) {}

PlateCapture PlateCapturer::capture(hal::Camera& camera, const CaptureRequest& request) {
  PlateCapture c;
  const int frames = request.frames;
  const int settle = request.settle;
  std::vector<core::Mat3> poses;
  poses.reserve(static_cast<std::size_t>(frames));
  double tag_sum = 0.0, reproj_sum = 0.0;
  int timeouts = 0;
  for (int i = 0; i < settle + frames;) {
    hal::Frame f;
    const hal::Status s = camera.acquire(f, 1000);
    if (s == hal::Status::kTimeout && ++timeouts < 10) continue;
    if (s == hal::Status::kEndOfStream) {
      if (request.stop_at_end) break;
      c.problem = "the camera source ended after " + std::to_string(c.frames) +
                  " of this placement's " + std::to_string(frames) + " frames";
      return c;
    }
    if (s == hal::Status::kSkipped) {  // a bad replay file: it still counts in its run
      if (i++ >= settle) ++c.frames;
      continue;
    }
    if (s != hal::Status::kOk) {
      c.problem = std::string("camera: ") + hal::statusName(s) + ": " + camera.lastError();
      return c;
    }
    timeouts = 0;
    if (i++ < settle) {
      camera.release(f);
      continue;
    }
    ++c.frames;
    detector_.detect(f, dets_);
    camera.release(f);
    int seen = 0;
    for (const core::TagDetection& d : dets_)
      if (plate_.find(d.id) != nullptr) ++seen;
    tag_sum += seen;
    core::BodyPoseResult pose;
    if (seen > 0 && solver_.solve(K_, plate_, dets_, nullptr, pose)) {
      poses.push_back(pose.R_CB);  // the plate is the body: R_CB is R_CP
      reproj_sum += pose.reprojection_rms_px;
    }
    if (progress_) {
      core::RotationMean m;
      const bool have = core::averageRotations(poses, m);
      progress_({c.frames, frames, seen, plate_.size(), poses.size(),
                 have ? core::rad2deg(m.rms_spread_rad) : 0.0});
    }
  }
  c.posed = static_cast<int>(poses.size());
  c.mean_tags = c.frames > 0 ? tag_sum / c.frames : 0.0;
  if (c.frames == 0) {
    c.problem = "no frames";
    return c;
  }
  if (c.posed < std::max(1, static_cast<int>(std::ceil(kMinPoseFraction * c.frames)))) {
    char buf[200];
    std::snprintf(buf, sizeof(buf),
                  "plate not seen: pose in %d of %d frames (%.1f of %zu plate tags per frame)",
                  c.posed, c.frames, c.mean_tags, plate_.size());
    c.problem = buf;
    return c;
  }
  core::RotationMean m;
  if (!core::averageRotations(poses, m)) {
    c.problem = "pose average failed";
    return c;
  }
  c.R_CP = m.mean;
  c.spread_deg = core::rad2deg(m.rms_spread_rad);
  c.max_spread_deg = core::rad2deg(m.max_spread_rad);
  c.reprojection_px = reproj_sum / c.posed;
  c.ok = true;
  return c;
}

PlacementSolve solvePlacements(const std::vector<PlacementSpec>& specs,
                               const std::vector<PlateCapture>& captures,
                               const core::ExtrinsicCalibrationOptions& options) {
  PlacementSolve out;
  std::vector<core::PlacementObservation> obs;
  for (std::size_t i = 0; i < specs.size() && i < captures.size(); ++i) {
    if (!captures[i].ok) {
      out.missing.push_back(i);
      continue;
    }
    core::PlacementObservation o;
    o.R_IP =
        core::plateAttitudeFromDegrees(specs[i].roll_deg, specs[i].pitch_deg, specs[i].yaw_deg);
    o.R_CP = captures[i].R_CP;
    obs.push_back(o);
    out.used.push_back(i);
  }
  out.status = core::solveExtrinsicCalibration(obs, options, out.result);
  if (out.status == core::CalibrationSolveStatus::kOk ||
      out.status == core::CalibrationSolveStatus::kDisagreement)
    for (std::size_t j = 0; j < out.result.count; ++j)
      if (out.result.placements[j].disagrees) out.disagreeing.push_back(out.used[j]);
  return out;
}

core::CalibrationRecord buildCalibrationRecord(const std::vector<PlacementSpec>& specs,
                                               const std::vector<PlateCapture>& captures,
                                               const PlacementSolve& solve,
                                               const core::CameraIntrinsics& K,
                                               const RecordProvenance& provenance) {
  core::CalibrationRecord record;
  const core::ExtrinsicCalibrationResult& result = solve.result;
  record.has_extrinsics = true;
  record.R_IC = result.R_IC;
  record.has_intrinsics = true;
  record.intrinsics = K;
  record.rms_deg = result.rms_deg;
  record.time_unix_s = provenance.time_unix_s;
  std::size_t j = 0;
  for (std::size_t i = 0; i < specs.size() && j < core::kMaxRecordPlacements; ++i) {
    if (!captures[i].ok) continue;
    core::RecordPlacement& p = record.placements[j];
    p.plate_attitude_deg = {specs[i].roll_deg, specs[i].pitch_deg, specs[i].yaw_deg};
    p.residual_deg = result.placements[j].residual_deg;
    p.loo_residual_deg = result.placements[j].loo_residual_deg;
    p.frames = static_cast<std::uint16_t>(std::min(captures[i].posed, 65535));
    p.tags = static_cast<std::uint16_t>(std::lround(captures[i].mean_tags));
    ++j;
  }
  record.placement_count = j;
  (void)record.camera.assign(provenance.camera.c_str());
  (void)record.tool_version.assign(provenance.tool_version.c_str());
  (void)record.intrinsics_source.assign(provenance.intrinsics_source.c_str());
  return record;
}

bool checkStoreWritable(const std::string& store, std::string& error) {
  if (store.rfind("mtd:", 0) == 0) return true;
  const std::filesystem::path p(store);
  const std::string dir = p.has_parent_path() ? p.parent_path().string() : std::string(".");
  const bool exists = ::access(store.c_str(), F_OK) == 0;
  if (exists ? ::access(store.c_str(), W_OK) != 0 : ::access(dir.c_str(), W_OK) != 0) {
    error = "cannot write the calibration store " + (exists ? store : dir) + ": " +
            std::strerror(errno);
    return false;
  }
  return true;
}

const char* calibrationOutcomeName(CalibrationOutcome o) {
  switch (o) {
    case CalibrationOutcome::kSaved:
      return "saved";
    case CalibrationOutcome::kSolved:
      return "solved";
    case CalibrationOutcome::kStoreNotWritable:
      return "store not writable";
    case CalibrationOutcome::kTooFewPlacements:
      return "too few placements";
    case CalibrationOutcome::kPlacementFailed:
      return "placement failed";
    case CalibrationOutcome::kTooFewPoses:
      return "too few placements with a pose";
    case CalibrationOutcome::kDegenerate:
      return "degenerate";
    case CalibrationOutcome::kDisagreement:
      return "placements disagree";
    case CalibrationOutcome::kStoreWriteFailed:
      return "store write failed";
  }
  return "?";
}

CalibrationRun runCalibration(const CalibrationRequest& request, const core::TagLayout& plate,
                              const core::CameraIntrinsics& K, TagDetector& detector,
                              hal::Camera& camera, const PlacementDriver& driver,
                              const hal::Clock& clock) {
  CalibrationRun run;
  const std::vector<PlacementSpec>& specs = request.placements;
  if (!request.store.empty() && !checkStoreWritable(request.store, run.message)) {
    run.outcome = CalibrationOutcome::kStoreNotWritable;
    return run;
  }
  if (specs.size() < request.solve.min_placements ||
      specs.size() > core::kMaxCalibrationPlacements) {
    run.outcome = CalibrationOutcome::kTooFewPlacements;
    run.message = std::to_string(specs.size()) + " placements given; " +
                  std::to_string(request.solve.min_placements) + " to " +
                  std::to_string(core::kMaxCalibrationPlacements) + " are needed";
    return run;
  }
  PlateCapturer capturer(plate, K, detector);
  for (std::size_t i = 0; i < specs.size(); ++i) {
    if (driver) driver(i, specs[i]);
    run.captures.push_back(capturer.capture(camera, request.capture));
  }
  run.solve = solvePlacements(specs, run.captures, request.solve);
  switch (run.solve.status) {
    case core::CalibrationSolveStatus::kTooFewPlacements:
      run.outcome = CalibrationOutcome::kTooFewPoses;
      run.message = "only " + std::to_string(run.solve.used.size()) +
                    " placements gave a plate pose (at least " +
                    std::to_string(request.solve.min_placements) + " needed)";
      return run;
    case core::CalibrationSolveStatus::kDegenerate:
      run.outcome = CalibrationOutcome::kDegenerate;
      run.message = core::calibrationSolveStatusName(run.solve.status);
      return run;
    case core::CalibrationSolveStatus::kDisagreement:
      run.outcome = CalibrationOutcome::kDisagreement;
      run.message = "some placements disagree";
      return run;
    case core::CalibrationSolveStatus::kOk:
      break;
  }
  if (!run.solve.missing.empty()) {
    const std::size_t i = run.solve.missing.front();
    run.outcome = CalibrationOutcome::kPlacementFailed;
    run.message = "placement " + std::to_string(i + 1) + ": " + run.captures[i].problem;
    return run;
  }
  RecordProvenance provenance = request.provenance;
  provenance.time_unix_s = clock.wallNs() / 1000000000;
  run.record = buildCalibrationRecord(specs, run.captures, run.solve, K, provenance);
  if (request.store.empty()) {
    run.outcome = CalibrationOutcome::kSolved;
    return run;
  }
  if (!writeCalibrationRecord(request.store, run.record, run.message)) {
    run.outcome = CalibrationOutcome::kStoreWriteFailed;
    return run;
  }
  run.outcome = CalibrationOutcome::kSaved;
  return run;
}

}  // namespace tagtruth::firmware
