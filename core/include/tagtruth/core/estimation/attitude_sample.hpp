// One processed frame: what the loop hands to every output (CSV, telemetry, live view).
#pragma once

#include <cstdint>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::core {

// Status flags carried by every output. Bit values are part of the telemetry format.
enum AttitudeFlags : std::uint32_t {
  kFlagFilterInitialised = 1u << 0,
  kFlagMeasurementUsed = 1u << 1,
  kFlagOutlierRejected = 1u << 2,
  kFlagNoTagsSeen = 1u << 3,
  kFlagCalibrated = 1u << 4,  // attitude is in the inertial frame I (else camera frame)
  // The air bearing's pivot (core/pivot_estimator.hpp): this frame's pose used the pivot
  // prior; the pivot moved (a moved camera or a bumped testbed: poses disagree with what
  // was learnt), set from the detection until the pivot is learnt again.
  kFlagPivotPrior = 1u << 5,
  kFlagPivotMoved = 1u << 6,
  // The filter dropped its state or restarted in this frame (a gap, lost track or a
  // recovery; docs/filter.md "The attitude filter"): estimates before and after do not link.
  kFlagReinitialised = 1u << 7,
};

// The tracking detector's state for a frame (firmware TrackingState, same numbers).
enum SampleTracking : std::uint8_t {
  kTrackingSearching = 0,  // no prediction, or only the full-frame search found tags
  kTrackingTracked = 1,    // tags found where the filter predicted them
  kTrackingLost = 2,       // a prediction, but no tag found
};

struct AttitudeSample {
  std::uint64_t sequence = 0;        // camera frame sequence number
  std::int64_t capture_time_ns = 0;  // capture timestamp, CLOCK_MONOTONIC
  // The same instant in Unix time (ns; 0: unknown): the source's own (replay's
  // timestamps.csv utc_s) or the loop clock mapped to UTC.
  std::int64_t capture_utc_ns = 0;
  std::int64_t send_time_ns = 0;  // filled by the output at send time, CLOCK_MONOTONIC
  // The time of the estimate: mid-exposure plus [camera] time_offset_s (the CSV's t_s).
  std::int64_t mid_exposure_ns = 0;
  std::int64_t acquired_time_ns = 0;  // when the loop took the frame, CLOCK_MONOTONIC

  Euler321 attitude;                     // filtered R_IB as 3-2-1 Euler angles (rad)
  Vec3 euler_rates = Vec3::Zero();       // d/dt [roll pitch yaw] (rad/s), eq. 1
  Vec3 body_rates = Vec3::Zero();        // [p q r] in B (rad/s)
  Vec3 sigma_attitude = Vec3::Zero();    // 1-sigma of roll, pitch, yaw (rad)
  Vec3 sigma_body_rates = Vec3::Zero();  // 1-sigma of p, q, r (rad/s)
  // Of [roll pitch yaw] (rad^2), full: the filter's own covariance plus
  // systematic_covariance plus the carried error (core::carriedCovariance of
  // carried_fraction and carried_reference); sigma_attitude is its diagonal's root.
  Mat3 attitude_covariance = Mat3::Zero();
  // The part of attitude_covariance that is a bias the measurements share, which the
  // filter cannot average away and so is not in its R: the pivot prior's own uncertainty
  // as the latest measurement carried it (BodyPoseResult::systematic_rotation_cov, in the
  // Euler angles). Zero without the pivot prior.
  Mat3 systematic_covariance = Mat3::Zero();
  // The fraction of the measurement error that carries over from frame to frame
  // (core::CarriedErrorEstimator; 0 when off) and the R it applies to: the latest
  // measurement's, held through frames without one. The fixed-lag smoother adds
  // carriedCovariance(carried_fraction, carried_reference, its own P) to its covariance;
  // the replay smoother uses carried_reference with a fraction of its own.
  double carried_fraction = 0.0;
  Mat3 carried_reference = Mat3::Zero();
  Mat3 rate_covariance = Mat3::Zero();  // of [p q r] ((rad/s)^2), full
  Quat q_IB = Quat::Identity();

  bool has_measurement = false;  // a body pose was measured in this frame
  Euler321 measured;             // the raw measurement (rad), valid if has_measurement
  std::uint32_t flags = 0;
  std::uint16_t tags_used = 0;
  double reprojection_rms_px = 0.0;
  Vec3 meas_sigma = Vec3::Zero();       // sqrt(diag R) of the measurement (rad), if has_measurement
  Mat3 meas_covariance = Mat3::Zero();  // R (rad^2), if has_measurement
  bool meas_strong = false;             // AttitudeMeasurement::strong, if has_measurement
  // Normalised innovation squared r^T S^-1 r of the measurement against the prediction
  // (chi-square with 3 dof for a consistent filter); valid when nis_valid.
  double nis = 0.0;
  bool nis_valid = false;
  std::uint8_t pivot_state = 0;  // core::PivotState: 0 learning, 1 locked, 2 moved
  std::uint8_t tracking_state = kTrackingSearching;  // SampleTracking
  std::uint32_t reinitialisations = 0;               // the filter's re-initialisations so far
};

}  // namespace tagtruth::core
