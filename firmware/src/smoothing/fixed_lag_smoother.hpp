// The live fixed-lag smoother ([filter] lag_frames; README.md "Smoothed truth"): each
// frame's estimate is smoothed with the lag_frames frames that follow it, and written to
// the CSV that many frames late, in the smoothed_* columns. The outputs and the live page
// keep the forward filter's estimate (no lag).
//
// Each motion model's EkfStepRecords of the last lag + 1 frames sit in a fixed ring; after
// every frame the Rauch-Tung-Striebel recursion (core/rts_smoother.hpp) runs back over the
// ring and the models are blended with the weights they had at the oldest frame. A frame
// whose time did not advance gets an identity record (its smoothed state is the next
// one's). Everything is allocated in configure(): no heap per frame.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "tagtruth/core/estimation/attitude_ekf.hpp"
#include "tagtruth/core/estimation/multi_model_ekf.hpp"
#include "tagtruth/core/estimation/rts_smoother.hpp"

namespace tagtruth::firmware {

class FixedLagSmoother {
 public:
  static constexpr int kMaxLag = 120;

  // lag 0: off. Allocates the rings.
  void configure(int lag_frames);
  [[nodiscard]] int lag() const { return lag_; }
  [[nodiscard]] int size() const { return count_; }

  // The newest frame's step, from the estimator after its step (stale: the frame's time
  // did not advance, nothing was stepped). Call oldest()/pop() while size() > lag() after
  // every push; a push into a full ring drops the oldest frame unread.
  void push(const core::MultiModelEkf& estimator, bool stale);
  // The smoothed state of the oldest frame in the ring (index 0), blended; call when
  // size() > lag() (or at the end, for every frame left). Then pop().
  [[nodiscard]] core::SmoothedState oldest();
  void pop();

 private:
  struct Entry {
    std::array<core::EkfStepRecord, core::MultiModelEkf::kModels> records{};
    std::array<double, core::MultiModelEkf::kModels> weights{};
  };
  [[nodiscard]] Entry& at(int i) {
    return ring_[static_cast<std::size_t>((head_ + i) % capacity_)];
  }

  int lag_ = 0;
  int capacity_ = 0;
  int head_ = 0;
  int count_ = 0;
  int models_ = 1;
  std::vector<Entry> ring_;
  std::vector<core::SmoothedState> scratch_;
};

}  // namespace tagtruth::firmware
