// The tracking detector: find the layout's tags where the filter says they are, at full
// resolution, instead of searching the whole frame every frame.
//
// Per frame (detect()):
// 1. Prediction. With the filter initialised and a body translation t_CB from an earlier
//    pose fit, every tag of the layout is projected into the image (core::projectTag)
//    from the predicted attitude R_CB = R_IC^T R_IB(t) at the frame's capture time. A tag
//    whose face is towards the camera (within kMaxViewAngleDeg) and that falls at least
//    partly inside the image gets a region of interest: the corners' bounding box padded
//    by the tag's white ring (an eighth of it), by 4 sigma of the prediction (the
//    filter's attitude sigma times the corners' lever arm about the body origin) and by
//    kPadPx. Regions are aligned to the library's 4-pixel threshold tiles
//    (apriltag_quad_thresh.c), so a tag inside a region is segmented as in a full-frame
//    decimate-1 search and its corners agree with it; overlapping regions are merged
//    when their bounding box is no larger than the two.
// 2. The regions are searched by the AprilTag library at full resolution (one detector
//    per thread, sharing one decoding table), in parallel on the configured threads
//    (RoiWorkers). The crop is the frame's own buffer with its stride: no copy. A region
//    whose tags are small (shortest predicted edge under upsample_below_px) is searched on
//    a 2x bilinear copy instead (buffer sized in create()), its corners taken back.
// 3. A full-frame search runs when there is no prediction (searching), when no tag was
//    found (lost), when a tag tracked in the previous frame is missing from its region
//    (once per tag, then not again for full_search_period frames: a tag that the whole
//    frame does not show either is occluded, not mispredicted), after a filter
//    re-initialisation, and every full_search_period frames so a wrong prediction
//    cannot hide tags for long. Its decimation is chosen from the tags' expected size
//    (tracking/decimation.hpp) unless [detector] decimate is a number. Tags it finds at
//    decimate > 1 are searched again in a region at full resolution, so every corner the
//    pose sees is a full-resolution one.
//    With threads >= 2 the periodic and missing-tag searches run in the background on a
//    thread of their own, on a copy of the frame: the loop never waits for them. Tags
//    they find that tracking does not have seed regions (padded for the motion since) in
//    the next frame. Without a prediction, or lost, the search runs in the frame (there
//    is nothing else to measure with).
// 4. Only the layout's tags are kept (one per id: the one from the region made for it,
//    else the one farthest from its region's edge); other ids are counted (stats().unknown_ids), as
//    are detections under the decision-margin threshold.
//
// Nothing is allocated per frame outside the AprilTag library: regions, results and
// threads are all sized in create().
#pragma once

#include <array>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "detection/decimation.hpp"
#include "detection/detector.hpp"
#include "detection/roi_workers.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/tag_projection.hpp"
#include "tagtruth/core/vision/body_pose.hpp"
#include "tagtruth/core/vision/tag_detection.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"
#include "tagtruth/hal/camera.hpp"

namespace tagtruth::firmware {

enum class TrackingState : std::uint8_t {
  kSearching,  // no prediction yet (start, filter (re)initialising): full-frame searches
  kTracked,    // tags found where the filter predicted them
  kLost,       // a prediction, but no tag found: full-frame searches until one is
};
[[nodiscard]] const char* trackingStateName(TrackingState state);

// What the filter expects at this frame's capture time.
struct TrackingPrediction {
  bool valid = false;  // the filter is initialised (or: the previous frame's pose, held still)
  core::Mat3 R_CB = core::Mat3::Identity();  // predicted attitude of B in C
  double sigma_rad = 0.0;                    // 1-sigma of the attitude (largest, rad)
  std::uint32_t reinitialisations = 0;       // the filter's count: a change means a new start
};

// This frame, for the CSV, the live page and the benchmarks.
struct TrackingFrame {
  TrackingState state = TrackingState::kSearching;
  bool full_search = false;
  double full_search_decimate = 0.0;  // 0 when none ran
  int regions = 0;                    // regions of interest searched (after merging)
  int upsampled = 0;                  // of them, searched upsampled (small tags)
  std::int64_t region_pixels = 0;     // their total area
  int expected = 0;                   // layout tags predicted inside the image
  int tracked = 0;                    // tags found in their predicted regions
  int from_full_search = 0;           // tags only the full-frame search found
  bool background_search = false;     // a background full-frame search was started
};

struct TrackingStats {
  std::uint64_t frames = 0;
  std::uint64_t full_searches = 0;
  std::uint64_t tracked_tags = 0;       // tags found in predicted regions
  std::uint64_t full_search_tags = 0;   // tags only the full-frame search found
  std::uint64_t upsampled_regions = 0;  // regions searched upsampled (small tags)
  std::uint64_t unknown_ids = 0;        // detections of ids not in the layout (dropped)
  std::uint64_t low_margin = 0;         // detections under min_decision_margin (dropped)
  std::uint64_t lost_frames = 0;        // frames in the lost state
  std::uint64_t searching_frames = 0;   // frames without a prediction
};

class TagTracker {
 public:
  static constexpr double kMaxViewAngleDeg = 80.0;
  static constexpr double kPadPx = 8.0;

  // Builds the detectors (config.threads of them for regions, one full-frame) and the
  // worker threads. nullptr with a message on bad settings.
  [[nodiscard]] static std::unique_ptr<TagTracker> create(const DetectorConfig& config,
                                                          const core::CameraIntrinsics& K,
                                                          const core::TagLayout& layout,
                                                          std::string& error);
  ~TagTracker();
  TagTracker(const TagTracker&) = delete;
  TagTracker& operator=(const TagTracker&) = delete;

  // Fills out (cleared first) with this frame's detections of layout tags.
  void detect(const hal::Frame& frame, const TrackingPrediction& prediction,
              core::DetectionSet& out);
  // The pose fitted from this frame's detections: its t_CB carries the next predictions
  // and its distance sizes the full-frame search (auto decimation).
  void notePose(const core::BodyPoseResult& pose);

  void setHooks(const LibraryHooks& hooks);

  [[nodiscard]] const TrackingFrame& lastFrame() const { return frame_; }
  [[nodiscard]] const TrackingStats& stats() const { return stats_; }
  [[nodiscard]] TrackingState state() const { return frame_.state; }
  // The full-frame search's decimation for the next search.
  [[nodiscard]] double fullSearchDecimate() const { return full_->decimate(); }
  // The size assessment of the last pose (auto decimation and the "too small" warning).
  [[nodiscard]] const TagSizeAdvice& sizeAdvice() const { return advice_; }
  // Increments whenever sizeAdvice() changes its decimation or warning (for messages).
  [[nodiscard]] std::uint32_t adviceVersion() const { return advice_version_; }

 private:
  struct Region {
    PixelRect rect;
    std::uint32_t tags = 0;    // layout indices (bits) whose prediction made it
    std::uint32_t seeded = 0;  // layout indices (bits) seeded by a background search's find
    double min_edge_px = 0.0;  // the shortest edge of its tags, predicted or found
    bool upsampled = false;    // searched on an upsampled copy
    core::DetectionSet found;
  };
  struct Pick {
    bool have = false;
    bool from_region = false;
    bool own_region = false;     // found in the region made for it
    bool seeded = false;         // found where a background search had seen it, not predicted
    double clearance_px = -1.0;  // distance of its corners from its region's edge
    core::TagDetection detection;
  };

  TagTracker() = default;
  // Adds the box [min, max] padded by pad_px as a region for layout tag `tag`, whose
  // shortest edge is edge_px.
  void addRegion(const core::Vec2& min_px, const core::Vec2& max_px, double pad_px, int tag,
                 double edge_px, bool seed = false);
  void mergeRegions();
  void searchRegions(const hal::Frame& frame);
  static void regionJob(void* context, int job, int worker);
  // Takes the regions' detections into picks_ (layout ids only).
  void collectRegions();
  void fullSearch(const hal::Frame& frame);
  // Background search: starts one on a copy of the frame unless one is running (false).
  bool startBackgroundSearch(const hal::Frame& frame);
  // A finished background search's tags that tracking lacks become regions of this frame.
  void seedFromBackground();
  void backgroundLoop();

  DetectorConfig config_;
  core::CameraIntrinsics K_;
  core::TagLayout layout_;
  std::unique_ptr<TagDetector> full_;
  std::vector<std::unique_ptr<TagDetector>> region_detectors_;  // one per thread
  std::unique_ptr<RoiWorkers> workers_;
  const hal::Frame* current_ = nullptr;  // during searchRegions()

  std::array<Region, core::kMaxTags> regions_{};
  int region_count_ = 0;
  std::array<Pick, core::kMaxTags> picks_{};  // by layout index
  core::DetectionSet full_found_;

  bool have_t_CB_ = false;
  core::Vec3 t_CB_ = core::Vec3::Zero();
  std::uint32_t reinitialisations_ = 0;
  bool have_reinitialisations_ = false;
  std::uint32_t tracked_mask_ = 0;  // layout tags found in the previous frame
  std::array<std::uint64_t, core::kMaxTags> no_trigger_until_{};  // frame numbers
  std::uint64_t frame_number_ = 0;
  std::uint64_t last_full_search_ = 0;
  bool have_full_search_ = false;
  TagSizeAdvice advice_;
  std::uint32_t advice_version_ = 0;

  // Background full-frame search (threads >= 2). The loop writes search_pixels_ and
  // search_decimate_ only while no search runs; the search thread writes background_found_
  // only while one does; the flags under search_mutex_ hand them over.
  std::unique_ptr<TagDetector> background_;
  std::thread search_thread_;
  std::mutex search_mutex_;
  std::condition_variable search_cv_;
  bool search_pending_ = false;  // guarded
  bool search_busy_ = false;     // guarded: pending or running
  bool search_ready_ = false;    // guarded: background_found_ holds a result not yet seeded
  bool search_stop_ = false;     // guarded
  std::vector<std::uint8_t> search_pixels_;
  int search_width_ = 0;
  int search_height_ = 0;
  double search_decimate_ = 1.0;
  std::uint64_t search_frame_number_ = 0;
  core::DetectionSet background_found_;

  TrackingFrame frame_;
  TrackingStats stats_;
};

}  // namespace tagtruth::firmware
