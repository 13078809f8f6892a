#include "tagtruth/core/realtime/latency_histogram.hpp"

#include <cstdio>

namespace tagtruth::core {

int StageLatency::format(char* out, std::size_t size) const noexcept {
  if (size == 0) return 0;
  out[0] = '\0';
  std::size_t used = 0;
  for (int i = 0; i < kLoopStageCount; ++i) {
    const LatencyHistogram& h = stages_[static_cast<std::size_t>(i)];
    if (h.count() == 0) continue;
    const int n = std::snprintf(
        out + used, size - used, "%s%s p50 %.3f p99 %.3f max %.3f ms (n %llu)", used ? " | " : "",
        loopStageName(static_cast<LoopStage>(i)), static_cast<double>(h.percentileNs(0.50)) * 1e-6,
        static_cast<double>(h.percentileNs(0.99)) * 1e-6, static_cast<double>(h.maxNs()) * 1e-6,
        static_cast<unsigned long long>(h.count()));
    if (n < 0) break;
    used += static_cast<std::size_t>(n);
    if (used >= size) return static_cast<int>(used);
  }
  return static_cast<int>(used);
}

}  // namespace tagtruth::core
