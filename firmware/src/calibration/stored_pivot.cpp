#include "calibration/stored_pivot.hpp"

#include <cstdio>

#include "calibration/calibration_store_access.hpp"

namespace tagtruth::firmware {

bool storedPivotApplies(const Config& config, const ResolvedCalibration& calibration,
                        bool replaying) {
  return config.pivot.enabled && config.pivot.use_store && !config.pivot.body_m && !replaying &&
         calibration.source == ResolvedCalibration::Source::kStore && calibration.stored &&
         calibration.stored->pivot;
}

PivotKeep keepLearntPivot(const Config& config, const ResolvedCalibration& calibration,
                          const core::PivotEstimator& pivot, std::int64_t now_unix_s,
                          std::string& message) {
  message.clear();
  if (!config.pivot.enabled || !config.pivot.use_store ||
      calibration.source != ResolvedCalibration::Source::kStore || !calibration.stored)
    return PivotKeep::kNotApplicable;
  const std::string& store = config.calibration.store;
  if (pivot.known()) {
    message = config.pivot.body_m
                  ? "pivot: given by [pivot] body_m, camera_m; the store is unchanged"
                  : "pivot: the stored pivot held for the whole run (this run's own fit never "
                    "tighter); the store is unchanged";
    return PivotKeep::kNothingNew;
  }
  if (pivot.state() != core::PivotState::kLocked) {
    message = std::string("pivot: none locked in this run (") +
              core::pivotStateName(pivot.state()) + "); the store is unchanged";
    return PivotKeep::kNothingNew;
  }
  core::CalibrationRecord record;
  std::uint64_t sequence = 0;
  std::string read_message;
  if (readCalibrationRecord(store, record, read_message, &sequence) != StoreReadResult::kOk) {
    message = "pivot: not kept in the calibration store: " + read_message;
    return PivotKeep::kFailed;
  }
  if (sequence != calibration.stored->sequence || !record.has_extrinsics) {
    message =
        "pivot: not kept: the store's record is no longer the one this run started with "
        "(sequence " +
        std::to_string(calibration.stored->sequence) + ", now " + std::to_string(sequence) +
        ": calibrated meanwhile?)";
    return PivotKeep::kNothingNew;
  }
  record.has_pivot = true;
  record.pivot.p_B = pivot.pivotInBody();
  record.pivot.p_C = pivot.pivotInCamera();
  record.pivot.cov = 0.5 * (pivot.covariance() + pivot.covariance().transpose());
  record.pivot.learnt_unix_s = now_unix_s;
  record.pivot.frames = static_cast<std::uint16_t>(pivot.framesInFit());
  std::string write_message;
  if (!writeCalibrationRecord(store, record, write_message)) {
    message = "pivot: not kept in the calibration store: " + write_message;
    return PivotKeep::kFailed;
  }
  const core::Vec3 sb = pivot.sigmaBody() * 1e3, sc = pivot.sigmaCamera() * 1e3;
  char sigmas[128];
  std::snprintf(sigmas, sizeof(sigmas), "sigma p_B %.2f %.2f %.2f mm, p_C %.2f %.2f %.2f mm",
                sb.x(), sb.y(), sb.z(), sc.x(), sc.y(), sc.z());
  message = std::string("pivot: kept in the calibration store (") + sigmas + "; " + write_message +
            "): the next start holds it from its first frame";
  if (pivot.moves() != 0)
    message +=
        "; it was learnt after the pivot moved: if the camera moved, calibrate again "
        "(tagtruth calibrate)";
  return PivotKeep::kStored;
}

}  // namespace tagtruth::firmware
