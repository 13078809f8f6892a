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
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tagtruth/core/tag_detection.hpp"
#include "tagtruth/hal/camera.hpp"

struct apriltag_detector;
struct apriltag_family;

namespace tagtruth::firmware {

struct DetectorConfig {
  std::string family = "tag36h11";
  double decimate = 2.0;     // quad_decimate: quad search on a 1/decimate image
  int threads = 1;           // nthreads
  double sigma = 0.0;        // quad_sigma: Gaussian blur (px) before the quad search
  bool refine_edges = true;  // snap edges to gradients (matters when decimate > 1)
  double sharpening = 0.25;  // decode_sharpening
  int max_hamming = 2;       // bits corrected when decoding (0..2); more = more false ids
};

// What the library handles (Debian's libapriltag 3.3, read from apriltag.c and image_u8.c):
// its blur kernel is 4|sigma| px wide and reads outside the image once it is wider than
// the image; its threshold step needs a few tiles of 4 px each way. The settings are
// bounded where they enter (config.cpp, create()), the image size against them per image.
inline constexpr double kMaxDecimate = 16.0;
inline constexpr double kMaxAbsSigma = 10.0;  // px: a wider blur erases any readable tag
inline constexpr int kMinQuadImagePx = 16;    // quad-search image (after decimation), each way

// Families the library ships (Debian's libapriltag 3.3), by their library names.
[[nodiscard]] const std::vector<std::string>& supportedTagFamilies();

class TagDetector {
 public:
  // Returns nullptr with a message for an unknown family or bad settings.
  [[nodiscard]] static std::unique_ptr<TagDetector> create(const DetectorConfig& config,
                                                           std::string& error);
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

  // Sizes the input copy buffer (needed only when copyInput()) at start-up, so that
  // detect() does not allocate it on the first frame.
  void reserveFrame(int width, int height);
  [[nodiscard]] bool copyInput() const { return copy_input_; }

  [[nodiscard]] const DetectorConfig& config() const { return config_; }
  // Detections that did not fit in a DetectionSet, since creation.
  [[nodiscard]] std::uint64_t overflowCount() const { return overflow_; }

 private:
  TagDetector() = default;

  DetectorConfig config_;
  apriltag_detector* td_ = nullptr;
  apriltag_family* family_ = nullptr;
  void (*destroy_family_)(apriltag_family*) = nullptr;
  bool copy_input_ = false;         // sigma != 0 at decimate <= 1: the library blurs in place
  std::vector<std::uint8_t> copy_;  // sized by reserveFrame()
  std::uint64_t overflow_ = 0;
};

}  // namespace tagtruth::firmware
