#include "detection/tag_tracker.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

namespace tagtruth::firmware {

namespace {

// The library thresholds the image in 4x4-pixel tiles counted from the image's first
// pixel (apriltag_quad_thresh.c, tilesz = 4): regions starting on a multiple of 4 see the
// same tiles as the full frame.
constexpr int kTilePx = 4;

int floorToTile(double v) {
  return static_cast<int>(std::floor(v / kTilePx)) * kTilePx;
}
int ceilToTile(double v) {
  return static_cast<int>(std::ceil(v / kTilePx)) * kTilePx;
}

bool overlaps(const PixelRect& a, const PixelRect& b) {
  return a.x0 < b.x0 + b.width && b.x0 < a.x0 + a.width && a.y0 < b.y0 + b.height &&
         b.y0 < a.y0 + a.height;
}

PixelRect unite(const PixelRect& a, const PixelRect& b) {
  const int x0 = std::min(a.x0, b.x0);
  const int y0 = std::min(a.y0, b.y0);
  const int x1 = std::max(a.x0 + a.width, b.x0 + b.width);
  const int y1 = std::max(a.y0 + a.height, b.y0 + b.height);
  return {x0, y0, x1 - x0, y1 - y0};
}

// Distance of the detection's corners from the region's edge (px): the farther, the more
// of the tag's surroundings the library saw as in the full frame.
double clearance(const core::TagDetection& d, const PixelRect& r) {
  double c = INFINITY;
  for (const core::Vec2& p : d.corners_px) {
    c = std::min(
        {c, p.x() - r.x0, r.x0 + r.width - 1 - p.x(), p.y() - r.y0, r.y0 + r.height - 1 - p.y()});
  }
  return c;
}

// A detection's bounding box and its shortest edge (px).
struct CornerBox {
  core::Vec2 lo, hi;
  double min_edge_px = INFINITY;
};
CornerBox cornerBox(const core::TagDetection& d) {
  CornerBox b{d.corners_px[0], d.corners_px[0]};
  for (std::size_t i = 0; i < 4; ++i) {
    b.lo = b.lo.cwiseMin(d.corners_px[i]);
    b.hi = b.hi.cwiseMax(d.corners_px[i]);
    b.min_edge_px = std::min(b.min_edge_px, (d.corners_px[(i + 1) % 4] - d.corners_px[i]).norm());
  }
  return b;
}

int layoutIndex(const core::TagLayout& layout, int id) {
  const core::TagPlacement* t = layout.find(id);
  return t == nullptr ? -1 : static_cast<int>(t - layout.begin());
}

}  // namespace

const char* trackingStateName(TrackingState state) {
  switch (state) {
    case TrackingState::kSearching:
      return "searching";
    case TrackingState::kTracked:
      return "tracked";
    case TrackingState::kLost:
      return "lost";
  }
  return "?";
}

std::unique_ptr<TagTracker> TagTracker::create(const DetectorConfig& config,
                                               const core::CameraIntrinsics& K,
                                               const core::TagLayout& layout, std::string& error) {
  if (config.full_search_period < 1) {
    error = "[detector] full_search_period must be >= 1";
    return nullptr;
  }
  std::unique_ptr<TagTracker> t(new TagTracker());
  t->config_ = config;
  t->K_ = K;
  t->layout_ = layout;
  // Only the regions are upsampled: the whole-frame searches get no buffer for it (a bad
  // upsample_below_px is refused with the region detectors, below).
  DetectorConfig whole = config;
  whole.upsample_below_px = 0.0;
  t->full_ = TagDetector::create(whole, error);
  if (!t->full_) return nullptr;
  t->full_->reserveFrame(K.width, K.height);
  DetectorConfig region = config;
  region.decimate = 1.0;
  region.threads = 1;
  for (int i = 0; i < config.threads; ++i) {
    t->region_detectors_.push_back(TagDetector::create(region, error, t->full_.get()));
    if (!t->region_detectors_.back()) return nullptr;
    t->region_detectors_.back()->reserveFrame(K.width, K.height);
  }
  t->workers_ = std::make_unique<RoiWorkers>(config.threads - 1);
  if (config.threads >= 2 && config.tracking) {
    DetectorConfig background = whole;
    background.threads = 1;
    t->background_ = TagDetector::create(background, error, t->full_.get());
    if (!t->background_) return nullptr;
    t->background_->reserveFrame(K.width, K.height);
    t->search_pixels_.resize(static_cast<std::size_t>(K.width) *
                             static_cast<std::size_t>(K.height));
    TagTracker* self = t.get();
    t->search_thread_ = std::thread([self] { self->backgroundLoop(); });
  }
  if (config.decimate != kDecimateAuto) t->advice_.decimate = config.decimate;
  return t;
}

TagTracker::~TagTracker() {
  if (search_thread_.joinable()) {
    {
      std::lock_guard<std::mutex> lock(search_mutex_);
      search_stop_ = true;
    }
    search_cv_.notify_all();
    search_thread_.join();
  }
  background_.reset();
  workers_.reset();  // join the threads before their detectors go
  region_detectors_.clear();
  full_.reset();  // owns the shared family: last
}

void TagTracker::setHooks(const LibraryHooks& hooks) {
  full_->setHooks(hooks);
  if (background_) {
    std::lock_guard<std::mutex> lock(search_mutex_);  // not while a search runs
    background_->setHooks(hooks);
  }
  for (std::unique_ptr<TagDetector>& d : region_detectors_) d->setHooks(hooks);
}

void TagTracker::addRegion(const core::Vec2& min_px, const core::Vec2& max_px, double pad_px,
                           int tag, double edge_px, bool seed) {
  if (region_count_ >= static_cast<int>(regions_.size())) return;
  const int w = K_.width;
  const int h = K_.height;
  const int x0 = std::clamp(floorToTile(min_px.x() - pad_px), 0, w);
  const int y0 = std::clamp(floorToTile(min_px.y() - pad_px), 0, h);
  const int x1 = std::clamp(ceilToTile(max_px.x() + pad_px + 1.0), 0, w);
  const int y1 = std::clamp(ceilToTile(max_px.y() + pad_px + 1.0), 0, h);
  if (x1 - x0 < 2 * kTilePx || y1 - y0 < 2 * kTilePx) return;
  Region& r = regions_[static_cast<std::size_t>(region_count_++)];
  r.rect = {x0, y0, x1 - x0, y1 - y0};
  r.tags = tag >= 0 ? (1u << tag) : 0u;
  r.seeded = seed ? r.tags : 0u;
  r.min_edge_px = edge_px;
  r.upsampled = false;
  r.found.clear();
}

void TagTracker::mergeRegions() {
  // Two overlapping regions become their bounding box when that is no larger than the
  // two apart: the overlap is then not searched twice. Otherwise (an L-shaped pair, say)
  // both stay, and a tag found in both is taken once (collectRegions).
  const auto area = [](const PixelRect& r) {
    return static_cast<std::int64_t>(r.width) * static_cast<std::int64_t>(r.height);
  };
  bool merged = true;
  while (merged) {
    merged = false;
    for (int a = 0; a < region_count_ && !merged; ++a) {
      for (int b = a + 1; b < region_count_ && !merged; ++b) {
        Region& ra = regions_[static_cast<std::size_t>(a)];
        Region& rb = regions_[static_cast<std::size_t>(b)];
        if (!overlaps(ra.rect, rb.rect)) continue;
        const PixelRect u = unite(ra.rect, rb.rect);
        if (area(u) > area(ra.rect) + area(rb.rect)) continue;
        ra.rect = u;
        ra.tags |= rb.tags;
        ra.seeded |= rb.seeded;
        ra.min_edge_px = std::min(ra.min_edge_px, rb.min_edge_px);
        rb = regions_[static_cast<std::size_t>(region_count_ - 1)];
        --region_count_;
        merged = true;
      }
    }
  }
}

void TagTracker::regionJob(void* context, int job, int worker) {
  auto* self = static_cast<TagTracker*>(context);
  Region& r = self->regions_[static_cast<std::size_t>(job)];
  const hal::Frame& f = *self->current_;
  r.found.clear();
  const bool small = r.min_edge_px < self->config_.upsample_below_px;
  TagDetector& d = *self->region_detectors_[static_cast<std::size_t>(worker)];
  d.detectRegion(f.pixels, f.width, f.height, f.stride, r.rect, r.found, small);
  r.upsampled = d.upsampled();
}

void TagTracker::searchRegions(const hal::Frame& frame) {
  if (region_count_ == 0) return;
  current_ = &frame;
  workers_->run(region_count_, &TagTracker::regionJob, this);
  current_ = nullptr;
  frame_.regions += region_count_;
  for (int i = 0; i < region_count_; ++i) {
    const Region& r = regions_[static_cast<std::size_t>(i)];
    frame_.region_pixels += static_cast<std::int64_t>(r.rect.width) * r.rect.height;
    if (r.upsampled) {
      ++frame_.upsampled;
      ++stats_.upsampled_regions;
    }
  }
}

void TagTracker::collectRegions() {
  for (int i = 0; i < region_count_; ++i) {
    const Region& r = regions_[static_cast<std::size_t>(i)];
    for (const core::TagDetection& d : r.found) {
      const int idx = layoutIndex(layout_, d.id);
      if (idx < 0) {
        ++stats_.unknown_ids;
        continue;
      }
      Pick& p = picks_[static_cast<std::size_t>(idx)];
      // Found in more than one region: the region made for this tag wins (it was padded
      // for it), then the one that saw more of its surroundings.
      const bool own = (r.tags & (1u << idx)) != 0;
      const double c = clearance(d, r.rect);
      if (p.have && p.from_region && (p.own_region && !own)) continue;
      if (p.have && p.from_region && p.own_region == own && c <= p.clearance_px) continue;
      p.own_region = own;
      p.seeded = (r.seeded & (1u << idx)) != 0;
      p.have = true;
      p.from_region = true;
      p.clearance_px = c;
      p.detection = d;
    }
  }
}

void TagTracker::fullSearch(const hal::Frame& frame) {
  frame_.full_search = true;
  frame_.full_search_decimate = full_->decimate();
  ++stats_.full_searches;
  have_full_search_ = true;
  last_full_search_ = frame_number_;
  full_->detect(frame, full_found_);
  // Tags the regions did not find. At decimate > 1 their corners are the decimated
  // search's: search each again in a region at full resolution (when tracking; without
  // it the full-frame search is all there is, as the library alone would do).
  const bool refine = config_.tracking && full_->decimate() > 1.0;
  region_count_ = 0;
  for (const core::TagDetection& d : full_found_) {
    const int idx = layoutIndex(layout_, d.id);
    if (idx < 0) {
      ++stats_.unknown_ids;
      continue;
    }
    Pick& p = picks_[static_cast<std::size_t>(idx)];
    if (p.have) continue;
    p.have = true;
    p.from_region = false;
    p.own_region = false;
    p.seeded = false;
    p.clearance_px = -1.0;
    p.detection = d;
    if (refine) {
      const CornerBox b = cornerBox(d);
      addRegion(b.lo, b.hi, 0.125 * (b.hi - b.lo).maxCoeff() + 2.0 * kPadPx, idx, b.min_edge_px);
    }
  }
  if (region_count_ == 0) return;
  mergeRegions();
  searchRegions(frame);
  for (int i = 0; i < region_count_; ++i) {
    const Region& r = regions_[static_cast<std::size_t>(i)];
    for (const core::TagDetection& d : r.found) {
      const int idx = layoutIndex(layout_, d.id);
      if (idx < 0) continue;  // counted by the full search already
      Pick& p = picks_[static_cast<std::size_t>(idx)];
      if (p.from_region) continue;  // found where predicted: that one stands
      const double c = clearance(d, r.rect);
      if (p.clearance_px >= 0.0 && c <= p.clearance_px) continue;
      p.clearance_px = c;
      p.detection = d;
    }
  }
}

void TagTracker::backgroundLoop() {
  std::unique_lock<std::mutex> lock(search_mutex_);
  for (;;) {
    search_cv_.wait(lock, [this] { return search_stop_ || search_pending_; });
    if (search_stop_) return;
    search_pending_ = false;
    lock.unlock();
    background_->setDecimate(search_decimate_);
    background_->detect(search_pixels_.data(), search_width_, search_height_, search_width_,
                        background_found_);
    lock.lock();
    search_busy_ = false;
    search_ready_ = true;
  }
}

bool TagTracker::startBackgroundSearch(const hal::Frame& frame) {
  {
    std::lock_guard<std::mutex> lock(search_mutex_);
    if (search_busy_) return false;
  }
  // Not busy: the search thread does not touch the buffer until told to.
  const std::size_t need =
      static_cast<std::size_t>(frame.width) * static_cast<std::size_t>(frame.height);
  if (search_pixels_.size() < need) return false;  // a frame larger than the camera's
  for (int y = 0; y < frame.height; ++y)
    std::memcpy(
        search_pixels_.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(frame.width),
        frame.pixels + static_cast<std::size_t>(y) * static_cast<std::size_t>(frame.stride),
        static_cast<std::size_t>(frame.width));
  search_width_ = frame.width;
  search_height_ = frame.height;
  search_decimate_ = full_->decimate();
  search_frame_number_ = frame_number_;
  {
    std::lock_guard<std::mutex> lock(search_mutex_);
    search_busy_ = true;
    search_pending_ = true;
  }
  search_cv_.notify_one();
  return true;
}

void TagTracker::seedFromBackground() {
  {
    std::lock_guard<std::mutex> lock(search_mutex_);
    if (!search_ready_) return;
    search_ready_ = false;
  }
  // The tags moved since the searched frame: pad by half the tag and a few pixels per
  // frame elapsed, on top of the usual.
  const double frames = static_cast<double>(frame_number_ - search_frame_number_);
  for (const core::TagDetection& d : background_found_) {
    const int idx = layoutIndex(layout_, d.id);
    if (idx < 0) {
      ++stats_.unknown_ids;
      continue;
    }
    if ((tracked_mask_ & (1u << idx)) != 0) continue;  // tracking has it
    const CornerBox b = cornerBox(d);
    const double extent = (b.hi - b.lo).maxCoeff();
    addRegion(b.lo, b.hi, 0.5 * extent + kPadPx * (1.0 + frames), idx, b.min_edge_px, true);
  }
}

void TagTracker::detect(const hal::Frame& frame, const TrackingPrediction& prediction,
                        core::DetectionSet& out) {
  out.clear();
  frame_ = TrackingFrame{};
  ++frame_number_;
  ++stats_.frames;
  for (Pick& p : picks_) p.have = false;
  region_count_ = 0;

  const bool reinitialised =
      have_reinitialisations_ && prediction.reinitialisations != reinitialisations_;
  reinitialisations_ = prediction.reinitialisations;
  have_reinitialisations_ = true;
  const bool predicted = config_.tracking && prediction.valid && have_t_CB_;
  const int w = frame.width;
  const int h = frame.height;
  std::uint32_t expected = 0;
  if (predicted) {
    const double min_facing = std::cos(kMaxViewAngleDeg * core::kRadPerDeg);
    const double f = std::max(K_.fx, K_.fy);
    for (std::size_t i = 0; i < layout_.size(); ++i) {
      const core::TagPlacement& tag = layout_[i];
      core::ProjectedTag p;
      if (!core::projectTag(K_, tag, prediction.R_CB, t_CB_, p)) continue;
      if (p.facing_cos < min_facing) continue;
      if (p.max_px.x() < 0.0 || p.max_px.y() < 0.0 || p.min_px.x() > w - 1.0 ||
          p.min_px.y() > h - 1.0)
        continue;
      if (p.min_px.x() >= 0.0 && p.min_px.y() >= 0.0 && p.max_px.x() <= w - 1.0 &&
          p.max_px.y() <= h - 1.0)
        expected |= 1u << i;
      // Pad: the tag's white ring (one cell of the family's ten, an eighth of the black
      // square), kPadPx so the library's threshold tiles around the tag's edge see the
      // same neighbourhood as in the full frame (3x3 tiles of 4 px), and 4 sigma of where
      // the prediction may be wrong (an attitude error moves a corner by the error times
      // its lever arm about the body origin, over the depth).
      core::Vec3 arm;
      arm.noalias() = prediction.R_CB * tag.p_B;
      const double lever_m = arm.norm() + 0.75 * tag.size_m;
      const double sigma_px = f * prediction.sigma_rad * lever_m / std::max(p.depth_m, 0.05);
      const double extent = (p.max_px - p.min_px).maxCoeff();
      const double pad = std::min(0.125 * extent + 4.0 * sigma_px + kPadPx, 0.25 * std::max(w, h));
      addRegion(p.min_px, p.max_px, pad, static_cast<int>(i), p.min_edge_px);
    }
  }
  if (background_) seedFromBackground();
  if (region_count_ > 0) {
    mergeRegions();
    searchRegions(frame);
    collectRegions();
  }
  frame_.expected = std::popcount(expected);

  std::uint32_t found = 0;
  for (std::size_t i = 0; i < layout_.size(); ++i)
    if (picks_[i].have) found |= 1u << i;

  // A tag tracked in the previous frame and predicted inside the image is missing: the
  // prediction may be off. Once per tag and period, so an occluded tag does not make
  // every frame a full-frame search.
  bool missing = false;
  const std::uint32_t gone = expected & tracked_mask_ & ~found;
  for (std::size_t i = 0; i < layout_.size(); ++i) {
    if ((gone & (1u << i)) == 0 || frame_number_ < no_trigger_until_[i]) continue;
    missing = true;
    no_trigger_until_[i] = frame_number_ + static_cast<std::uint64_t>(config_.full_search_period);
  }
  const bool periodic =
      !have_full_search_ ||
      frame_number_ - last_full_search_ >= static_cast<std::uint64_t>(config_.full_search_period);
  if (!predicted || reinitialised || found == 0) {
    fullSearch(frame);
  } else if (missing || periodic) {
    if (!background_) {
      fullSearch(frame);
    } else if (startBackgroundSearch(frame)) {
      frame_.background_search = true;
      ++stats_.full_searches;
      have_full_search_ = true;
      last_full_search_ = frame_number_;
    }
  }

  found = 0;
  for (std::size_t i = 0; i < layout_.size(); ++i) {
    const Pick& p = picks_[i];
    if (!p.have) continue;
    found |= 1u << i;
    if (p.from_region && !p.seeded) {
      ++frame_.tracked;
    } else {
      ++frame_.from_full_search;
    }
    if (!out.push(p.detection)) break;
  }
  tracked_mask_ = found;
  stats_.tracked_tags += static_cast<std::uint64_t>(frame_.tracked);
  stats_.full_search_tags += static_cast<std::uint64_t>(frame_.from_full_search);
  std::uint64_t low = full_->lowMarginCount();
  for (const std::unique_ptr<TagDetector>& d : region_detectors_) low += d->lowMarginCount();
  stats_.low_margin = low;

  if (!predicted) {
    frame_.state = TrackingState::kSearching;
    ++stats_.searching_frames;
  } else if (frame_.tracked > 0) {
    frame_.state = TrackingState::kTracked;
  } else if (found != 0) {
    frame_.state = TrackingState::kSearching;
    ++stats_.searching_frames;
  } else {
    frame_.state = TrackingState::kLost;
    ++stats_.lost_frames;
  }
}

void TagTracker::notePose(const core::BodyPoseResult& pose) {
  if (!pose.ok) return;
  t_CB_ = pose.t_CB;
  have_t_CB_ = true;
  TagSizeAdvice a = adviseTagSize(K_, layout_, pose.R_CB, pose.t_CB);
  if (!a.known) return;
  if (config_.decimate != kDecimateAuto) a.decimate = config_.decimate;
  // Hysteresis: the tags' size changes with attitude; re-decide only when the smallest
  // has moved by more than 15 % since the last decision.
  if (advice_.known && std::abs(a.smallest_px - advice_.smallest_px) <= 0.15 * advice_.smallest_px)
    return;
  const bool changed =
      !advice_.known || a.decimate != advice_.decimate || a.too_small != advice_.too_small;
  advice_ = a;
  if (changed) ++advice_version_;
  if (config_.decimate == kDecimateAuto) full_->setDecimate(a.decimate);
}

}  // namespace tagtruth::firmware
