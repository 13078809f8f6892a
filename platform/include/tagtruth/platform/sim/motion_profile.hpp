// The simulated air-bearing testbed's motion (the paper's Sec. V manoeuvres): yaw slews up
// to 30 deg/s with smooth cosine rate ramps, pauses and reversals, yaw passing through
// +-180 deg, and a slow roll/pitch wobble of a few degrees, well inside the tower's 15 deg
// limits. Everything is a closed-form function of time: deterministic, exact derivatives.
#pragma once

#include <array>
#include <cstddef>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::platform::sim {

// Ground truth of the testbed at one instant.
struct Truth {
  double t_s = 0.0;
  core::Euler321 attitude;                      // R_IB, 3-2-1, yaw wrapped to (-pi, pi]
  core::Vec3 body_rates = core::Vec3::Zero();   // p q r in B, rad/s
  core::Vec3 euler_rates = core::Vec3::Zero();  // roll, pitch, yaw rates, rad/s
};

// One piece of the yaw-rate schedule: the rate moves from the previous segment's rate to
// rate_rad_s along a half cosine over duration_s (jerk-bounded ends, no rate steps). A
// segment with the same rate as the previous one is a hold; rate 0 held is a pause.
struct YawSegment {
  double duration_s = 0.0;
  double rate_rad_s = 0.0;
};

// One term of the roll or pitch wobble: amplitude * sin(2 pi f t + phase).
struct Wobble {
  double amplitude_rad = 0.0;
  double frequency_hz = 0.0;
  double phase_rad = 0.0;
};

inline constexpr std::size_t kMaxYawSegments = 32;
inline constexpr std::size_t kMaxWobbleTerms = 4;

struct MotionSpec {
  double initial_yaw_rad = 0.0;
  std::array<YawSegment, kMaxYawSegments> yaw_segments{};
  std::size_t yaw_segment_count = 0;
  double roll_offset_rad = 0.0;
  double pitch_offset_rad = 0.0;
  std::array<Wobble, kMaxWobbleTerms> roll{};
  std::size_t roll_terms = 0;
  std::array<Wobble, kMaxWobbleTerms> pitch{};
  std::size_t pitch_terms = 0;
};

class MotionProfile {
 public:
  // The default manoeuvre set (paperManeuvers()).
  MotionProfile();
  // The yaw schedule starts at rate 0 at t = 0 and holds yaw before that. If it ends at
  // rate 0 it repeats (yaw keeps accumulating); otherwise the last rate is held.
  explicit MotionProfile(const MotionSpec& spec);

  // About 68 s: pause, slew to 10 deg/s, speed up to 30 deg/s (crossing +-180), stop,
  // reverse at -20 deg/s, then +30 -> -30 deg/s straight through zero, stop; roll and
  // pitch wobble of up to about 4 deg from three slow sinusoids each.
  [[nodiscard]] static MotionProfile paperManeuvers();
  // A harsher variant for the hard preset: same yaw schedule, wobble up to about 8 deg.
  [[nodiscard]] static MotionProfile vigorousManeuvers();
  // Fast slews for the fast preset, a 20.7 s schedule that repeats: yaw rates up to
  // +-60 deg/s with reversals straight through zero (peak yaw accelerations 59-71 deg/s^2),
  // a roll and pitch wobble of up to about 5 deg with accelerations up to about 60 deg/s^2.
  [[nodiscard]] static MotionProfile fastManeuvers();
  // The testbed at rest at one attitude (calibration, static tests).
  [[nodiscard]] static MotionProfile stationary(const core::Euler321& attitude);

  [[nodiscard]] Truth at(double t_s) const;
  // Length of one pass of the yaw schedule.
  [[nodiscard]] double schedulePeriod_s() const { return period_s_; }
  [[nodiscard]] const MotionSpec& spec() const { return spec_; }

 private:
  // Yaw (unwrapped) and yaw rate at t.
  void yawAt(double t_s, double& yaw, double& rate) const;

  MotionSpec spec_;
  std::array<double, kMaxYawSegments + 1> segment_start_s_{};
  std::array<double, kMaxYawSegments + 1> segment_start_yaw_{};
  std::array<double, kMaxYawSegments + 1> segment_start_rate_{};
  double period_s_ = 0.0;
  bool repeats_ = false;
};

// Body rates from Euler angle rates: the inverse of the kinematics of DESIGN.md (paper
// eq. 1): p = phi' - sin(theta) psi', q = cos(phi) theta' + sin(phi) cos(theta) psi',
// r = -sin(phi) theta' + cos(phi) cos(theta) psi'.
[[nodiscard]] core::Vec3 bodyRatesFromEulerRates(const core::Euler321& e,
                                                 const core::Vec3& euler_rates);

}  // namespace tagtruth::platform::sim
