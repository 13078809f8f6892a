// A synthetic run for the sigma tests of the filter and the smoothers (no rendering): 30 Hz
// frames of a smooth slew and wobble, one R per run (a random rotation of random sigmas of
// 0.02-0.12 deg), the measurement error AR(1) in time with lag-one correlation rho and
// covariance R at every frame, or the sum of two such parts of different correlation.
#pragma once

#include <Eigen/Cholesky>
#include <cmath>
#include <random>
#include <vector>

#include "tagtruth/core/geometry/rotation.hpp"

namespace tagtruth::testing {

struct Ar1AttitudeRun {
  static constexpr double kFrame = 1.0 / 30.0;
  core::Mat3 R = core::Mat3::Zero();
  std::vector<double> t_s;
  std::vector<core::Vec3> truth;         // roll, pitch, yaw (rad; yaw unwrapped)
  std::vector<core::Euler321> measured;  // truth + error, wrapped
};

// frames frames at t = 1/30, 2/30, ...; draws from rng through n01 (standard normal) and
// u01 (uniform on [0, 1)) in a fixed order, so that runs drawn one after another with the
// same distributions repeat exactly. The error is the sum of two AR(1) parts of covariance
// (1 - slow_share) R with lag-one correlation rho and slow_share R with slow_rho; with
// slow_share 0 the second is not drawn at all.
inline Ar1AttitudeRun makeTwoPartAttitudeRun(std::mt19937& rng,
                                             std::normal_distribution<double>& n01,
                                             std::uniform_real_distribution<double>& u01,
                                             double rho, double slow_rho, double slow_share,
                                             int frames) {
  Ar1AttitudeRun run;
  const core::Vec3 s(core::deg2rad(0.02 + 0.1 * u01(rng)), core::deg2rad(0.02 + 0.1 * u01(rng)),
                     core::deg2rad(0.02 + 0.1 * u01(rng)));
  const core::Mat3 Q = core::rotationFromEuler321(core::Euler321{
      2.0 * core::kPi * u01(rng), 0.5 * core::kPi * (u01(rng) - 0.5), 2.0 * core::kPi * u01(rng)});
  run.R = Q * s.cwiseProduct(s).asDiagonal() * Q.transpose();
  const Eigen::LLT<core::Mat3> llt(run.R);
  const double phase = 2.0 * core::kPi * u01(rng);
  const auto draw = [&] {
    return (llt.matrixL() * core::Vec3(n01(rng), n01(rng), n01(rng))).eval();
  };
  const bool slow = slow_share > 0.0;
  core::Vec3 v = draw();
  core::Vec3 w = slow ? draw() : core::Vec3::Zero();
  for (int k = 1; k <= frames; ++k) {
    const double t = k * Ar1AttitudeRun::kFrame;
    const core::Vec3 truth(core::deg2rad(4.0) * std::sin(0.8 * t + phase),
                           core::deg2rad(3.0) * std::sin(1.1 * t + 2.0 * phase),
                           core::deg2rad(20.0) * t - core::kPi);
    if (k > 1) {
      v = rho * v + std::sqrt(1.0 - rho * rho) * draw();
      if (slow) w = slow_rho * w + std::sqrt(1.0 - slow_rho * slow_rho) * draw();
    }
    const core::Vec3 y = truth + std::sqrt(1.0 - slow_share) * v + std::sqrt(slow_share) * w;
    run.t_s.push_back(t);
    run.truth.push_back(truth);
    run.measured.push_back(core::Euler321{core::wrapAngle(y.x()), y.y(), core::wrapAngle(y.z())});
  }
  return run;
}

// One AR(1) part of lag-one correlation rho and covariance R.
inline Ar1AttitudeRun makeAr1AttitudeRun(std::mt19937& rng, std::normal_distribution<double>& n01,
                                         std::uniform_real_distribution<double>& u01, double rho,
                                         int frames) {
  return makeTwoPartAttitudeRun(rng, n01, u01, rho, 0.0, 0.0, frames);
}

// An estimate's error against the run's truth (rad), angles wrapped.
inline core::Vec3 ar1RunError(const core::Euler321& a, const core::Vec3& truth) {
  return {core::wrapAngle(a.roll - truth.x()), a.pitch - truth.y(),
          core::wrapAngle(a.yaw - truth.z())};
}

}  // namespace tagtruth::testing
