#include "tagtruth/platform/sim/motion_profile.hpp"

#include <cmath>

namespace tagtruth::platform::sim {
namespace {

using core::deg2rad;
using core::kPi;

double wobbleValue(const std::array<Wobble, kMaxWobbleTerms>& terms, std::size_t n, double t) {
  double v = 0.0;
  for (std::size_t i = 0; i < n; ++i)
    v += terms[i].amplitude_rad *
         std::sin(2.0 * kPi * terms[i].frequency_hz * t + terms[i].phase_rad);
  return v;
}

double wobbleRate(const std::array<Wobble, kMaxWobbleTerms>& terms, std::size_t n, double t) {
  double v = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = 2.0 * kPi * terms[i].frequency_hz;
    v += terms[i].amplitude_rad * w * std::cos(w * t + terms[i].phase_rad);
  }
  return v;
}

void addSegment(MotionSpec& s, double duration_s, double rate_dps) {
  if (s.yaw_segment_count >= kMaxYawSegments) return;
  s.yaw_segments[s.yaw_segment_count++] = {duration_s, deg2rad(rate_dps)};
}

// The yaw schedule shared by the presets (deg/s, s). Starts at 30 deg so that the 30 deg/s
// slew crosses +-180 deg; the -20 deg/s leg is the reversal, and the +30 -> -30 deg/s ramp
// passes through zero rate without stopping.
MotionSpec paperYawSchedule() {
  MotionSpec s;
  s.initial_yaw_rad = deg2rad(30.0);
  addSegment(s, 3.0, 0.0);  // pause: the filter settles
  addSegment(s, 2.0, 10.0);
  addSegment(s, 5.0, 10.0);
  addSegment(s, 3.0, 30.0);
  addSegment(s, 6.0, 30.0);  // 150 -> 330 deg: through +-180
  addSegment(s, 3.0, 0.0);
  addSegment(s, 3.0, 0.0);    // pause
  addSegment(s, 3.0, -20.0);  // reversal
  addSegment(s, 8.0, -20.0);
  addSegment(s, 3.0, 0.0);
  addSegment(s, 2.0, 0.0);
  addSegment(s, 4.0, 30.0);
  addSegment(s, 4.0, 30.0);
  addSegment(s, 6.0, -30.0);  // +30 -> -30 deg/s straight through zero
  addSegment(s, 3.0, -30.0);
  addSegment(s, 4.0, 0.0);
  addSegment(s, 4.0, 0.0);
  return s;
}

}  // namespace

core::Vec3 bodyRatesFromEulerRates(const core::Euler321& e, const core::Vec3& euler_rates) {
  const double sphi = std::sin(e.roll), cphi = std::cos(e.roll);
  const double sth = std::sin(e.pitch), cth = std::cos(e.pitch);
  const double dphi = euler_rates.x(), dth = euler_rates.y(), dpsi = euler_rates.z();
  return {dphi - sth * dpsi, cphi * dth + sphi * cth * dpsi, -sphi * dth + cphi * cth * dpsi};
}

MotionProfile::MotionProfile() : MotionProfile(paperManeuvers()) {}

MotionProfile::MotionProfile(const MotionSpec& spec) : spec_(spec) {
  double t = 0.0, yaw = spec_.initial_yaw_rad, rate = 0.0;
  for (std::size_t i = 0; i < spec_.yaw_segment_count; ++i) {
    segment_start_s_[i] = t;
    segment_start_yaw_[i] = yaw;
    segment_start_rate_[i] = rate;
    const YawSegment& seg = spec_.yaw_segments[i];
    // Integral of the half-cosine ramp over the whole segment: the mean of both rates.
    yaw += 0.5 * (rate + seg.rate_rad_s) * seg.duration_s;
    t += seg.duration_s;
    rate = seg.rate_rad_s;
  }
  const std::size_t n = spec_.yaw_segment_count;
  segment_start_s_[n] = t;
  segment_start_yaw_[n] = yaw;
  segment_start_rate_[n] = rate;
  period_s_ = t;
  repeats_ = period_s_ > 0.0 && std::abs(rate) < 1e-12;
}

MotionProfile MotionProfile::paperManeuvers() {
  MotionSpec s = paperYawSchedule();
  // A balanced testbed still wobbles: a small static tilt and three slow, incommensurate
  // sinusoids per axis (peaks about 4 deg, far inside the 15 deg tower limits).
  s.roll_offset_rad = deg2rad(0.5);
  s.roll = {{{deg2rad(2.2), 0.043, 0.3}, {deg2rad(1.0), 0.11, 1.9}, {deg2rad(0.4), 0.29, 4.0}}};
  s.roll_terms = 3;
  s.pitch_offset_rad = deg2rad(-0.8);
  s.pitch = {{{deg2rad(1.8), 0.037, 2.2}, {deg2rad(1.2), 0.083, 0.7}, {deg2rad(0.4), 0.23, 5.1}}};
  s.pitch_terms = 3;
  return MotionProfile(s);
}

MotionProfile MotionProfile::vigorousManeuvers() {
  MotionSpec s = paperYawSchedule();
  s.roll_offset_rad = deg2rad(1.0);
  s.roll = {{{deg2rad(4.5), 0.043, 0.3}, {deg2rad(2.0), 0.11, 1.9}, {deg2rad(0.8), 0.29, 4.0}}};
  s.roll_terms = 3;
  s.pitch_offset_rad = deg2rad(-1.0);
  s.pitch = {{{deg2rad(3.8), 0.037, 2.2}, {deg2rad(2.4), 0.083, 0.7}, {deg2rad(0.8), 0.23, 5.1}}};
  s.pitch_terms = 3;
  return MotionProfile(s);
}

MotionProfile MotionProfile::fastManeuvers() {
  MotionSpec s;
  s.initial_yaw_rad = deg2rad(-20.0);
  // Half-cosine ramps: peak acceleration = change of rate * pi / (2 * duration).
  addSegment(s, 1.0, 0.0);
  addSegment(s, 1.5, 60.0);  // 62.8 deg/s^2
  addSegment(s, 3.0, 60.0);
  addSegment(s, 3.0, -60.0);  // reversal, 62.8 deg/s^2
  addSegment(s, 2.0, -60.0);
  addSegment(s, 2.5, 45.0);  // 66.0 deg/s^2
  addSegment(s, 2.0, 45.0);
  addSegment(s, 2.0, -45.0);  // 70.7 deg/s^2
  addSegment(s, 1.5, -45.0);
  addSegment(s, 1.2, 0.0);  // 58.9 deg/s^2
  addSegment(s, 1.0, 0.0);
  // Roll: 4.5 deg at 0.55 Hz (53.7 deg/s^2) on a slow drift; pitch: 3 deg at 0.45 Hz and
  // 1 deg at 0.9 Hz (24 + 32 deg/s^2).
  s.roll_offset_rad = deg2rad(0.5);
  s.roll = {{{deg2rad(4.5), 0.55, 0.4}, {deg2rad(0.8), 0.07, 2.0}}};
  s.roll_terms = 2;
  s.pitch_offset_rad = deg2rad(-0.5);
  s.pitch = {{{deg2rad(3.0), 0.45, 1.3}, {deg2rad(1.0), 0.9, 0.2}}};
  s.pitch_terms = 2;
  return MotionProfile(s);
}

MotionProfile MotionProfile::stationary(const core::Euler321& attitude) {
  MotionSpec s;
  s.initial_yaw_rad = attitude.yaw;
  s.roll_offset_rad = attitude.roll;
  s.pitch_offset_rad = attitude.pitch;
  return MotionProfile(s);
}

void MotionProfile::yawAt(double t_s, double& yaw, double& rate) const {
  if (t_s <= 0.0 || spec_.yaw_segment_count == 0) {
    yaw = spec_.initial_yaw_rad;
    rate = 0.0;
    return;
  }
  double t = t_s;
  double yaw_offset = 0.0;
  const std::size_t n = spec_.yaw_segment_count;
  if (t >= period_s_) {
    if (repeats_) {
      const double passes = std::floor(t / period_s_);
      t -= passes * period_s_;
      yaw_offset = passes * (segment_start_yaw_[n] - spec_.initial_yaw_rad);
    } else {
      rate = segment_start_rate_[n];
      yaw = segment_start_yaw_[n] + rate * (t - period_s_);
      return;
    }
  }
  std::size_t i = 0;
  while (i + 1 < n && t >= segment_start_s_[i + 1]) ++i;
  const double a = segment_start_rate_[i];
  const double b = spec_.yaw_segments[i].rate_rad_s;
  const double d = spec_.yaw_segments[i].duration_s;
  const double tau = t - segment_start_s_[i];
  const double w = kPi / d;
  rate = a + 0.5 * (b - a) * (1.0 - std::cos(w * tau));
  yaw =
      yaw_offset + segment_start_yaw_[i] + a * tau + 0.5 * (b - a) * (tau - std::sin(w * tau) / w);
}

Truth MotionProfile::at(double t_s) const {
  Truth truth;
  truth.t_s = t_s;
  double yaw = 0.0, yaw_rate = 0.0;
  yawAt(t_s, yaw, yaw_rate);
  truth.attitude.roll = spec_.roll_offset_rad + wobbleValue(spec_.roll, spec_.roll_terms, t_s);
  truth.attitude.pitch = spec_.pitch_offset_rad + wobbleValue(spec_.pitch, spec_.pitch_terms, t_s);
  truth.attitude.yaw = core::wrapAngle(yaw);
  truth.euler_rates = {wobbleRate(spec_.roll, spec_.roll_terms, t_s),
                       wobbleRate(spec_.pitch, spec_.pitch_terms, t_s), yaw_rate};
  truth.body_rates = bodyRatesFromEulerRates(truth.attitude, truth.euler_rates);
  return truth;
}

}  // namespace tagtruth::platform::sim
