#include "smoothing/fixed_lag_smoother.hpp"

#include <algorithm>

namespace tagtruth::firmware {

void FixedLagSmoother::configure(int lag_frames) {
  lag_ = std::clamp(lag_frames, 0, kMaxLag);
  capacity_ = lag_ + 1;
  head_ = 0;
  count_ = 0;
  ring_.assign(static_cast<std::size_t>(capacity_), Entry{});
  scratch_.assign(static_cast<std::size_t>(capacity_), core::SmoothedState{});
}

void FixedLagSmoother::push(const core::MultiModelEkf& estimator, bool stale) {
  if (lag_ == 0) return;
  if (count_ == capacity_) pop();  // the caller should have popped: keep the newest
  const int models = estimator.config().model_mixture ? core::MultiModelEkf::kModels : 1;
  models_ = models;
  Entry& e = at(count_);
  for (int j = 0; j < models; ++j) {
    const auto i = static_cast<std::size_t>(j);
    if (stale && count_ > 0) {
      // Identity step: prior = previous posterior, transition I.
      const core::EkfStepRecord& prev = at(count_ - 1).records[i];
      core::EkfStepRecord& r = e.records[i];
      r = prev;
      r.segment_start = false;
      r.revokes_previous = false;
      r.x_prior = prev.x_post;
      r.P_prior = prev.P_post;
      r.transition.setIdentity();
    } else {
      e.records[i] = estimator.model(j).lastRecord();
    }
    e.weights[i] = estimator.weight(j);
  }
  ++count_;
}

core::SmoothedState FixedLagSmoother::oldest() {
  core::SmoothedState blended;
  if (count_ == 0) return blended;
  const Entry& first = at(0);
  core::SmoothedState per_model[core::MultiModelEkf::kModels];
  for (int j = 0; j < models_; ++j) {
    const auto m = static_cast<std::size_t>(j);
    // Backwards over the ring: the newest is its own posterior; a segment start cuts.
    for (int i = count_ - 1; i >= 0; --i) {
      const core::EkfStepRecord& r = at(i).records[m];
      core::SmoothedState& s = scratch_[static_cast<std::size_t>(i)];
      if (!r.valid) {
        s = core::SmoothedState{};
        continue;
      }
      const bool last =
          i == count_ - 1 || !at(i + 1).records[m].valid || at(i + 1).records[m].segment_start;
      if (last) {
        s.valid = true;
        s.x = r.x_post;
        s.P = r.P_post;
      } else {
        core::rtsBackwardStep(r, at(i + 1).records[m], scratch_[static_cast<std::size_t>(i + 1)],
                              s);
      }
    }
    per_model[m] = scratch_[0];
  }
  // Blend with the oldest frame's forward weights (the same mixture as MultiModelEkf).
  core::ModelMoments m[core::MultiModelEkf::kModels];
  for (int j = 0; j < models_; ++j) {
    const auto k = static_cast<std::size_t>(j);
    m[k] = {&per_model[k].x, &per_model[k].P, per_model[k].valid ? first.weights[k] : 0.0};
  }
  blended.valid = core::mixModelStates(m, models_, blended.x, blended.P);
  return blended;
}

void FixedLagSmoother::pop() {
  if (count_ == 0) return;
  head_ = (head_ + 1) % capacity_;
  --count_;
}

}  // namespace tagtruth::firmware
