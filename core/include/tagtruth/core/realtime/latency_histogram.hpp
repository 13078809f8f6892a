// Latency statistics for the real-time loop (each stage, pipeline.hpp) and for the
// outputs (capture to send, output_set.cpp): a fixed-size log-linear histogram in the
// spirit of HdrHistogram (Tene): 32 linear sub-buckets per power of two, so a reported
// percentile is within 1/32 (about 3 %) of the true sample; no heap, O(1) a sample.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace tagtruth::core {

class LatencyHistogram {
 public:
  static constexpr int kSubBits = 5;  // 32 sub-buckets per octave
  static constexpr int kSub = 1 << kSubBits;
  static constexpr int kOctaves = 38;  // up to 2^43 ns (about 2.4 hours)
  static constexpr int kBuckets = (kOctaves + 1) * kSub;

  // A negative latency is a clock mismatch (a capture time after the send), not a
  // sample: it is counted apart and leaves the statistics alone.
  void record(std::int64_t ns) noexcept {
    if (ns < 0) {
      ++negative_;
      return;
    }
    const auto v = static_cast<std::uint64_t>(ns);
    ++counts_[static_cast<std::size_t>(bucketOf(v))];
    ++count_;
    sum_ += v;
    if (v > max_) max_ = v;
    if (count_ == 1 || v < min_) min_ = v;
  }
  void reset() noexcept { *this = LatencyHistogram{}; }

  [[nodiscard]] std::uint64_t count() const noexcept { return count_; }
  [[nodiscard]] std::uint64_t negative() const noexcept { return negative_; }
  [[nodiscard]] std::int64_t maxNs() const noexcept { return static_cast<std::int64_t>(max_); }
  [[nodiscard]] std::int64_t minNs() const noexcept { return static_cast<std::int64_t>(min_); }
  [[nodiscard]] double meanNs() const noexcept {
    return count_ ? static_cast<double>(sum_) / static_cast<double>(count_) : 0.0;
  }
  // The q-quantile (0 < q <= 1): the middle of the bucket holding the ceil(q*n)-th
  // sample, clamped to the exact min and max. 0 when empty.
  [[nodiscard]] std::int64_t percentileNs(double q) const noexcept {
    if (count_ == 0) return 0;
    auto rank = static_cast<std::uint64_t>(q * static_cast<double>(count_) + 0.999999);
    if (rank < 1) rank = 1;
    if (rank > count_) rank = count_;
    std::uint64_t seen = 0;
    for (int b = 0; b < kBuckets; ++b) {
      seen += counts_[static_cast<std::size_t>(b)];
      if (seen >= rank) {
        const std::uint64_t mid = (lowerBound(b) + upperBound(b)) / 2;
        return static_cast<std::int64_t>(mid < min_ ? min_ : (mid > max_ ? max_ : mid));
      }
    }
    return static_cast<std::int64_t>(max_);
  }

  static constexpr int bucketOf(std::uint64_t v) noexcept {
    if (v < static_cast<std::uint64_t>(kSub)) return static_cast<int>(v);
    int e = 63;
    while (((v >> e) & 1u) == 0) --e;  // e >= kSubBits
    if (e - kSubBits + 1 > kOctaves) return kBuckets - 1;
    const int sub = static_cast<int>((v >> (e - kSubBits)) & (kSub - 1));
    return (e - kSubBits + 1) * kSub + sub;
  }
  static constexpr std::uint64_t lowerBound(int b) noexcept {
    if (b < kSub) return static_cast<std::uint64_t>(b);
    const int e = b / kSub + kSubBits - 1;
    return (static_cast<std::uint64_t>(kSub + b % kSub)) << (e - kSubBits);
  }
  static constexpr std::uint64_t upperBound(int b) noexcept {
    if (b < kSub) return static_cast<std::uint64_t>(b);
    const int e = b / kSub + kSubBits - 1;
    return lowerBound(b) + (std::uint64_t{1} << (e - kSubBits)) - 1;
  }

 private:
  std::array<std::uint64_t, kBuckets> counts_{};
  std::uint64_t count_ = 0;
  std::uint64_t negative_ = 0;
  std::uint64_t sum_ = 0;
  std::uint64_t max_ = 0;
  std::uint64_t min_ = 0;
};

}  // namespace tagtruth::core
