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
  const int models = estimator.config().two_models ? core::MultiModelEkf::kModels : 1;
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
  int ref = 0;
  const Entry& first = at(0);
  for (int j = 1; j < models_; ++j)
    if (first.weights[static_cast<std::size_t>(j)] > first.weights[static_cast<std::size_t>(ref)]) ref = j;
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
      const bool last = i == count_ - 1 || !at(i + 1).records[m].valid || at(i + 1).records[m].segment_start;
      if (last) {
        s.valid = true;
        s.x = r.x_post;
        s.P = r.P_post;
      } else {
        core::rtsBackwardStep(r, at(i + 1).records[m], scratch_[static_cast<std::size_t>(i + 1)], s);
      }
    }
    per_model[m] = scratch_[0];
  }
  // Blend with the oldest frame's forward weights (moment matching, as MultiModelEkf).
  if (!per_model[ref].valid) return blended;
  core::ekf::StateVector mean = core::ekf::StateVector::Zero();
  core::ekf::StateVector d[core::MultiModelEkf::kModels];
  double total = 0.0;
  for (int j = 0; j < models_; ++j) {
    const auto m = static_cast<std::size_t>(j);
    const double w = per_model[m].valid ? first.weights[m] : 0.0;
    total += w;
  }
  if (!(total > 0.0)) return per_model[ref];
  for (int j = 0; j < models_; ++j) {
    const auto m = static_cast<std::size_t>(j);
    d[m] = core::ekf::StateVector::Zero();
    if (!per_model[m].valid) continue;
    d[m] = per_model[m].x - per_model[ref].x;
    d[m](core::ekf::kRoll) = core::wrapAngle(d[m](core::ekf::kRoll));
    d[m](core::ekf::kYaw) = core::wrapAngle(d[m](core::ekf::kYaw));
    mean += (first.weights[m] / total) * d[m];
  }
  blended.valid = true;
  blended.x = per_model[ref].x + mean;
  blended.x(core::ekf::kRoll) = core::wrapAngle(blended.x(core::ekf::kRoll));
  blended.x(core::ekf::kYaw) = core::wrapAngle(blended.x(core::ekf::kYaw));
  blended.P.setZero();
  for (int j = 0; j < models_; ++j) {
    const auto m = static_cast<std::size_t>(j);
    if (!per_model[m].valid) continue;
    const double w = first.weights[m] / total;
    const core::ekf::StateVector e = d[m] - mean;
    blended.P += w * per_model[m].P;
    blended.P.noalias() += w * (e * e.transpose());
  }
  return blended;
}

void FixedLagSmoother::pop() {
  if (count_ == 0) return;
  head_ = (head_ + 1) % capacity_;
  --count_;
}

}  // namespace tagtruth::firmware
