#include "tagtruth/platform/mock/sim_v4l2_driver.hpp"

#include <linux/videodev2.h>
#include <sys/mman.h>
#include <turbojpeg.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <ctime>

namespace tagtruth::platform::mock {

namespace {

std::int64_t monotonicNowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

int fail(int err) {
  errno = err;
  return -1;
}

template <std::size_t N>
void copyName(std::uint8_t (&dst)[N], const std::string& src) {
  std::memset(dst, 0, N);
  std::memcpy(dst, src.data(), std::min(src.size(), N - 1));
}

constexpr std::uint32_t kOffsetStep = 0x100000;  // QUERYBUF m.offset = index * step

}  // namespace

std::vector<SimV4l2Format> SimV4l2DeviceConfig::defaultFormats() {
  const std::vector<SimV4l2Size> sizes = {{640, 480}, {1280, 720}};
  return {
      {V4L2_PIX_FMT_GREY, sizes, {30, 60}},
      {V4L2_PIX_FMT_YUYV, sizes, {30, 15}},
      {V4L2_PIX_FMT_MJPEG, sizes, {30, 60}},
  };
}

std::vector<SimV4l2Control> SimV4l2DeviceConfig::defaultControls() {
  return {
      {V4L2_CID_BRIGHTNESS, "Brightness", V4L2_CTRL_TYPE_INTEGER, 0, 255, 1, 128, {}, -1},
      {V4L2_CID_GAIN, "Gain", V4L2_CTRL_TYPE_INTEGER, 0, 255, 1, 0, {}, -1},
      {V4L2_CID_EXPOSURE_AUTO,
       "Auto Exposure",
       V4L2_CTRL_TYPE_MENU,
       0,
       3,
       1,
       3,
       {"Auto Mode", "Manual Mode", "Shutter Priority Mode", "Aperture Priority Mode"},
       -1},
      {V4L2_CID_EXPOSURE_ABSOLUTE,
       "Exposure Time, Absolute",
       V4L2_CTRL_TYPE_INTEGER,
       3,
       2047,
       1,
       250,
       {},
       -1},
      {V4L2_CID_FOCUS_ABSOLUTE, "Focus, Absolute", V4L2_CTRL_TYPE_INTEGER, 0, 250, 5, 0, {}, -1},
      {V4L2_CID_FOCUS_AUTO,
       "Focus, Automatic Continuous",
       V4L2_CTRL_TYPE_BOOLEAN,
       0,
       1,
       1,
       1,
       {},
       -1},
  };
}

// Buffers of one REQBUFS; shared by the file that asked and by live mappings, so a
// mapping outlives an unplug as it does in the kernel.
struct SimV4l2Driver::BufferSet {
  struct Buffer {
    std::vector<std::uint8_t> data;
    bool queued = false;
    std::uint64_t order = 0;  // FIFO order among queued buffers
    int mapped = 0;
  };
  std::vector<Buffer> buffers;
  std::uint64_t next_order = 0;
};

struct SimV4l2Driver::Device {
  SimV4l2DeviceConfig config;
  bool present = true;
  int generation = 0;  // bumped by unplug: files of older generations are dead
  std::uint32_t fourcc = 0;
  int width = 0;
  int height = 0;
  int fps = 30;
  std::vector<int> control_values;    // parallel to config.controls
  std::vector<std::uint8_t> scratch;  // rendered luma for YUYV/MJPEG
  // The device's clock: the capture time of its next frame. Frames are produced on
  // demand, back to back one period apart; an unplug adds the real time it lasted, so
  // timestamps across an outage show the gap as a real camera's would.
  std::int64_t clock_ns = 0;
  std::int64_t unplugged_at_ns = 0;
};

struct SimV4l2Driver::File {
  int device = 0;
  int generation = 0;
  std::shared_ptr<BufferSet> set;  // REQBUFS owner
  bool streaming = false;
  std::uint64_t sequence = 0;
};

struct SimV4l2Driver::MappingEntry {
  std::shared_ptr<BufferSet> set;
  int index = 0;
};

SimV4l2Driver::SimV4l2Driver(std::vector<SimV4l2DeviceConfig> devices) {
  for (SimV4l2DeviceConfig& c : devices) {
    auto d = std::make_unique<Device>();
    d->config = std::move(c);
    for (const SimV4l2Control& ctl : d->config.controls)
      d->control_values.push_back(ctl.default_value);
    if (!d->config.formats.empty() && !d->config.formats[0].sizes.empty()) {
      d->fourcc = d->config.formats[0].fourcc;
      d->width = d->config.formats[0].sizes[0].width;
      d->height = d->config.formats[0].sizes[0].height;
      if (!d->config.formats[0].fps.empty()) d->fps = d->config.formats[0].fps[0];
    }
    d->clock_ns = monotonicNowNs();
    devices_.push_back(std::move(d));
  }
  jpeg_ = tjInitCompress();
}

SimV4l2Driver::~SimV4l2Driver() {
  if (jpeg_ != nullptr) tjDestroy(static_cast<tjhandle>(jpeg_));
}

SimV4l2Driver::Device* SimV4l2Driver::deviceOf(const std::string& path) {
  for (auto& d : devices_)
    if (d->config.path == path) return d.get();
  return nullptr;
}

SimV4l2Driver::File* SimV4l2Driver::fileOf(int fd) {
  auto it = files_.find(fd);
  return it == files_.end() ? nullptr : it->second.get();
}

int SimV4l2Driver::open(const char* path, int /*flags*/) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++open_calls_;
  for (std::size_t i = 0; i < devices_.size(); ++i) {
    Device& d = *devices_[i];
    if (d.config.path != path) continue;
    if (!d.present) return fail(ENOENT);
    auto f = std::make_unique<File>();
    f->device = static_cast<int>(i);
    f->generation = d.generation;
    const int fd = next_fd_++;
    files_.emplace(fd, std::move(f));
    return fd;
  }
  return fail(ENOENT);
}

int SimV4l2Driver::close(int fd) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = files_.find(fd);
  if (it == files_.end()) return fail(EBADF);
  files_.erase(it);  // buffers live on while mapped (shared_ptr)
  return 0;
}

void* SimV4l2Driver::mmap(std::size_t length, int /*prot*/, int /*flags*/, int fd, off_t offset) {
  std::lock_guard<std::mutex> lock(mutex_);
  File* f = fileOf(fd);
  if (f == nullptr) {
    errno = EBADF;
    return MAP_FAILED;
  }
  Device& d = *devices_[static_cast<std::size_t>(f->device)];
  if (!d.present || f->generation != d.generation) {
    errno = ENODEV;
    return MAP_FAILED;
  }
  const auto index = static_cast<std::size_t>(offset / kOffsetStep);
  if (!f->set || offset % kOffsetStep != 0 || index >= f->set->buffers.size() ||
      length != f->set->buffers[index].data.size()) {
    errno = EINVAL;
    return MAP_FAILED;
  }
  BufferSet::Buffer& b = f->set->buffers[index];
  void* addr = b.data.data();
  if (mappings_.count(addr) != 0) {  // a second mapping of one buffer: not supported here
    errno = EINVAL;
    return MAP_FAILED;
  }
  ++b.mapped;
  auto entry = std::make_unique<MappingEntry>();
  entry->set = f->set;
  entry->index = static_cast<int>(index);
  mappings_.emplace(addr, std::move(entry));
  return addr;
}

int SimV4l2Driver::munmap(void* addr, std::size_t length) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = mappings_.find(addr);
  if (it == mappings_.end() ||
      it->second->set->buffers[static_cast<std::size_t>(it->second->index)].data.size() != length) {
    ++bad_munmaps_;
    return fail(EINVAL);
  }
  --it->second->set->buffers[static_cast<std::size_t>(it->second->index)].mapped;
  mappings_.erase(it);
  return 0;
}

int SimV4l2Driver::poll(pollfd* fds, nfds_t count, int timeout_ms) {
  std::unique_lock<std::mutex> lock(mutex_);
  // Paced devices: sleep (unlocked) until the earliest polled device's next frame is due.
  std::int64_t due = 0;
  for (nfds_t i = 0; i < count; ++i) {
    File* f = fileOf(fds[i].fd);
    if (f == nullptr) continue;
    const Device& d = *devices_[static_cast<std::size_t>(f->device)];
    if (d.config.paced && f->streaming && (due == 0 || d.clock_ns < due)) due = d.clock_ns;
  }
  if (due != 0) {
    const std::int64_t wait_ns = due - monotonicNowNs();
    if (wait_ns > 0) {
      const std::int64_t limit =
          static_cast<std::int64_t>(timeout_ms < 0 ? 0 : timeout_ms) * 1000000LL;
      const std::int64_t sleep_ns = std::min(wait_ns, limit);
      lock.unlock();
      timespec ts{static_cast<time_t>(sleep_ns / 1000000000LL),
                  static_cast<long>(sleep_ns % 1000000000LL)};
      nanosleep(&ts, nullptr);
      lock.lock();
      if (wait_ns > limit) {
        for (nfds_t i = 0; i < count; ++i) fds[i].revents = 0;
        return 0;
      }
    }
  }
  int ready = 0;
  bool any_stream = false;
  for (nfds_t i = 0; i < count; ++i) {
    pollfd& p = fds[i];
    p.revents = 0;
    File* f = fileOf(p.fd);
    if (f == nullptr) {
      p.revents = POLLNVAL;
    } else {
      Device& d = *devices_[static_cast<std::size_t>(f->device)];
      if (!d.present || f->generation != d.generation) {
        p.revents = POLLERR | POLLHUP;
      } else if (!f->streaming || !f->set) {
        p.revents = POLLERR;
      } else {
        any_stream = true;
        const bool queued = std::any_of(f->set->buffers.begin(), f->set->buffers.end(),
                                        [](const BufferSet::Buffer& b) { return b.queued; });
        p.revents = queued ? static_cast<short>(POLLIN | POLLRDNORM) : POLLERR;
      }
    }
    if (p.revents != 0) ++ready;
  }
  if (any_stream && poll_timeouts_ > 0) {
    --poll_timeouts_;
    for (nfds_t i = 0; i < count; ++i) fds[i].revents = 0;
    return 0;
  }
  return ready;
}

int SimV4l2Driver::ioctl(int fd, unsigned long request, void* arg) {
  std::lock_guard<std::mutex> lock(mutex_);
  File* f = fileOf(fd);
  if (f == nullptr) return fail(EBADF);
  Device& d = *devices_[static_cast<std::size_t>(f->device)];
  if (!d.present || f->generation != d.generation) return fail(ENODEV);
  return deviceIoctl(*f, d, request, arg);
}

void SimV4l2Driver::produce(Device& dev, File& file, int index) {
  BufferSet::Buffer& b = file.set->buffers[static_cast<std::size_t>(index)];
  const int w = dev.width;
  const int h = dev.height;
  const std::uint64_t seq = file.sequence;
  auto render = [&](std::uint8_t* luma, int stride) {
    if (dev.config.renderer) {
      dev.config.renderer(luma, w, h, stride, seq);
      return;
    }
    for (int y = 0; y < h; ++y) {
      std::uint8_t* row = luma + static_cast<std::size_t>(y) * static_cast<std::size_t>(stride);
      for (int x = 0; x < w; ++x) row[x] = simPatternValue(x, y, seq);
    }
  };
  if (dev.fourcc == V4L2_PIX_FMT_GREY) {
    render(b.data.data(), w + dev.config.grey_padding);
  } else {
    render(dev.scratch.data(), w);
    if (dev.fourcc == V4L2_PIX_FMT_YUYV) {
      for (std::size_t i = 0; i < dev.scratch.size(); ++i) {
        b.data[2 * i] = dev.scratch[i];
        b.data[2 * i + 1] = 128;  // U or V: no colour
      }
    }
  }
}

int SimV4l2Driver::deviceIoctl(File& f, Device& d, unsigned long request, void* arg) {
  const SimV4l2DeviceConfig& cfg = d.config;
  auto findFormat = [&](std::uint32_t fourcc) -> const SimV4l2Format* {
    for (const SimV4l2Format& fmt : cfg.formats)
      if (fmt.fourcc == fourcc) return &fmt;
    return nullptr;
  };
  auto fillPix = [&](v4l2_pix_format& pix) {
    pix.width = static_cast<std::uint32_t>(d.width);
    pix.height = static_cast<std::uint32_t>(d.height);
    pix.pixelformat = d.fourcc;
    pix.field = V4L2_FIELD_NONE;
    pix.colorspace = V4L2_COLORSPACE_SRGB;
    const auto w = static_cast<std::uint32_t>(d.width);
    const auto h = static_cast<std::uint32_t>(d.height);
    if (d.fourcc == V4L2_PIX_FMT_GREY) {
      pix.bytesperline = w + static_cast<std::uint32_t>(cfg.grey_padding);
      pix.sizeimage = pix.bytesperline * h;
    } else if (d.fourcc == V4L2_PIX_FMT_YUYV) {
      pix.bytesperline = 2 * w;
      pix.sizeimage = 2 * w * h;
    } else {
      pix.bytesperline = 0;
      pix.sizeimage = static_cast<std::uint32_t>(tjBufSize(d.width, d.height, TJSAMP_GRAY));
    }
  };
  auto controlIndex = [&](std::uint32_t id) -> int {
    for (std::size_t i = 0; i < cfg.controls.size(); ++i)
      if (cfg.controls[i].id == id) return static_cast<int>(i);
    return -1;
  };
  auto controlValueOf = [&](std::uint32_t id) {
    const int i = controlIndex(id);
    return i < 0 ? -1 : d.control_values[static_cast<std::size_t>(i)];
  };
  const bool capture = cfg.capture_node;

  switch (request) {
    case VIDIOC_QUERYCAP: {
      auto* cap = static_cast<v4l2_capability*>(arg);
      std::memset(cap, 0, sizeof(*cap));
      copyName(cap->driver, "uvcvideo");
      copyName(cap->card, cfg.card);
      copyName(cap->bus_info, "usb-sim-1." + std::to_string(f.device + 1));
      cap->version = 0x060100;
      cap->device_caps = capture ? (V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING)
                                 : (V4L2_CAP_META_CAPTURE | V4L2_CAP_STREAMING);
      cap->capabilities = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_META_CAPTURE | V4L2_CAP_STREAMING |
                          V4L2_CAP_DEVICE_CAPS;
      return 0;
    }
    case VIDIOC_ENUM_FMT: {
      auto* desc = static_cast<v4l2_fmtdesc*>(arg);
      if (!capture || desc->type != V4L2_BUF_TYPE_VIDEO_CAPTURE ||
          desc->index >= cfg.formats.size())
        return fail(EINVAL);
      const SimV4l2Format& fmt = cfg.formats[desc->index];
      desc->pixelformat = fmt.fourcc;
      desc->flags = fmt.fourcc == V4L2_PIX_FMT_MJPEG ? V4L2_FMT_FLAG_COMPRESSED : 0;
      const char* name = fmt.fourcc == V4L2_PIX_FMT_MJPEG  ? "Motion-JPEG"
                         : fmt.fourcc == V4L2_PIX_FMT_YUYV ? "YUYV 4:2:2"
                                                           : "8-bit Greyscale";
      copyName(desc->description, name);
      return 0;
    }
    case VIDIOC_ENUM_FRAMESIZES: {
      auto* fs = static_cast<v4l2_frmsizeenum*>(arg);
      const SimV4l2Format* fmt = capture ? findFormat(fs->pixel_format) : nullptr;
      if (fmt == nullptr || fs->index >= fmt->sizes.size()) return fail(EINVAL);
      fs->type = V4L2_FRMSIZE_TYPE_DISCRETE;
      fs->discrete.width = static_cast<std::uint32_t>(fmt->sizes[fs->index].width);
      fs->discrete.height = static_cast<std::uint32_t>(fmt->sizes[fs->index].height);
      return 0;
    }
    case VIDIOC_ENUM_FRAMEINTERVALS: {
      auto* fi = static_cast<v4l2_frmivalenum*>(arg);
      const SimV4l2Format* fmt = capture ? findFormat(fi->pixel_format) : nullptr;
      if (fmt == nullptr || fi->index >= fmt->fps.size()) return fail(EINVAL);
      const bool size_ok =
          std::any_of(fmt->sizes.begin(), fmt->sizes.end(), [&](const SimV4l2Size& s) {
            return s.width == static_cast<int>(fi->width) &&
                   s.height == static_cast<int>(fi->height);
          });
      if (!size_ok) return fail(EINVAL);
      fi->type = V4L2_FRMIVAL_TYPE_DISCRETE;
      fi->discrete.numerator = 1;
      fi->discrete.denominator = static_cast<std::uint32_t>(fmt->fps[fi->index]);
      return 0;
    }
    case VIDIOC_G_FMT: {
      auto* fmt = static_cast<v4l2_format*>(arg);
      if (!capture || fmt->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return fail(EINVAL);
      fillPix(fmt->fmt.pix);
      return 0;
    }
    case VIDIOC_S_FMT: {
      auto* fmt = static_cast<v4l2_format*>(arg);
      if (!capture || fmt->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || cfg.formats.empty())
        return fail(EINVAL);
      if (f.set && !f.set->buffers.empty()) return fail(EBUSY);
      const SimV4l2Format* chosen = findFormat(fmt->fmt.pix.pixelformat);
      if (chosen == nullptr) chosen = &cfg.formats[0];  // drivers fall back, never fail
      const SimV4l2Size* best = nullptr;
      long best_cost = 0;
      for (const SimV4l2Size& s : chosen->sizes) {
        const long cost = std::labs(s.width - static_cast<long>(fmt->fmt.pix.width)) +
                          std::labs(s.height - static_cast<long>(fmt->fmt.pix.height));
        if (best == nullptr || cost < best_cost) {
          best = &s;
          best_cost = cost;
        }
      }
      if (best == nullptr) return fail(EINVAL);
      d.fourcc = chosen->fourcc;
      d.width = best->width;
      d.height = best->height;
      d.scratch.assign(static_cast<std::size_t>(d.width) * static_cast<std::size_t>(d.height), 0);
      if (std::find(chosen->fps.begin(), chosen->fps.end(), d.fps) == chosen->fps.end() &&
          !chosen->fps.empty())
        d.fps = chosen->fps[0];
      fillPix(fmt->fmt.pix);
      return 0;
    }
    case VIDIOC_G_PARM:
    case VIDIOC_S_PARM: {
      auto* parm = static_cast<v4l2_streamparm*>(arg);
      if (!capture || parm->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return fail(EINVAL);
      const SimV4l2Format* fmt = findFormat(d.fourcc);
      if (request == VIDIOC_S_PARM && fmt != nullptr && !fmt->fps.empty()) {
        const v4l2_fract t = parm->parm.capture.timeperframe;
        const double want = t.numerator ? static_cast<double>(t.denominator) / t.numerator : 0.0;
        int best = fmt->fps[0];
        for (int r : fmt->fps)
          if (std::abs(r - want) < std::abs(best - want)) best = r;
        d.fps = best;
      }
      std::memset(&parm->parm, 0, sizeof(parm->parm));
      parm->parm.capture.capability = V4L2_CAP_TIMEPERFRAME;
      parm->parm.capture.timeperframe.numerator = 1;
      parm->parm.capture.timeperframe.denominator = static_cast<std::uint32_t>(d.fps);
      return 0;
    }
    case VIDIOC_QUERYCTRL: {
      auto* q = static_cast<v4l2_queryctrl*>(arg);
      int i = -1;
      if ((q->id & V4L2_CTRL_FLAG_NEXT_CTRL) != 0) {
        const std::uint32_t after =
            q->id & ~(V4L2_CTRL_FLAG_NEXT_CTRL | V4L2_CTRL_FLAG_NEXT_COMPOUND);
        for (std::size_t k = 0; k < cfg.controls.size(); ++k)
          if (cfg.controls[k].id > after &&
              (i < 0 || cfg.controls[k].id < cfg.controls[static_cast<std::size_t>(i)].id))
            i = static_cast<int>(k);
      } else {
        i = controlIndex(q->id);
      }
      if (i < 0) return fail(EINVAL);
      const SimV4l2Control& c = cfg.controls[static_cast<std::size_t>(i)];
      std::memset(q, 0, sizeof(*q));
      q->id = c.id;
      q->type = c.type;
      copyName(q->name, c.name);
      q->minimum = c.minimum;
      q->maximum = c.maximum;
      q->step = c.step;
      q->default_value = c.default_value;
      return 0;
    }
    case VIDIOC_QUERYMENU: {
      auto* m = static_cast<v4l2_querymenu*>(arg);
      const int i = controlIndex(m->id);
      if (i < 0) return fail(EINVAL);
      const SimV4l2Control& c = cfg.controls[static_cast<std::size_t>(i)];
      const long item = static_cast<long>(m->index) - c.minimum;
      if (c.type != V4L2_CTRL_TYPE_MENU || item < 0 ||
          static_cast<std::size_t>(item) >= c.menu.size() ||
          c.menu[static_cast<std::size_t>(item)].empty())
        return fail(EINVAL);
      std::uint8_t name[sizeof(m->name)];
      copyName(name, c.menu[static_cast<std::size_t>(item)]);
      std::memcpy(m->name, name, sizeof(name));
      return 0;
    }
    case VIDIOC_G_CTRL: {
      auto* c = static_cast<v4l2_control*>(arg);
      const int i = controlIndex(c->id);
      if (i < 0) return fail(EINVAL);
      c->value = d.control_values[static_cast<std::size_t>(i)];
      return 0;
    }
    case VIDIOC_S_CTRL: {
      auto* c = static_cast<v4l2_control*>(arg);
      const int i = controlIndex(c->id);
      if (i < 0) return fail(EINVAL);
      const SimV4l2Control& ctl = cfg.controls[static_cast<std::size_t>(i)];
      // uvcvideo: manual values are inactive while their auto mode is on.
      if (c->id == V4L2_CID_FOCUS_ABSOLUTE && controlValueOf(V4L2_CID_FOCUS_AUTO) == 1)
        return fail(EACCES);
      if (c->id == V4L2_CID_EXPOSURE_ABSOLUTE &&
          controlValueOf(V4L2_CID_EXPOSURE_AUTO) != V4L2_EXPOSURE_MANUAL &&
          controlValueOf(V4L2_CID_EXPOSURE_AUTO) != V4L2_EXPOSURE_SHUTTER_PRIORITY)
        return fail(EACCES);
      if (ctl.type == V4L2_CTRL_TYPE_MENU &&
          (c->value < ctl.minimum || c->value > ctl.maximum ||
           ctl.menu[static_cast<std::size_t>(c->value - ctl.minimum)].empty()))
        return fail(EINVAL);
      int v = std::clamp(c->value, ctl.minimum, ctl.maximum);
      if (ctl.step > 1) v = ctl.minimum + (v - ctl.minimum + ctl.step / 2) / ctl.step * ctl.step;
      v = std::min(v, ctl.maximum);
      d.control_values[static_cast<std::size_t>(i)] = ctl.stuck_value >= 0 ? ctl.stuck_value : v;
      c->value = v;
      return 0;
    }
    case VIDIOC_REQBUFS: {
      auto* req = static_cast<v4l2_requestbuffers*>(arg);
      if (!capture || req->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || req->memory != V4L2_MEMORY_MMAP)
        return fail(EINVAL);
      if (f.streaming) return fail(EBUSY);
      if (req->count == 0) {
        if (f.set) {
          for (const BufferSet::Buffer& b : f.set->buffers)
            if (b.mapped > 0) return fail(EBUSY);
        }
        f.set.reset();
        return 0;
      }
      if (f.set && !f.set->buffers.empty()) return fail(EBUSY);
      v4l2_format fmt{};
      fillPix(fmt.fmt.pix);
      const auto n =
          std::min<std::uint32_t>(req->count, static_cast<std::uint32_t>(cfg.max_buffers));
      f.set = std::make_shared<BufferSet>();
      f.set->buffers.resize(n);
      for (BufferSet::Buffer& b : f.set->buffers) b.data.assign(fmt.fmt.pix.sizeimage, 0);
      req->count = n;
      return 0;
    }
    case VIDIOC_QUERYBUF:
    case VIDIOC_QBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || b->memory != V4L2_MEMORY_MMAP || !f.set ||
          b->index >= f.set->buffers.size())
        return fail(EINVAL);
      BufferSet::Buffer& buf = f.set->buffers[b->index];
      if (request == VIDIOC_QBUF) {
        if (buf.queued) return fail(EINVAL);
        buf.queued = true;
        buf.order = f.set->next_order++;
      }
      b->length = static_cast<std::uint32_t>(buf.data.size());
      b->m.offset = b->index * kOffsetStep;
      b->flags =
          (buf.queued ? V4L2_BUF_FLAG_QUEUED : 0u) | (buf.mapped ? V4L2_BUF_FLAG_MAPPED : 0u);
      return 0;
    }
    case VIDIOC_DQBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || b->memory != V4L2_MEMORY_MMAP || !f.set)
        return fail(EINVAL);
      if (!f.streaming) return fail(EINVAL);
      if (eagain_ > 0) {
        --eagain_;
        return fail(EAGAIN);
      }
      int index = -1;
      for (std::size_t i = 0; i < f.set->buffers.size(); ++i) {
        const BufferSet::Buffer& buf = f.set->buffers[i];
        if (buf.queued &&
            (index < 0 || buf.order < f.set->buffers[static_cast<std::size_t>(index)].order))
          index = static_cast<int>(i);
      }
      if (index < 0) return fail(EAGAIN);
      if (cfg.paced && d.clock_ns > monotonicNowNs()) return fail(EAGAIN);  // not exposed yet
      const std::int64_t period = 1000000000LL / std::max(1, d.fps);
      if (sequence_gap_ > 0) {  // frames the device lost: their time passes too
        f.sequence += static_cast<std::uint64_t>(sequence_gap_);
        d.clock_ns += sequence_gap_ * period;
        sequence_gap_ = 0;
      }
      BufferSet::Buffer& buf = f.set->buffers[static_cast<std::size_t>(index)];
      buf.queued = false;
      produce(d, f, index);
      std::uint32_t bytesused = static_cast<std::uint32_t>(buf.data.size());
      if (d.fourcc == V4L2_PIX_FMT_MJPEG) {
        unsigned char* out = buf.data.data();
        unsigned long size = buf.data.size();
        if (tjCompress2(static_cast<tjhandle>(jpeg_), d.scratch.data(), d.width, d.width, d.height,
                        TJPF_GRAY, &out, &size, TJSAMP_GRAY, cfg.jpeg_quality,
                        TJFLAG_NOREALLOC) != 0)
          size = 0;
        if (corrupt_jpeg_ > 0 && size > 64) {
          --corrupt_jpeg_;
          // Keep SOI, wreck the markers after it, cut the rest: what a broken USB
          // transfer of a JPEG looks like.
          std::memset(out + 2, 0x5A, 60);
          size = size / 3;
        }
        bytesused = static_cast<std::uint32_t>(size);
      }
      // clock_ns is the middle of this frame's exposure; the stamp is where the driver
      // takes it (platform/frame_time.hpp states the same relation from the other side).
      const std::int64_t exposure_ns =
          std::max(0, controlValueOf(V4L2_CID_EXPOSURE_ABSOLUTE)) * 100000LL;
      const std::int64_t half = exposure_ns / 2 + cfg.readout_ns / 2;
      last_mid_exposure_ns_ = d.clock_ns;
      const std::int64_t ts = cfg.start_of_exposure_stamps ? d.clock_ns - half : d.clock_ns + half;
      d.clock_ns += period;
      std::memset(b, 0, sizeof(*b));
      b->type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b->memory = V4L2_MEMORY_MMAP;
      b->index = static_cast<std::uint32_t>(index);
      b->bytesused = bytesused;
      b->length = static_cast<std::uint32_t>(buf.data.size());
      b->field = V4L2_FIELD_NONE;
      b->sequence = static_cast<std::uint32_t>(f.sequence);
      b->flags = (buf.mapped ? V4L2_BUF_FLAG_MAPPED : 0u) |
                 (cfg.monotonic_timestamps
                      ? V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC |
                            (cfg.start_of_exposure_stamps ? V4L2_BUF_FLAG_TSTAMP_SRC_SOE
                                                          : V4L2_BUF_FLAG_TSTAMP_SRC_EOF)
                      : V4L2_BUF_FLAG_TIMESTAMP_UNKNOWN);
      if (buffer_errors_ > 0) {
        --buffer_errors_;
        b->flags |= V4L2_BUF_FLAG_ERROR;
      }
      if (cfg.monotonic_timestamps) {
        b->timestamp.tv_sec = static_cast<time_t>(ts / 1000000000LL);
        b->timestamp.tv_usec = static_cast<suseconds_t>((ts % 1000000000LL) / 1000);
      }
      ++f.sequence;
      ++frames_produced_;
      return 0;
    }
    case VIDIOC_STREAMON:
    case VIDIOC_STREAMOFF: {
      const int* type = static_cast<const int*>(arg);
      if (!capture || *type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return fail(EINVAL);
      if (request == VIDIOC_STREAMON) {
        if (!f.set || f.set->buffers.empty()) return fail(EINVAL);
        if (!f.streaming) {
          f.streaming = true;
          f.sequence = 0;
          d.clock_ns = std::max(d.clock_ns, monotonicNowNs());
          ++stream_on_calls_;
        }
      } else {
        f.streaming = false;
        if (f.set)
          for (BufferSet::Buffer& buf : f.set->buffers) buf.queued = false;
      }
      return 0;
    }
    default:
      return fail(ENOTTY);
  }
}

void SimV4l2Driver::injectEagain(int count) {
  std::lock_guard<std::mutex> lock(mutex_);
  eagain_ += count;
}
void SimV4l2Driver::injectPollTimeouts(int count) {
  std::lock_guard<std::mutex> lock(mutex_);
  poll_timeouts_ += count;
}
void SimV4l2Driver::injectSequenceGap(int frames) {
  std::lock_guard<std::mutex> lock(mutex_);
  sequence_gap_ += frames;
}
void SimV4l2Driver::injectCorruptJpeg(int count) {
  std::lock_guard<std::mutex> lock(mutex_);
  corrupt_jpeg_ += count;
}
void SimV4l2Driver::injectBufferErrors(int count) {
  std::lock_guard<std::mutex> lock(mutex_);
  buffer_errors_ += count;
}
void SimV4l2Driver::unplug(const std::string& path) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (Device* d = deviceOf(path)) {
    d->present = false;
    ++d->generation;
    d->unplugged_at_ns = monotonicNowNs();
  }
}
void SimV4l2Driver::replug(const std::string& path) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (Device* d = deviceOf(path)) {
    if (!d->present) d->clock_ns += monotonicNowNs() - d->unplugged_at_ns;
    d->present = true;
    // A replugged UVC camera comes back with its default controls.
    for (std::size_t i = 0; i < d->config.controls.size(); ++i)
      d->control_values[i] = d->config.controls[i].default_value;
  }
}

std::vector<std::string> SimV4l2Driver::devicePaths() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::string> out;
  for (const auto& d : devices_)
    if (d->present) out.push_back(d->config.path);
  return out;
}
int SimV4l2Driver::openCalls() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return open_calls_;
}
int SimV4l2Driver::openFiles() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(files_.size());
}
int SimV4l2Driver::liveMappings() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(mappings_.size());
}
int SimV4l2Driver::badMunmaps() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return bad_munmaps_;
}
int SimV4l2Driver::streamOnCalls() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stream_on_calls_;
}
std::uint64_t SimV4l2Driver::framesProduced() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return frames_produced_;
}
int SimV4l2Driver::controlValue(const std::string& path, std::uint32_t id) const {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& d : devices_) {
    if (d->config.path != path) continue;
    for (std::size_t i = 0; i < d->config.controls.size(); ++i)
      if (d->config.controls[i].id == id) return d->control_values[i];
  }
  return -1;
}

std::int64_t SimV4l2Driver::lastMidExposureNs() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_mid_exposure_ns_;
}
void SimV4l2Driver::setControlValue(const std::string& path, std::uint32_t id, int value) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& d : devices_) {
    if (d->config.path != path) continue;
    for (std::size_t i = 0; i < d->config.controls.size(); ++i)
      if (d->config.controls[i].id == id) d->control_values[i] = value;
  }
}

}  // namespace tagtruth::platform::mock
