// The AprilTag detector, wrapped: owns apriltag_detector_t and the tag family, applies
// the [detector] settings, and turns detections into a core::DetectionSet.
//
// The lent camera frame is handed to the library as an image_u8_t that points at the
// camera's pixels (stride included): no copy. One exception: with quad_sigma != 0 and
// decimate <= 1 the library blurs its input image in place, so then the frame is first
// copied into a buffer allocated in create() (the camera's buffer is read-only to us).
//
// Corners come out in OpenCV pixel convention (AprilTag's p[i] - 0.5 px, DESIGN.md), in
// AprilTag's order. The library allocates per call (its zarray of detections, the
// quads, the decimated image); the zarray and detections are destroyed every frame.
//
// detectRegion() runs the library on a sub-rectangle of the frame: an image_u8_t whose
// buffer starts at the rectangle's first pixel with the frame's stride (no copy), corners
// shifted back into full-frame coordinates. The tracking detector (tracking/) uses it.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tagtruth/core/vision/tag_detection.hpp"
#include "tagtruth/hal/camera.hpp"

struct apriltag_detector;
struct apriltag_family;

namespace tagtruth::firmware {

// decimate = kDecimateAuto: the tracking detector chooses the full-frame search's
// decimation from the tags' expected size (tracking/decimation.hpp); a lone TagDetector
// (tagtruth detect, calibrate) then works at full resolution.
inline constexpr double kDecimateAuto = 0.0;

struct DetectorConfig {
  std::string family = "tag36h11";
  double decimate = kDecimateAuto;  // quad_decimate: quad search on a 1/decimate image
  int threads = 1;                  // nthreads
  double sigma = 0.0;               // quad_sigma: Gaussian blur (px) before the quad search
  bool refine_edges = true;         // snap edges to gradients (matters when decimate > 1)
  double sharpening = 0.25;         // decode_sharpening
  int max_hamming = 2;              // bits corrected when decoding (0..2); more = more false ids
  // Detections with a lower decision margin (the library's measure of how clearly the
  // bits read) are dropped and counted; 0 keeps all.
  double min_decision_margin = 0.0;
  // > 0: every detection's corners are fitted again on the full-resolution image with
  // edge searches of +-edge_search_px, at most 0.6 of a cell of the tag, edges with no
  // more room than the library's own 2 px keeping its line (core/edge_refine.hpp: the
  // library's search is too short for a motion-blurred edge). Off by default: on sharp
  // frames the refit moves corners outwards by a few hundredths of a pixel, which the
  // pivot prior turns into attitude error (docs/detector.md "Finding the tags").
  double edge_search_px = 0.0;
  // The joint pose leaves out tags seen more obliquely than this (the angle between a
  // tag's normal and its line of sight, under the fitted pose) when a tag within it
  // remains, and refits (core::BodyPoseOptions::max_view_rad; docs/detector.md "Oblique
  // tags"). 90 keeps every tag.
  double max_view_deg = 70.0;
  // And tags narrower than this in the image (px: the quad's area over its longest edge;
  // a tag seen obliquely counts by its foreshortened side; core::BodyPoseOptions::
  // min_width_px). 8 px is a pixel per cell across tag36h11's black square. 0 keeps them.
  double min_width_px = 8.0;
  // The tracking detector searches a region whose tags it predicts with an edge shorter
  // than this (px: the shortest projected edge, so a tag seen obliquely counts by its
  // short side) on a copy of the region upsampled kUpsampleFactor times (bilinear), and
  // takes the corners back to the frame. The library's quad fit and edge refinement work
  // on a few pixels per cell; on tags of 14-25 px it finds more of them and puts their
  // corners closer (docs/detector.md "Small tags"). 0: never.
  double upsample_below_px = 24.0;
  // Tracking (tracking/tag_tracker.hpp): search each tag of the layout where the filter
  // predicts it, at full resolution, and the whole frame only every full_search_period
  // frames (and at once when a tracked tag goes missing or there is no prediction).
  bool tracking = true;
  int full_search_period = 30;
};

// Called right before and after every call into the AprilTag library, on the thread that
// makes it (the allocation test tells the library's allocations from ours with it).
struct LibraryHooks {
  void (*before)(void* context) = nullptr;
  void (*after)(void* context) = nullptr;
  void* context = nullptr;
};

// A sub-rectangle of an image, pixels [x0, x0 + width) x [y0, y0 + height).
struct PixelRect {
  int x0 = 0;
  int y0 = 0;
  int width = 0;
  int height = 0;
};

// What the library handles (Debian's libapriltag 3.3, read from apriltag.c and image_u8.c):
// its blur kernel is 4|sigma| px wide and reads outside the image once it is wider than
// the image; its threshold step needs a few tiles of 4 px each way. The settings are
// bounded where they enter (config.cpp, create()), the image size against them per image.
inline constexpr double kMaxDecimate = 16.0;
inline constexpr double kMaxAbsSigma = 10.0;      // px: a wider blur erases any readable tag
inline constexpr double kMaxEdgeSearchPx = 20.0;  // px; capped by the cell size anyway
inline constexpr int kMinQuadImagePx = 16;        // quad-search image (after decimation), each way
inline constexpr double kMaxUpsampleBelowPx = 1000.0;
// The largest [detector] min_width_px accepted.
inline constexpr double kMaxMinWidthPx = 1000.0;
// Region upsampling: the factor, and the largest region (each way, px of the frame) that
// is upsampled; a larger one is searched as it is. The buffer is sized in create().
inline constexpr int kUpsampleFactor = 2;
inline constexpr int kMaxUpsampleRegionPx = 256;

// Families the library ships (Debian's libapriltag 3.3), by their library names.
[[nodiscard]] const std::vector<std::string>& supportedTagFamilies();

class TagDetector {
 public:
  // Returns nullptr with a message for an unknown family or bad settings. With
  // share_family, the new detector uses that detector's family and its decoding table
  // (tens of MB for tag36h11 at max_hamming 2) instead of building its own; the library
  // only reads it while detecting, so detectors on different threads may share it.
  // share_family must outlive the new detector.
  [[nodiscard]] static std::unique_ptr<TagDetector> create(
      const DetectorConfig& config, std::string& error, const TagDetector* share_family = nullptr);
  ~TagDetector();
  TagDetector(const TagDetector&) = delete;
  TagDetector& operator=(const TagDetector&) = delete;

  // The smallest image (each way) these settings can search, and whether width x height
  // is at least that: false with a message naming the size and the settings otherwise.
  [[nodiscard]] static bool checkImageSize(const DetectorConfig& config, int width, int height,
                                           std::string& error);
  [[nodiscard]] bool checkImageSize(int width, int height, std::string& error) const {
    return checkImageSize(config_, width, height, error);
  }

  // Detects tags in an 8-bit grey image. An image checkImageSize() refuses gives no
  // detections (the library would read and write outside it). Fills out (cleared first) with up to
  // core::kMaxDetections detections with hamming <= max_hamming; returns how many the
  // library reported (more than out.count when some did not fit).
  int detect(const std::uint8_t* pixels, int width, int height, int stride,
             core::DetectionSet& out);
  int detect(const hal::Frame& frame, core::DetectionSet& out) {
    return detect(frame.pixels, frame.width, frame.height, frame.stride, out);
  }

  // Detects tags inside rect of the image (clipped to it) and appends them to out (not
  // cleared), corners in full-frame OpenCV coordinates. Returns how many the library
  // reported with hamming <= max_hamming (before the decision-margin check).
  // With upsample, a rect of at most kMaxUpsampleRegionPx each way is searched on a copy
  // upsampled kUpsampleFactor times (upsampled() then says it was); a larger one as it is.
  int detectRegion(const std::uint8_t* pixels, int width, int height, int stride,
                   const PixelRect& rect, core::DetectionSet& out, bool upsample = false);
  // Whether the last detectRegion() searched an upsampled copy.
  [[nodiscard]] bool upsampled() const { return upsampled_; }

  // The library's quad_decimate for the following calls (>= 1).
  void setDecimate(double decimate);
  [[nodiscard]] double decimate() const { return decimate_; }
  void setHooks(const LibraryHooks& hooks) { hooks_ = hooks; }
  // Detections dropped for a decision margin under min_decision_margin, since creation.
  [[nodiscard]] std::uint64_t lowMarginCount() const { return low_margin_; }

  // Sizes the input copy buffer (needed only when copyInput()) at start-up, so that
  // detect() does not allocate it on the first frame.
  void reserveFrame(int width, int height);
  [[nodiscard]] bool copyInput() const { return copy_input_; }

  [[nodiscard]] const DetectorConfig& config() const { return config_; }
  // Detections that did not fit in a DetectionSet, since creation.
  [[nodiscard]] std::uint64_t overflowCount() const { return overflow_; }

 private:
  TagDetector() = default;
  // Corners found in the image are taken to the frame by (c + 0.5) / scale - 0.5 + (x0, y0)
  // (OpenCV convention: pixel centres at integers, scale the image's pixels per frame pixel).
  int run(const std::uint8_t* pixels, int width, int height, int stride, int x0, int y0, int scale,
          core::DetectionSet& out);

  DetectorConfig config_;
  apriltag_detector* td_ = nullptr;
  apriltag_family* family_ = nullptr;
  void (*destroy_family_)(apriltag_family*) = nullptr;  // null when the family is shared
  double decimate_ = 1.0;
  LibraryHooks hooks_;
  std::uint64_t low_margin_ = 0;
  bool copy_input_ = false;             // sigma != 0 at decimate <= 1: the library blurs in place
  std::vector<std::uint8_t> copy_;      // sized by reserveFrame()
  std::vector<std::uint8_t> upsample_;  // an upsampled region, sized in create()
  bool upsampled_ = false;
  std::uint64_t overflow_ = 0;
};

}  // namespace tagtruth::firmware
