// Adapters from the loop's FrameObserver (pipeline.hpp) to the live view and the raw
// recorder: the loop calls onFrame() on its own thread for every processed frame, and
// these pass it on without waiting (LiveView::offer, RawRecorder::offer).
#pragma once

#include <cstdio>

#include "liveview/live_view.hpp"
#include "loop/pipeline.hpp"
#include "recording/raw_recorder.hpp"

namespace tagtruth::firmware {

class LiveViewObserver final : public FrameObserver {
 public:
  // pipeline (may be null): where the detector's state comes from (same thread).
  explicit LiveViewObserver(LiveView& view, const Pipeline* pipeline = nullptr)
      : view_(view), pipeline_(pipeline) {}
  void onFrame(const hal::Frame& frame, const core::DetectionSet& detections,
               const core::BodyPoseResult& pose, const core::AttitudeSample& sample) override {
    // The body axes are drawn from the pose the solver measured in this frame.
    pose_.valid = pose.ok;
    pose_.R_CB = pose.R_CB;
    pose_.t_CB = pose.t_CB;
    if (pipeline_ != nullptr) {
      const TagTracker& tracker = pipeline_->tracker();
      const TrackingFrame& tf = tracker.lastFrame();
      detector_.tracking = trackingStateName(tf.state);
      detector_.tags_tracked = tf.tracked;
      detector_.full_search = tf.full_search || tf.background_search;
      detector_.decimate = tracker.fullSearchDecimate();
      detector_.tags_too_small = tracker.sizeAdvice().known && tracker.sizeAdvice().too_small;
      std::snprintf(detector_.tag_size, sizeof(detector_.tag_size), "%s", pipeline_->tagSizeText());
    }
    view_.offer(frame, sample, detections, &pose_, pipeline_ != nullptr ? &detector_ : nullptr);
  }

 private:
  LiveView& view_;
  const Pipeline* pipeline_;
  OverlayPose pose_;
  DetectorStatus detector_;
};

// `tagtruth run --record DIR` without the live view.
class RawRecordObserver final : public FrameObserver {
 public:
  explicit RawRecordObserver(RawRecorder& recorder) : recorder_(recorder) {}
  void onFrame(const hal::Frame& frame, const core::DetectionSet&, const core::BodyPoseResult&,
               const core::AttitudeSample& sample) override {
    recorder_.offer(frame, sample.capture_utc_ns);
  }

 private:
  RawRecorder& recorder_;
};

}  // namespace tagtruth::firmware
