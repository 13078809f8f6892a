// Real-time helpers: each either does what it says (checked through the kernel's own
// view) or fails with a message naming the cause; the shutdown flag; latency statistics.
#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>

#include <csignal>
#include <string>
#include <thread>

#include "tagtruth/core/realtime/latency_histogram.hpp"
#include "tagtruth/platform/linux/realtime.hpp"

namespace tagtruth::platform {
namespace {

TEST(Realtime, FifoPriorityIsAppliedOrTheFailureIsExplained) {
  // In a thread of its own so the test runner keeps its normal policy.
  std::thread t([] {
    std::string error;
    const bool ok = setThreadFifoPriority(10, error);
    int policy = 0;
    sched_param p{};
    ASSERT_EQ(pthread_getschedparam(pthread_self(), &policy, &p), 0);
    if (ok) {
      EXPECT_EQ(policy, SCHED_FIFO);
      EXPECT_EQ(p.sched_priority, 10);
    } else {
      EXPECT_NE(policy, SCHED_FIFO);
      EXPECT_NE(error.find("EPERM"), std::string::npos) << error;
      EXPECT_NE(error.find("RLIMIT_RTPRIO"), std::string::npos) << error;
    }
  });
  t.join();
}

TEST(Realtime, OutOfRangePriorityIsRefusedWithTheRange) {
  std::string error;
  EXPECT_FALSE(setThreadFifoPriority(500, error));
  EXPECT_NE(error.find("out of range 1..99"), std::string::npos) << error;
}

TEST(Realtime, AffinityPinsTheThreadAndRefusesMissingCpus) {
  std::thread t([] {
    std::string error;
    ASSERT_TRUE(setThreadAffinity(0, error)) << error;
    cpu_set_t set;
    CPU_ZERO(&set);
    ASSERT_EQ(pthread_getaffinity_np(pthread_self(), sizeof(set), &set), 0);
    EXPECT_EQ(CPU_COUNT(&set), 1);
    EXPECT_TRUE(CPU_ISSET(0, &set));
    EXPECT_EQ(sched_getcpu(), 0);
    EXPECT_FALSE(setThreadAffinity(4000, error));
    EXPECT_NE(error.find("does not exist"), std::string::npos) << error;
  });
  t.join();
}

// ASan's runtime turns mlockall into a no-op returning 0 (GCC says so with
// __SANITIZE_ADDRESS__, clang with __has_feature).
#if defined(__SANITIZE_ADDRESS__)
#define TAGTRUTH_TEST_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define TAGTRUTH_TEST_ASAN 1
#endif
#endif

TEST(Realtime, MlockallLocksOrExplains) {
  std::string error;
  if (lockAllMemory(error)) {
    // VmLck in /proc/self/status is non-zero once memory is locked.
    std::FILE* f = std::fopen("/proc/self/status", "r");
    ASSERT_NE(f, nullptr);
    char line[256];
    long locked_kb = -1;
    while (std::fgets(line, sizeof(line), f) != nullptr)
      if (std::sscanf(line, "VmLck: %ld kB", &locked_kb) == 1) break;
    std::fclose(f);
#ifndef TAGTRUTH_TEST_ASAN
    EXPECT_GT(locked_kb, 0);
#endif
    munlockall();
  } else {
    EXPECT_NE(error.find("RLIMIT_MEMLOCK"), std::string::npos) << error;
  }
}

TEST(Realtime, ApplyReportsEachOption) {
  std::thread t([] {
    RealtimeOptions o;
    o.cpu = 0;
    o.fifo_priority = 200;  // invalid: must be reported, the rest still applied
    std::string report;
    EXPECT_FALSE(applyRealtime(o, report));
    EXPECT_NE(report.find("pinned to CPU 0"), std::string::npos) << report;
    EXPECT_NE(report.find("out of range"), std::string::npos) << report;
  });
  t.join();
}

TEST(ShutdownSignal, SigtermAndSigintSetTheFlagInsteadOfKilling) {
  ShutdownSignal::install();
  ShutdownSignal::clearForTesting();
  EXPECT_FALSE(ShutdownSignal::requested());
  ASSERT_EQ(std::raise(SIGTERM), 0);
  EXPECT_TRUE(ShutdownSignal::requested());
  EXPECT_EQ(ShutdownSignal::signalNumber(), SIGTERM);
  ShutdownSignal::clearForTesting();
  ASSERT_EQ(std::raise(SIGINT), 0);
  EXPECT_EQ(ShutdownSignal::signalNumber(), SIGINT);
  ShutdownSignal::clearForTesting();
}

TEST(LatencyHistogram, PercentilesWithinTheBucketResolution) {
  core::LatencyHistogram h;
  EXPECT_EQ(h.percentileNs(0.5), 0);
  for (int us = 1; us <= 1000; ++us) h.record(static_cast<std::int64_t>(us) * 1000);
  EXPECT_EQ(h.count(), 1000u);
  EXPECT_EQ(h.maxNs(), 1000000);
  EXPECT_EQ(h.minNs(), 1000);
  EXPECT_NEAR(static_cast<double>(h.percentileNs(0.50)), 500e3, 500e3 / 32);
  EXPECT_NEAR(static_cast<double>(h.percentileNs(0.99)), 990e3, 990e3 / 32);
  EXPECT_LE(h.percentileNs(1.0), h.maxNs());
  EXPECT_NEAR(h.meanNs(), 500.5e3, 1.0);
  // One slow outlier moves max and p100, not p50.
  h.record(250'000'000);
  EXPECT_EQ(h.maxNs(), 250'000'000);
  EXPECT_NEAR(static_cast<double>(h.percentileNs(0.50)), 500e3, 500e3 / 32);
}

TEST(LatencyHistogram, BucketsTileTheRangeWithoutGaps) {
  using H = core::LatencyHistogram;
  for (int b = 1; b < H::kBuckets - 1; ++b) {
    ASSERT_EQ(H::lowerBound(b), H::upperBound(b - 1) + 1) << b;
    ASSERT_EQ(H::bucketOf(H::lowerBound(b)), b);
    ASSERT_EQ(H::bucketOf(H::upperBound(b)), b);
    // Relative width at most 1/32: the "within 3 %" the outputs' statistics print.
    if (H::lowerBound(b) >= 32) {
      ASSERT_LE(static_cast<double>(H::upperBound(b) - H::lowerBound(b) + 1),
                static_cast<double>(H::lowerBound(b)) / 32.0 + 1e-9);
    }
  }
}

TEST(LatencyHistogram, CountsANegativeLatencyApartFromTheSamples) {
  core::LatencyHistogram h;
  h.record(3'000'000);
  h.record(-5);  // a capture time after the send: a clock mismatch
  EXPECT_EQ(h.count(), 1u);
  EXPECT_EQ(h.negative(), 1u);
  EXPECT_EQ(h.minNs(), 3'000'000);
  EXPECT_EQ(h.percentileNs(0.5), 3'000'000);
}

}  // namespace
}  // namespace tagtruth::platform
