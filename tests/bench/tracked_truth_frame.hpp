// One simulated frame through the tracking detector the way the figure harnesses
// (bench_corner_errors, bench_pose_bias) need it: rendered, its tags searched where the
// true attitude puts them (a 0.2 deg prediction), and the true pose noted back to the
// tracker, so that every frame is tracked from the truth and not from its own detections.
#pragma once

#include <cstdint>
#include <vector>

#include "detection/tag_tracker.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/platform/sim/sim_camera.hpp"

namespace tagtruth::bench {

struct TrackedTruthFrame {
  core::Euler321 attitude;  // R_IB, the truth at the frame's time
  core::Mat3 R_CB;          // the truth: B turns about I's origin
  core::Vec3 t_CB;
};

// Renders frame seq into pixels (width x height, stride width), detects into out.
inline TrackedTruthFrame trackFromTruth(platform::sim::SimCamera& cam,
                                        const platform::sim::TestbedScenario& s,
                                        firmware::TagTracker& tracker, std::uint64_t seq,
                                        std::vector<std::uint8_t>& pixels,
                                        core::DetectionSet& out) {
  cam.renderFrame(seq, pixels.data(), s.intrinsics.width);
  hal::Frame frame;
  frame.pixels = pixels.data();
  frame.width = s.intrinsics.width;
  frame.height = s.intrinsics.height;
  frame.stride = s.intrinsics.width;
  frame.sequence = seq;
  frame.capture_time_ns = static_cast<std::int64_t>(cam.timeOfSequence(seq) * 1e9);
  TrackedTruthFrame f;
  f.attitude = cam.truthForSequence(seq).attitude;
  f.R_CB = s.R_IC.transpose() * core::rotationFromEuler321(f.attitude);
  f.t_CB = -(s.R_IC.transpose() * s.p_I_camera);
  firmware::TrackingPrediction prediction;
  prediction.valid = true;
  prediction.R_CB = f.R_CB;
  prediction.sigma_rad = core::deg2rad(0.2);
  tracker.detect(frame, prediction, out);
  core::BodyPoseResult truth_pose;
  truth_pose.ok = true;
  truth_pose.R_CB = f.R_CB;
  truth_pose.t_CB = f.t_CB;
  tracker.notePose(truth_pose);
  return f;
}

}  // namespace tagtruth::bench
