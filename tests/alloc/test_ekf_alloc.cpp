// No heap in the per-frame path (STYLE.md "Fixed allocation"): the allocation counter's positive
// control, then the attitude EKF (the default filter, whose paths include the
// least-squares (re)initialisation, the look-back and the recovery, and the paper's) over
// 10,000 steps with zero allocations, checked twice:
// by counting operator new / malloc calls, and by Eigen's own EIGEN_RUNTIME_NO_MALLOC
// check.
//
// EIGEN_RUNTIME_NO_MALLOC changes Eigen's inline functions, so the EKF's sources are
// compiled into this file with it (below) instead of being taken from tagtruth_core, which
// is built without it: mixing both versions of the same inline functions would break the
// one-definition rule, and the check might silently be the unchecked copy. The link
// proves that no object of the core library with the same symbols was pulled in (it would
// be a duplicate definition). eigen_assert is routed to a counter so the check also works
// in the release build, where NDEBUG disables assert().
#include <cstdint>

namespace {
std::uint64_t gEigenAssertFailures = 0;
}  // namespace
#define EIGEN_RUNTIME_NO_MALLOC
#define eigen_assert(x)               \
  do {                                \
    if (!(x)) ++gEigenAssertFailures; \
  } while (false)

#include <Eigen/Core>

// The EKF and everything it calls, compiled with the checks above.
// clang-format off
#include "../../core/src/estimation/attitude_ekf.cpp"
#include "../../core/src/estimation/mm_euler_attitude.cpp"
#include "../../core/src/estimation/outlier_gate.cpp"
#include "../../core/src/estimation/rigid_body_model.cpp"
#include "../../core/src/geometry/rotation.cpp"
// clang-format on

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <memory>
#include <random>
#include <vector>

#include "alloc_counter.hpp"

using namespace tagtruth::core;
using tagtruth::testing::AllocationScope;

namespace {

// Keeps the optimiser from removing an allocation whose result is unused.
template <typename T>
void keep(T&& value) {
  asm volatile("" : : "g"(&value) : "memory");
}

}  // namespace

TEST(AllocCounter, CountsOperatorNewVectorAndMalloc) {
  {
    AllocationScope scope;
    auto p = std::make_unique<int>(42);
    keep(p);
    EXPECT_GE(scope.allocations(), 1u);
  }
  {
    AllocationScope scope;
    std::vector<double> v;
    v.push_back(1.0);
    keep(v);
    EXPECT_GE(scope.allocations(), 1u);
  }
  {
    AllocationScope scope;
    void* volatile m = std::malloc(64);
    std::free(m);
    EXPECT_EQ(scope.allocations(), 1u);
  }
  {
    AllocationScope scope;
    void* volatile m = std::calloc(4, 16);
    m = std::realloc(m, 256);
    std::free(m);
    EXPECT_EQ(scope.allocations(), 2u);
  }
  {
    AllocationScope scope;
    int x = 3;
    keep(x);
    EXPECT_EQ(scope.allocations(), 0u);
  }
}

TEST(AllocCounter, EigenRuntimeNoMallocCheckIsLive) {
  // Positive control for the Eigen check: a dynamic-size matrix trips it.
  const std::uint64_t before = gEigenAssertFailures;
  Eigen::internal::set_is_malloc_allowed(false);
  {
    Eigen::MatrixXd m(10, 10);
    m.setZero();
    keep(m);
  }
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_GT(gEigenAssertFailures, before);
}

namespace {

struct AllocRun {
  std::uint64_t allocations = 0, eigen_failures = 0;
  std::uint64_t used = 0, outliers = 0, stale = 0, predicted_only = 0;
  std::uint32_t reinitialisations = 0, recoveries = 0, revocations = 0;
  double sink = 0.0;
};

AllocRun runTenThousandSteps(const EkfConfig& config) {
  // Everything the loop needs is made before the counted region.
  std::mt19937_64 rng(42);
  std::normal_distribution<double> noise(0.0, deg2rad(0.7));
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  AttitudeEkf ekf(config);
  const Vec3 loose = Vec3::Constant(deg2rad(2.0));
  AttitudeMeasurement full;  // a frame with its own full covariance
  full.R << 0.5, 0.1, 0.0,   //
      0.1, 0.6, -0.05,       //
      0.0, -0.05, 0.4;
  full.R *= deg2rad(1.0) * deg2rad(1.0);

  AllocRun run;
  double t = 0.0;
  const std::uint64_t eigen_before = gEigenAssertFailures;
  AllocationScope scope;
  Eigen::internal::set_is_malloc_allowed(false);
  for (int k = 0; k < 10000; ++k) {
    t += 1.0 / 30.0;
    if (k % 3000 == 2999) t += 2.5;  // long gap: re-initialisation
    double t_step = t;
    if (k % 997 == 0) t_step = t - 0.1;  // out-of-order frame
    const double yaw = wrapAngle(deg2rad(20.0) * t);
    // A bump every 1000 frames: the measurements jump by 6 deg in yaw for the next 300
    // (recovery from strong frames; for the paper's filter, lost track).
    const double bump = (k % 1000) >= 700 ? deg2rad(6.0) : 0.0;
    Euler321 y{deg2rad(3.0) * std::sin(t) + noise(rng),
               deg2rad(2.0) * std::cos(0.7 * t) + noise(rng), wrapAngle(yaw + bump + noise(rng))};
    const double u = uniform(rng);
    if (u < 0.05) y.yaw = wrapAngle(y.yaw + deg2rad(20.0));              // gross outlier
    if (u > 0.97) y.roll += kPi;                                         // flipped pose
    if (k % 500 == 250) y.yaw = wrapAngle(y.yaw + deg2rad(3.0));         // small glitch
    const bool has_measurement = (k % 200) > 20 && uniform(rng) > 0.03;  // gaps, drops
    EkfStepResult r;
    if (has_measurement && k % 5 == 0) {
      full.angles = y;
      full.strong = (k % 10) != 0;
      r = ekf.step(t_step, &full,
                   (k % 1500 == 5) ? GateDecision::kForceAccept : GateDecision::kAuto);
    } else {
      r = ekf.step(t_step, has_measurement ? &y : nullptr, (k % 7 == 0) ? &loose : nullptr);
    }
    run.used += r.measurement_used ? 1 : 0;
    run.outliers += r.outlier ? 1 : 0;
    run.stale += r.stale_timestamp ? 1 : 0;
    run.predicted_only += (!has_measurement && r.initialised) ? 1 : 0;
    const Euler321 ahead = ekf.predictAttitude(t + 0.02);
    const EkfStepRecord& record = ekf.lastRecord();
    run.sink += ahead.yaw + ekf.eulerRates().z() + ekf.sigmaAttitude().x() +
                ekf.sigmaBodyRates().y() + ekf.bodyRates().z() + ekf.attitude().roll +
                ekf.attitudeCovariance()(0, 1) + record.P_prior(0, 0) + record.transition(2, 5);
  }
  Eigen::internal::set_is_malloc_allowed(true);
  run.allocations = scope.allocations();
  run.eigen_failures = gEigenAssertFailures - eigen_before;
  run.reinitialisations = ekf.reinitialisationCount();
  run.recoveries = ekf.recoveryCount();
  run.revocations = ekf.revocationCount();
  keep(run.sink);
  std::printf(
      "EKF 10000 steps: %llu heap allocations, %llu Eigen malloc checks failed; "
      "%llu measurements used, %llu outliers, %llu stale, %llu predict-only, "
      "%u re-initialisations, %u recoveries, %u revocations\n",
      static_cast<unsigned long long>(run.allocations),
      static_cast<unsigned long long>(run.eigen_failures),
      static_cast<unsigned long long>(run.used), static_cast<unsigned long long>(run.outliers),
      static_cast<unsigned long long>(run.stale),
      static_cast<unsigned long long>(run.predicted_only), run.reinitialisations, run.recoveries,
      run.revocations);
  return run;
}

}  // namespace

TEST(EkfAlloc, TenThousandStepsWithoutHeap) {
  const AllocRun run = runTenThousandSteps(EkfConfig{});
  EXPECT_EQ(run.allocations, 0u);
  EXPECT_EQ(run.eigen_failures, 0u);
  // The run exercised every path it claims to.
  EXPECT_GT(run.used, 7000u);
  EXPECT_GT(run.outliers, 500u);
  EXPECT_GE(run.stale, 10u);
  EXPECT_GT(run.predicted_only, 1000u);
  EXPECT_GE(run.reinitialisations, 3u);
  EXPECT_GE(run.recoveries, 1u);
  EXPECT_GE(run.revocations, 1u);
  EXPECT_TRUE(std::isfinite(run.sink));
}

TEST(EkfAlloc, PaperFilterTenThousandStepsWithoutHeap) {
  const AllocRun run = runTenThousandSteps(EkfConfig::paper());
  EXPECT_EQ(run.allocations, 0u);
  EXPECT_EQ(run.eigen_failures, 0u);
  EXPECT_GT(run.used, 6000u);
  EXPECT_GT(run.outliers, 500u);
  EXPECT_GE(run.stale, 10u);
  EXPECT_GT(run.predicted_only, 1000u);
  EXPECT_GE(run.reinitialisations, 3u);
  EXPECT_EQ(run.recoveries, 0u);
  EXPECT_TRUE(std::isfinite(run.sink));
}
