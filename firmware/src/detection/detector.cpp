#include "detection/detector.hpp"

#include <apriltag/apriltag.h>
#include <apriltag/common/zarray.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h10.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagCircle21h7.h>
#include <apriltag/tagCircle49h12.h>
#include <apriltag/tagCustom48h12.h>
#include <apriltag/tagStandard41h12.h>
#include <apriltag/tagStandard52h13.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstring>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/vision/edge_refine.hpp"

namespace tagtruth::firmware {

namespace {

struct FamilyEntry {
  const char* name;
  apriltag_family_t* (*create)();
  void (*destroy)(apriltag_family_t*);
};

const FamilyEntry kFamilies[] = {
    {"tag36h11", tag36h11_create, tag36h11_destroy},
    {"tag36h10", tag36h10_create, tag36h10_destroy},
    {"tag25h9", tag25h9_create, tag25h9_destroy},
    {"tag16h5", tag16h5_create, tag16h5_destroy},
    {"tagCircle21h7", tagCircle21h7_create, tagCircle21h7_destroy},
    {"tagCircle49h12", tagCircle49h12_create, tagCircle49h12_destroy},
    {"tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy},
    {"tagStandard52h13", tagStandard52h13_create, tagStandard52h13_destroy},
    {"tagCustom48h12", tagCustom48h12_create, tagCustom48h12_destroy},
};

}  // namespace

const std::vector<std::string>& supportedTagFamilies() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const FamilyEntry& f : kFamilies) v.emplace_back(f.name);
    return v;
  }();
  return names;
}

std::unique_ptr<TagDetector> TagDetector::create(const DetectorConfig& config, std::string& error,
                                                 const TagDetector* share_family) {
  const FamilyEntry* entry = nullptr;
  for (const FamilyEntry& f : kFamilies)
    if (config.family == f.name) entry = &f;
  if (entry == nullptr) {
    error = "unknown tag family '" + config.family + "' (supported:";
    for (const FamilyEntry& f : kFamilies) error += std::string(" ") + f.name;
    error += ")";
    return nullptr;
  }
  if (!((config.decimate >= 1.0 && config.decimate <= kMaxDecimate) ||
        config.decimate == kDecimateAuto) ||
      !(config.threads >= 1) || !(config.min_decision_margin >= 0.0) ||
      !(config.edge_search_px >= 0.0 && config.edge_search_px <= kMaxEdgeSearchPx) ||
      !(config.upsample_below_px >= 0.0 && config.upsample_below_px <= kMaxUpsampleBelowPx) ||
      !(std::abs(config.sigma) <= kMaxAbsSigma) || !(config.sharpening >= 0.0) ||
      config.max_hamming < 0 || config.max_hamming > 2) {
    char msg[260];
    std::snprintf(msg, sizeof(msg),
                  "invalid detector settings (decimate %g: 1..%g, sigma %g: -%g..%g, threads %d: "
                  ">= 1, sharpening %g: >= 0, max_hamming %d: 0..2, edge_search_px %g: 0..%g, "
                  "upsample_below_px %g: 0..%g)",
                  config.decimate, kMaxDecimate, config.sigma, kMaxAbsSigma, kMaxAbsSigma,
                  config.threads, config.sharpening, config.max_hamming, config.edge_search_px,
                  kMaxEdgeSearchPx, config.upsample_below_px, kMaxUpsampleBelowPx);
    error = msg;
    return nullptr;
  }
  std::unique_ptr<TagDetector> d(new TagDetector());
  d->config_ = config;
  if (share_family != nullptr && share_family->config_.family == config.family &&
      share_family->config_.max_hamming == config.max_hamming) {
    d->family_ = share_family->family_;
  } else {
    d->family_ = entry->create();
    d->destroy_family_ = entry->destroy;
  }
  d->td_ = apriltag_detector_create();
  if (d->family_ == nullptr || d->td_ == nullptr) {
    error = "cannot create the AprilTag detector";
    return nullptr;
  }
  // Decoding tables grow quickly with the bits corrected: build them for max_hamming only.
  // A shared family already has its table (the library builds it only when absent).
  apriltag_detector_add_family_bits(d->td_, d->family_, config.max_hamming);
  d->setDecimate(config.decimate == kDecimateAuto ? 1.0 : config.decimate);
  d->td_->nthreads = config.threads;
  d->td_->quad_sigma = static_cast<float>(config.sigma);
  d->td_->refine_edges = config.refine_edges;
  d->td_->decode_sharpening = config.sharpening;
  d->td_->debug = false;
  if (config.upsample_below_px > 0.0) {
    constexpr std::size_t side =
        static_cast<std::size_t>(kMaxUpsampleRegionPx) * static_cast<std::size_t>(kUpsampleFactor);
    d->upsample_.resize(side * side);
  }
  return d;
}

void TagDetector::setDecimate(double decimate) {
  decimate_ = std::max(1.0, decimate);
  td_->quad_decimate = static_cast<float>(decimate_);
  copy_input_ = config_.sigma != 0.0 && decimate_ <= 1.0;
}

TagDetector::~TagDetector() {
  if (td_ != nullptr) {
    // Destroying a detector frees its families' decoding tables: a detector that borrows
    // its family lets go of it first, so the owner's table stays.
    if (destroy_family_ == nullptr) zarray_clear(td_->tag_families);
    apriltag_detector_destroy(td_);
  }
  if (family_ != nullptr && destroy_family_ != nullptr) destroy_family_(family_);
}

namespace {

// The quad-search image's size for one side, as image_u8_decimate() computes it: 1.5 is
// special-cased, any other factor is truncated to an integer.
int quadImageSide(int side, double decimate) {
  if (decimate <= 1.0) return side;
  if (decimate == 1.5) return side / 3 * 2;
  const int factor = static_cast<int>(decimate);
  return 1 + (side - 1) / factor;
}

// The blur kernel width apriltag_detector_detect() uses for quad_sigma (1: no blur).
int blurKernelPx(double sigma) {
  int ksz = static_cast<int>(4.0 * std::abs(static_cast<float>(sigma)));
  if ((ksz & 1) == 0) ++ksz;
  return ksz;
}

}  // namespace

bool TagDetector::checkImageSize(const DetectorConfig& config, int width, int height,
                                 std::string& error) {
  const int need = std::max(kMinQuadImagePx, blurKernelPx(config.sigma));
  const int qw = width > 0 ? quadImageSide(width, config.decimate) : 0;
  const int qh = height > 0 ? quadImageSide(height, config.decimate) : 0;
  if (qw >= need && qh >= need) return true;
  // kDecimateAuto may choose full resolution; the image must fit that.
  char scale[48] = "the full resolution";
  if (config.decimate > 1.0) std::snprintf(scale, sizeof(scale), "decimate %g", config.decimate);
  char msg[280];
  std::snprintf(msg, sizeof(msg),
                "a %dx%d image is too small for the detector: %s leaves %dx%d px to "
                "search, which must be at least %d px each way (%s)",
                width, height, scale, qw, qh, need,
                need > kMinQuadImagePx ? "the blur kernel of sigma" : "the library's minimum");
  error = msg;
  return false;
}

void TagDetector::reserveFrame(int width, int height) {
  // The library blurs the copy: an upsampled region is copied too (edge refinement reads
  // the unblurred pixels), so the copy holds the larger of the two.
  if (config_.sigma != 0.0)
    copy_.resize(std::max(static_cast<std::size_t>(width) * static_cast<std::size_t>(height),
                          upsample_.size()));
}

int TagDetector::detect(const std::uint8_t* pixels, int width, int height, int stride,
                        core::DetectionSet& out) {
  out.clear();
  if (pixels == nullptr || width <= 0 || height <= 0 || stride < width) return 0;
  upsampled_ = false;
  return run(pixels, width, height, stride, 0, 0, 1, out);
}

namespace {

static_assert(kUpsampleFactor == 2, "upsample2x() is the factor's bilinear kernel");

// Bilinear 2x upsampling of a w x h crop: output pixel j sits at input coordinate
// j / 2 - 0.25 (pixel centres at integers both ways), so each output pixel weighs its
// nearest input pixel 3/4 and the next one 1/4 along each axis (9, 3, 3, 1 sixteenths);
// the border is replicated.
void upsample2x(const std::uint8_t* in, int w, int h, int stride, std::uint8_t* out) {
  const int ow = 2 * w;
  for (int oy = 0; oy < 2 * h; ++oy) {
    const int iy = oy >> 1;
    const int ny = std::clamp((oy & 1) != 0 ? iy + 1 : iy - 1, 0, h - 1);
    const std::uint8_t* a = in + static_cast<std::ptrdiff_t>(iy) * stride;
    const std::uint8_t* b = in + static_cast<std::ptrdiff_t>(ny) * stride;
    std::uint8_t* o = out + static_cast<std::ptrdiff_t>(oy) * ow;
    for (int ox = 0; ox < ow; ++ox) {
      const int ix = ox >> 1;
      const int nx = std::clamp((ox & 1) != 0 ? ix + 1 : ix - 1, 0, w - 1);
      const int v = 9 * a[ix] + 3 * a[nx] + 3 * b[ix] + b[nx] + 8;
      o[ox] = static_cast<std::uint8_t>(v >> 4);
    }
  }
}

}  // namespace

int TagDetector::detectRegion(const std::uint8_t* pixels, int width, int height, int stride,
                              const PixelRect& rect, core::DetectionSet& out, bool upsample) {
  upsampled_ = false;
  if (pixels == nullptr || width <= 0 || height <= 0 || stride < width) return 0;
  const int x0 = std::clamp(rect.x0, 0, width);
  const int y0 = std::clamp(rect.y0, 0, height);
  const int x1 = std::clamp(rect.x0 + rect.width, 0, width);
  const int y1 = std::clamp(rect.y0 + rect.height, 0, height);
  if (x1 - x0 < 8 || y1 - y0 < 8) return 0;
  const std::uint8_t* origin = pixels +
                               static_cast<std::size_t>(y0) * static_cast<std::size_t>(stride) +
                               static_cast<std::size_t>(x0);
  const int w = x1 - x0;
  const int h = y1 - y0;
  if (upsample && !upsample_.empty() && w <= kMaxUpsampleRegionPx && h <= kMaxUpsampleRegionPx) {
    upsample2x(origin, w, h, stride, upsample_.data());
    upsampled_ = true;
    const int uw = kUpsampleFactor * w;
    return run(upsample_.data(), uw, kUpsampleFactor * h, uw, x0, y0, kUpsampleFactor, out);
  }
  return run(origin, w, h, stride, x0, y0, 1, out);
}

int TagDetector::run(const std::uint8_t* pixels, int width, int height, int stride, int x0, int y0,
                     int scale, core::DetectionSet& out) {
  // Too small for the library at the decimation in effect (it reads and writes outside
  // such an image): nothing to find. No message is built, nothing allocated.
  {
    const int need = std::max(kMinQuadImagePx, blurKernelPx(config_.sigma));
    if (quadImageSide(width, decimate_) < need || quadImageSide(height, decimate_) < need) return 0;
  }
  std::uint8_t* buf = const_cast<std::uint8_t*>(pixels);  // read-only unless copy_input_
  int buf_stride = stride;
  if (copy_input_) {
    const std::size_t need = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
    if (copy_.size() < need) copy_.resize(need);  // only if reserveFrame() was not called
    for (int y = 0; y < height; ++y)
      std::memcpy(copy_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(width),
                  pixels + static_cast<std::size_t>(y) * static_cast<std::size_t>(stride),
                  static_cast<std::size_t>(width));
    buf = copy_.data();
    buf_stride = width;
  }
  image_u8_t im{width, height, buf_stride, buf};
  if (hooks_.before != nullptr) hooks_.before(hooks_.context);
  zarray_t* detections = apriltag_detector_detect(td_, &im);
  const int n = zarray_size(detections);
  int reported = 0;
  for (int i = 0; i < n; ++i) {
    apriltag_detection_t* det = nullptr;
    zarray_get(detections, i, &det);
    if (det->hamming > config_.max_hamming) continue;
    ++reported;
    if (det->decision_margin < config_.min_decision_margin) {
      ++low_margin_;
      continue;
    }
    core::TagDetection t;
    t.id = det->id;
    for (int c = 0; c < 4; ++c)
      t.corners_px[static_cast<std::size_t>(c)] =
          core::fromAprilTagPixel(det->p[c][0], det->p[c][1]);
    if (config_.edge_search_px > 0.0) {
      // On the crop the library saw: a corner whose edges cannot all be refitted keeps
      // the library's position.
      core::EdgeRefineOptions o;
      o.range_px = config_.edge_search_px * scale;
      o.border_cells = family_->width_at_border;
      (void)core::refineTagCorners({pixels, width, height, stride}, o, t.corners_px);
    }
    // The crop's pixel (0, 0) is the frame's (x0, y0); an upsampled crop's pixel j is the
    // crop's (j + 0.5) / scale - 0.5.
    for (core::Vec2& c : t.corners_px) {
      if (scale > 1) c = (c + core::Vec2(0.5, 0.5)) / scale - core::Vec2(0.5, 0.5);
      c += core::Vec2(x0, y0);
    }
    t.decision_margin = det->decision_margin;
    t.hamming = det->hamming;
    if (!out.push(t)) ++overflow_;
  }
  apriltag_detections_destroy(detections);
  if (hooks_.after != nullptr) hooks_.after(hooks_.context);
  return reported;
}

}  // namespace tagtruth::firmware
