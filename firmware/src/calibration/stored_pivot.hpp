// The air bearing's pivot kept in the calibration store beside the calibration it was
// learnt with (core/calibration_record.hpp, payload version 2), so that a later start
// holds it from its first frame instead of learning it again over the first seconds of
// motion (DESIGN.md "Use what the facility fixes"; docs/frames-and-pose.md "The pivot
// prior").
//
// - `tagtruth run` with the calibration from the store and `[pivot] use_store = true`
//   (the default) holds the stored pivot as given ([pivot] body_m, camera_m and
//   covariance_m2 do the same by hand): used from the first frame, watched, a move flagged
//   and the pivot then learnt again.
// - At the end of such a run, a pivot the run learnt itself (none was stored, or the
//   stored one was flagged moved) and locked is written into the record the run started
//   with. A record saved meanwhile (a new calibration) is left alone.
// - `tagtruth calibrate` and `calib import-intrinsics` write records without it: a new
//   camera placement or new intrinsics move the pivot in C. `calib forget-pivot` drops it.
// - `tagtruth replay` never holds it: a recording is processed on its own frames (its
//   `--smooth` second pass holds the pivot learnt over the whole recording).
#pragma once

#include <cstdint>
#include <string>

#include "calibration/calibration_resolve.hpp"
#include "config/config.hpp"
#include "tagtruth/core/estimation/pivot_estimator.hpp"

namespace tagtruth::firmware {

// True when a start with this configuration and calibration holds the stored pivot.
// replaying: the loop processes a recording (`tagtruth replay`, [camera] source = "replay").
[[nodiscard]] bool storedPivotApplies(const Config& config, const ResolvedCalibration& calibration,
                                      bool replaying);

enum class PivotKeep {
  kNotApplicable,  // pivot off, use_store off, or the calibration not from the store
  kNothingNew,     // the run held the stored or a given pivot, or learnt none it locked
  kStored,         // the run's learnt pivot is now in the store
  kFailed,         // it could not be written (message says why)
};

// At the end of a run: keeps the pivot it learnt and locked in the record it started with.
// message: one line for the operator (empty for kNotApplicable).
[[nodiscard]] PivotKeep keepLearntPivot(const Config& config,
                                        const ResolvedCalibration& calibration,
                                        const core::PivotEstimator& pivot, std::int64_t now_unix_s,
                                        std::string& message);

}  // namespace tagtruth::firmware
