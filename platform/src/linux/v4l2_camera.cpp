#include "tagtruth/platform/linux/v4l2_camera.hpp"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <strings.h>
#include <sys/mman.h>
#include <turbojpeg.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdarg>
#include <cstring>
#include <ctime>

#include "tagtruth/platform/frame_time.hpp"
#include "tagtruth/posix/monotonic_ns.hpp"

namespace tagtruth::platform {

namespace {

void sleepNs(std::int64_t ns) {
  if (ns <= 0) return;
  timespec ts{static_cast<time_t>(ns / 1000000000LL), static_cast<long>(ns % 1000000000LL)};
  while (nanosleep(&ts, &ts) == -1 && errno == EINTR) {
  }
}

std::uint32_t fourccOf(V4l2PixelFormat f) {
  switch (f) {
    case V4l2PixelFormat::kGrey:
      return V4L2_PIX_FMT_GREY;
    case V4l2PixelFormat::kYuyv:
      return V4L2_PIX_FMT_YUYV;
    case V4l2PixelFormat::kMjpeg:
      return V4L2_PIX_FMT_MJPEG;
    case V4l2PixelFormat::kAuto:
      break;
  }
  return 0;
}

}  // namespace

bool parseV4l2PixelFormat(const std::string& text, V4l2PixelFormat& out) {
  const char* t = text.c_str();
  if (strcasecmp(t, "auto") == 0)
    out = V4l2PixelFormat::kAuto;
  else if (strcasecmp(t, "GREY") == 0 || strcasecmp(t, "GRAY") == 0)
    out = V4l2PixelFormat::kGrey;
  else if (strcasecmp(t, "YUYV") == 0)
    out = V4l2PixelFormat::kYuyv;
  else if (strcasecmp(t, "MJPG") == 0 || strcasecmp(t, "MJPEG") == 0)
    out = V4l2PixelFormat::kMjpeg;
  else
    return false;
  return true;
}

V4l2Camera::V4l2Camera(V4l2Io& io, V4l2CameraOptions options)
    : io_(io), options_(std::move(options)) {}

V4l2Camera::~V4l2Camera() {
  stop();
  for (Mapping& m : orphans_) {
    if (m.start != nullptr) io_.munmap(m.start, m.length);
    m = Mapping{};
  }
  if (jpeg_ != nullptr) tjDestroy(static_cast<tjhandle>(jpeg_));
}

void V4l2Camera::setError(const char* fmt, ...) {
  va_list args;
  va_start(args, fmt);
  std::vsnprintf(last_error_.data(), last_error_.size(), fmt, args);
  va_end(args);
}

void V4l2Camera::logLine(const char* fmt, ...) {
  if (options_.log == nullptr) return;
  std::fprintf(options_.log, "v4l2 %s: ", options_.device.c_str());
  va_list args;
  va_start(args, fmt);
  std::vfprintf(options_.log, fmt, args);
  va_end(args);
  std::fputc('\n', options_.log);
}

hal::Status V4l2Camera::start() {
  if (started_) return hal::Status::kOk;
  if (options_.width <= 0 || options_.height <= 0 || !(options_.fps > 0.0) ||
      options_.buffer_count < 2 || options_.buffer_count > kMaxBuffers || options_.pool_size < 1 ||
      options_.pool_size > kMaxPool) {
    setError("%s: bad options (size %dx%d, fps %g, buffers %d of 2..%d, pool %d of 1..%d)",
             options_.device.c_str(), options_.width, options_.height, options_.fps,
             options_.buffer_count, kMaxBuffers, options_.pool_size, kMaxPool);
    return hal::Status::kInvalidArgument;
  }
  const std::size_t frame_bytes =
      static_cast<std::size_t>(options_.width) * static_cast<std::size_t>(options_.height);
  pool_.assign(frame_bytes * static_cast<std::size_t>(options_.pool_size), 0);
  pool_lent_.fill(false);
  if (jpeg_ == nullptr) jpeg_ = tjInitDecompress();
  controls_.reserve(8);
  const hal::Status s = openDevice();
  if (s != hal::Status::kOk) return s;
  started_ = true;
  lost_ = false;
  have_last_ = false;
  rebase_pending_ = false;
  return hal::Status::kOk;
}

void V4l2Camera::stop() {
  if (fd_ >= 0) closeDevice(false);
  started_ = false;
  lost_ = false;
}

hal::Status V4l2Camera::openDevice() {
  const char* path = options_.device.c_str();
  fd_ = io_.open(path, O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0) {
    const int err = errno;
    setError("cannot open %s: %s", path, std::strerror(err));
    return hal::Status::kIoError;
  }
  v4l2_capability cap{};
  if (v4l2Ioctl(io_, fd_, VIDIOC_QUERYCAP, &cap) == -1) {
    const int err = errno;
    setError("%s: VIDIOC_QUERYCAP failed: %s (not a V4L2 device?)", path, std::strerror(err));
    closeDevice(false);
    return hal::Status::kIoError;
  }
  const std::uint32_t caps =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) != 0 ? cap.device_caps : cap.capabilities;
  if ((caps & V4L2_CAP_VIDEO_CAPTURE) == 0 || (caps & V4L2_CAP_STREAMING) == 0) {
    setError(
        "%s (%s) is not a streaming video capture node (a metadata node? try the "
        "other /dev/video* of this camera; see `tagtruth cameras`)",
        path, reinterpret_cast<const char*>(cap.card));
    closeDevice(false);
    return hal::Status::kIoError;
  }
  hal::Status s = negotiate();
  if (s == hal::Status::kOk) {
    applyControls();
    readExposure();
    s = mapBuffers();
  }
  if (s == hal::Status::kOk) {
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (v4l2Ioctl(io_, fd_, VIDIOC_STREAMON, &type) == -1) {
      const int err = errno;
      setError("%s: VIDIOC_STREAMON failed: %s", path, std::strerror(err));
      s = hal::Status::kIoError;
    } else {
      streaming_ = true;
    }
  }
  if (s != hal::Status::kOk) closeDevice(false);
  stalled_ms_ = 0;
  return s;
}

hal::Status V4l2Camera::negotiate() {
  const char* path = options_.device.c_str();
  // What the device offers.
  std::array<std::uint32_t, 32> offered{};
  int n_offered = 0;
  for (std::uint32_t i = 0; n_offered < static_cast<int>(offered.size()); ++i) {
    v4l2_fmtdesc d{};
    d.index = i;
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (v4l2Ioctl(io_, fd_, VIDIOC_ENUM_FMT, &d) == -1) break;
    offered[static_cast<std::size_t>(n_offered++)] = d.pixelformat;
  }
  const std::uint32_t preferred_auto[] = {V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_MJPEG};
  const std::uint32_t forced[] = {fourccOf(options_.format)};
  const bool is_auto = options_.format == V4l2PixelFormat::kAuto;
  const std::uint32_t* wanted = is_auto ? preferred_auto : forced;
  const int n_wanted = is_auto ? 3 : 1;
  std::uint32_t chosen = 0;
  for (int w = 0; w < n_wanted && chosen == 0; ++w)
    for (int o = 0; o < n_offered; ++o)
      if (offered[static_cast<std::size_t>(o)] == wanted[w]) chosen = wanted[w];
  if (chosen == 0) {
    char list[32 * 5 + 1] = "";
    for (int o = 0; o < n_offered; ++o) {
      char name[5];
      fourccToString(offered[static_cast<std::size_t>(o)], name);
      std::strcat(list, o ? " " : "");
      std::strcat(list, name);
    }
    setError("%s offers no usable pixel format (wanted %s; it offers: %s)", path,
             is_auto ? "GREY, YUYV or MJPG" : "the configured one", n_offered ? list : "nothing");
    return hal::Status::kNotSupported;
  }

  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  fmt.fmt.pix.width = static_cast<std::uint32_t>(options_.width);
  fmt.fmt.pix.height = static_cast<std::uint32_t>(options_.height);
  fmt.fmt.pix.pixelformat = chosen;
  fmt.fmt.pix.field = V4L2_FIELD_NONE;
  if (v4l2Ioctl(io_, fd_, VIDIOC_S_FMT, &fmt) == -1) {
    const int err = errno;
    setError("%s: VIDIOC_S_FMT failed: %s", path, std::strerror(err));
    return hal::Status::kIoError;
  }
  char name[5];
  fourccToString(fmt.fmt.pix.pixelformat, name);
  if (fmt.fmt.pix.pixelformat != chosen ||
      fmt.fmt.pix.width != static_cast<std::uint32_t>(options_.width) ||
      fmt.fmt.pix.height != static_cast<std::uint32_t>(options_.height)) {
    char want[5];
    fourccToString(chosen, want);
    setError(
        "%s: asked for %s %dx%d, the driver chose %s %ux%u (the camera's intrinsics "
        "belong to one size: configure a size the device offers, see `tagtruth cameras`)",
        path, want, options_.width, options_.height, name, fmt.fmt.pix.width, fmt.fmt.pix.height);
    return hal::Status::kInvalidArgument;
  }
  fourcc_ = chosen;
  const int min_stride = chosen == V4L2_PIX_FMT_YUYV ? 2 * options_.width : options_.width;
  stride_ = static_cast<int>(fmt.fmt.pix.bytesperline);
  if (chosen != V4L2_PIX_FMT_MJPEG && stride_ < min_stride) stride_ = min_stride;

  // Frame rate: time per frame as a fraction; the driver answers with what it chose.
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  parm.parm.capture.timeperframe.numerator = 1000;
  parm.parm.capture.timeperframe.denominator =
      static_cast<std::uint32_t>(std::lround(options_.fps * 1000.0));
  fps_ = options_.fps;
  if (v4l2Ioctl(io_, fd_, VIDIOC_S_PARM, &parm) == -1) {
    const int err = errno;
    logLine("cannot set the frame rate (VIDIOC_S_PARM: %s); assuming %g fps", std::strerror(err),
            options_.fps);
  } else if (parm.parm.capture.timeperframe.numerator != 0 &&
             parm.parm.capture.timeperframe.denominator != 0) {
    fps_ = static_cast<double>(parm.parm.capture.timeperframe.denominator) /
           static_cast<double>(parm.parm.capture.timeperframe.numerator);
    if (std::fabs(fps_ - options_.fps) > 0.01)
      logLine("asked for %g fps, the driver runs at %g fps", options_.fps, fps_);
  }
  frame_period_ns_ = static_cast<std::int64_t>(std::llround(1e9 / fps_));
  logLine("%s %dx%d at %g fps (stride %d)", name, options_.width, options_.height, fps_, stride_);
  return hal::Status::kOk;
}

void V4l2Camera::applyControls() {
  controls_.clear();
  auto set = [this](const char* control_name, std::uint32_t id, int value, bool quiet) {
    V4l2ControlResult r;
    r.name = control_name;
    r.id = id;
    r.requested = value;
    v4l2_queryctrl q{};
    q.id = id;
    if (v4l2Ioctl(io_, fd_, VIDIOC_QUERYCTRL, &q) == -1 || (q.flags & V4L2_CTRL_FLAG_DISABLED)) {
      if (!quiet) logLine("the device has no control %s: not set", control_name);
      controls_.push_back(r);
      return;
    }
    r.supported = true;
    v4l2_control c{};
    c.id = id;
    c.value = value;
    const bool set_ok = v4l2Ioctl(io_, fd_, VIDIOC_S_CTRL, &c) == 0;
    const int set_err = set_ok ? 0 : errno;
    c.value = 0;
    const bool read_ok = v4l2Ioctl(io_, fd_, VIDIOC_G_CTRL, &c) == 0;
    r.actual = read_ok ? c.value : 0;
    r.ok = set_ok && read_ok && r.actual == value;
    if (!set_ok)
      logLine("setting %s = %d failed: %s (range %d..%d)", control_name, value,
              std::strerror(set_err), q.minimum, q.maximum);
    else if (!read_ok)
      logLine("%s = %d set, but reading it back failed", control_name, value);
    else if (r.actual != value)
      logLine("%s: asked for %d, the device reports %d (range %d..%d step %d)", control_name, value,
              r.actual, q.minimum, q.maximum, q.step);
    controls_.push_back(r);
  };
  // Auto modes first: UVC cameras refuse the manual value while the auto mode is on.
  if (options_.autofocus_off || options_.focus_absolute >= 0)
    set("focus_automatic_continuous", V4L2_CID_FOCUS_AUTO, 0, options_.focus_absolute < 0);
  if (options_.focus_absolute >= 0)
    set("focus_absolute", V4L2_CID_FOCUS_ABSOLUTE, options_.focus_absolute, false);
  if (options_.exposure_100us >= 0) {
    set("auto_exposure", V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL, false);
    set("exposure_time_absolute", V4L2_CID_EXPOSURE_ABSOLUTE, options_.exposure_100us, false);
  }
  if (options_.gain >= 0) set("gain", V4L2_CID_GAIN, options_.gain, false);
}

void V4l2Camera::readExposure() {
  frames_since_exposure_read_ = 0;
  v4l2_control c{};
  c.id = V4L2_CID_EXPOSURE_AUTO;
  const bool was_auto = auto_exposure_;
  auto_exposure_ = v4l2Ioctl(io_, fd_, VIDIOC_G_CTRL, &c) == 0 && c.value != V4L2_EXPOSURE_MANUAL &&
                   c.value != V4L2_EXPOSURE_SHUTTER_PRIORITY;
  c = v4l2_control{};
  c.id = V4L2_CID_EXPOSURE_ABSOLUTE;
  // exposure_time_absolute counts 100 us units (V4L2 camera control reference).
  exposure_ns_ = v4l2Ioctl(io_, fd_, VIDIOC_G_CTRL, &c) == 0 && c.value > 0
                     ? static_cast<std::int64_t>(c.value) * 100000LL
                     : 0;
  if (exposure_ns_ == 0 && !exposure_warned_) {
    logLine(
        "no exposure_time_absolute to read: frame times are the driver's stamps, not "
        "mid-exposure");
    exposure_warned_ = true;
  }
  if (auto_exposure_ && !was_auto)
    logLine(
        "auto exposure is on: the exposure (%.1f ms now) is read again every second for "
        "mid-exposure times; set exposure_100us to fix it",
        static_cast<double>(exposure_ns_) * 1e-6);
}

hal::Status V4l2Camera::mapBuffers() {
  const char* path = options_.device.c_str();
  v4l2_requestbuffers req{};
  req.count = static_cast<std::uint32_t>(options_.buffer_count);
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (v4l2Ioctl(io_, fd_, VIDIOC_REQBUFS, &req) == -1) {
    const int err = errno;
    setError("%s: VIDIOC_REQBUFS failed: %s (no memory-mapped streaming?)", path,
             std::strerror(err));
    return hal::Status::kNotSupported;
  }
  if (req.count < 2) {
    setError("%s: the driver granted %u buffers (need at least 2)", path, req.count);
    return hal::Status::kIoError;
  }
  buffer_count_ = std::min(static_cast<int>(req.count), kMaxBuffers);
  queued_ = 0;
  for (int i = 0; i < buffer_count_; ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = static_cast<std::uint32_t>(i);
    if (v4l2Ioctl(io_, fd_, VIDIOC_QUERYBUF, &b) == -1) {
      const int err = errno;
      setError("%s: VIDIOC_QUERYBUF %d failed: %s", path, i, std::strerror(err));
      return hal::Status::kIoError;
    }
    void* p =
        io_.mmap(b.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, static_cast<off_t>(b.m.offset));
    if (p == MAP_FAILED) {
      const int err = errno;
      setError("%s: mmap of buffer %d failed: %s", path, i, std::strerror(err));
      return hal::Status::kIoError;
    }
    maps_[static_cast<std::size_t>(i)] = Mapping{p, b.length, false};
    if (!requeue(i)) return hal::Status::kIoError;
  }
  return hal::Status::kOk;
}

void V4l2Camera::closeDevice(bool lost) {
  if (streaming_) {
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    (void)v4l2Ioctl(io_, fd_, VIDIOC_STREAMOFF, &type);
    streaming_ = false;
  }
  bool any_orphan = false;
  for (int i = 0; i < kMaxBuffers; ++i) {
    Mapping& m = maps_[static_cast<std::size_t>(i)];
    if (m.start == nullptr) continue;
    if (m.lent) {
      // The loop still reads this frame: keep the mapping until release().
      for (Mapping& o : orphans_)
        if (o.start == nullptr) {
          o = m;
          break;
        }
      any_orphan = true;
    } else {
      io_.munmap(m.start, m.length);
    }
    m = Mapping{};
  }
  if (!lost && !any_orphan && fd_ >= 0) {
    v4l2_requestbuffers req{};
    req.count = 0;
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    (void)v4l2Ioctl(io_, fd_, VIDIOC_REQBUFS, &req);
  }
  if (fd_ >= 0) io_.close(fd_);
  fd_ = -1;
  queued_ = 0;
  requeue_failed_errno_ = 0;
  buffer_count_ = 0;
}

bool V4l2Camera::requeue(int index) {
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  b.index = static_cast<std::uint32_t>(index);
  if (v4l2Ioctl(io_, fd_, VIDIOC_QBUF, &b) == -1) {
    const int err = errno;
    setError("%s: VIDIOC_QBUF %d failed: %s", options_.device.c_str(), index, std::strerror(err));
    errno = err;  // the callers report it
    return false;
  }
  ++queued_;
  return true;
}

int V4l2Camera::freePoolSlot() const {
  for (int i = 0; i < options_.pool_size; ++i)
    if (!pool_lent_[static_cast<std::size_t>(i)]) return i;
  return -1;
}

hal::Status V4l2Camera::loseDevice(const char* why, int err) {
  setError("%s lost (%s%s%s): the loop goes on predict-only; reopening with backoff",
           options_.device.c_str(), why, err ? ": " : "", err ? std::strerror(err) : "");
  logLine("%s", last_error_.data());
  closeDevice(true);
  lost_ = true;
  rebase_pending_ = have_last_;
  backoff_ms_ = std::max(1, options_.backoff_initial_ms);
  next_reopen_ns_ = posix::monotonicNs() + static_cast<std::int64_t>(backoff_ms_) * 1000000LL;
  return hal::Status::kDeviceLost;
}

hal::Status V4l2Camera::waitForReopen(int timeout_ms) {
  const std::int64_t now = posix::monotonicNs();
  const std::int64_t deadline =
      now + static_cast<std::int64_t>(std::max(0, timeout_ms)) * 1000000LL;
  if (next_reopen_ns_ > deadline) {
    sleepNs(deadline - now);
    return hal::Status::kDeviceLost;
  }
  sleepNs(next_reopen_ns_ - now);
  ++reopen_attempts_;
  if (openDevice() == hal::Status::kOk) {
    lost_ = false;
    ++reconnects_;
    logLine("reopened after %d attempt(s); streaming again", reopen_attempts_);
    return hal::Status::kOk;
  }
  backoff_ms_ = std::min(backoff_ms_ * 2, std::max(backoff_ms_, options_.backoff_max_ms));
  next_reopen_ns_ = posix::monotonicNs() + static_cast<std::int64_t>(backoff_ms_) * 1000000LL;
  return hal::Status::kDeviceLost;
}

hal::Status V4l2Camera::acquire(hal::Frame& frame, int timeout_ms) {
  if (!started_) {
    setError("%s: acquire() before start()", options_.device.c_str());
    return hal::Status::kInvalidArgument;
  }
  const std::int64_t t0 = posix::monotonicNs();
  const std::int64_t deadline = t0 + static_cast<std::int64_t>(std::max(0, timeout_ms)) * 1000000LL;
  if (lost_) {
    const hal::Status s = waitForReopen(timeout_ms);
    if (s != hal::Status::kOk) return s;
  }
  // A buffer that could not go back to the driver (release() after an unplug) is out of
  // the stream for good. Once every buffer is out, nothing would touch the dead fd again
  // and kWouldBlock would come back forever: the loss must be reported here.
  if (requeue_failed_errno_ != 0) return loseDevice("VIDIOC_QBUF failed", requeue_failed_errno_);
  if (queued_ == 0) return hal::Status::kWouldBlock;  // the loop holds every buffer
  const bool decoded = fourcc_ != V4L2_PIX_FMT_GREY;
  if (decoded && freePoolSlot() < 0) return hal::Status::kWouldBlock;

  for (;;) {
    const std::int64_t now = posix::monotonicNs();
    const int remaining_ms =
        static_cast<int>(std::max<std::int64_t>(0, (deadline - now + 999999) / 1000000));
    pollfd p{fd_, POLLIN, 0};
    const int r = io_.poll(&p, 1, remaining_ms);
    if (r == -1) {
      if (errno == EINTR) continue;
      return loseDevice("poll failed", errno);
    }
    if (r == 0) {
      stalled_ms_ += std::max(1, remaining_ms);
      if (stalled_ms_ >= options_.stall_ms) return loseDevice("stalled: no frame in time", 0);
      setError("%s: no frame within %d ms", options_.device.c_str(), timeout_ms);
      return hal::Status::kTimeout;
    }
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    if (v4l2Ioctl(io_, fd_, VIDIOC_DQBUF, &b) == -1) {
      const int err = errno;
      if (err == EAGAIN) {
        // poll woke without a filled buffer (spurious, or the error bits): try again
        // within the caller's timeout.
        if (posix::monotonicNs() < deadline) continue;
        return hal::Status::kTimeout;
      }
      return loseDevice("VIDIOC_DQBUF failed", err);
    }
    --queued_;
    stalled_ms_ = 0;
    const int index = static_cast<int>(b.index);
    if (index < 0 || index >= buffer_count_) return loseDevice("driver returned a bad index", 0);
    const bool monotonic =
        (b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
    if (!monotonic && !timestamp_warned_) {
      logLine("driver timestamps are not CLOCK_MONOTONIC: using the dequeue time");
      timestamp_warned_ = true;
    }
    monotonic_timestamps_ = monotonic;
    const std::int64_t stamp = monotonic
                                   ? static_cast<std::int64_t>(b.timestamp.tv_sec) * 1000000000LL +
                                         static_cast<std::int64_t>(b.timestamp.tv_usec) * 1000LL
                                   : posix::monotonicNs();
    // Auto exposure moves the exposure time: read it again about once a second (one
    // ioctl, no allocation).
    if (auto_exposure_ && ++frames_since_exposure_read_ >= static_cast<int>(fps_ + 0.5))
      readExposure();
    // The dequeue time comes after the end of the frame, like an EOF stamp.
    stamp_soe_ =
        monotonic && (b.flags & V4L2_BUF_FLAG_TSTAMP_SRC_MASK) == V4L2_BUF_FLAG_TSTAMP_SRC_SOE;
    const std::int64_t ts = midExposureNs(
        stamp, stamp_soe_ ? TimestampSource::kStartOfExposure : TimestampSource::kEndOfFrame,
        exposure_ns_, std::llround(std::max(0.0, options_.readout_s) * 1e9));
    if ((b.flags & V4L2_BUF_FLAG_ERROR) != 0) {
      // The driver says the frame is damaged (USB packet loss): keep the sequence
      // bookkeeping, skip the frame.
      (void)deliver(frame, -1, 0, b.sequence, ts);
      ++stats_.errors;
      setError("%s: the driver flagged frame %u as damaged", options_.device.c_str(), b.sequence);
      if (!requeue(index)) return loseDevice("VIDIOC_QBUF failed", errno);
      return hal::Status::kSkipped;
    }
    return deliver(frame, index, b.bytesused, b.sequence, ts);
  }
}

hal::Status V4l2Camera::deliver(hal::Frame& frame, int index, std::uint32_t bytesused,
                                std::uint32_t sequence, std::int64_t timestamp_ns) {
  // Sequence: the driver's, made continuous across reopens (gaps = drops).
  std::uint64_t seq = 0;
  if (!have_last_) {
    sequence_base_ = 0;
    seq = sequence;
  } else if (rebase_pending_) {
    std::int64_t missed = 0;
    if (frame_period_ns_ > 0 && timestamp_ns > last_capture_ns_)
      missed = std::max<std::int64_t>(
          0, std::llround(static_cast<double>(timestamp_ns - last_capture_ns_) /
                          static_cast<double>(frame_period_ns_)) -
                 1);
    sequence_base_ = last_sequence_ + 1 + static_cast<std::uint64_t>(missed) - sequence;
    stats_.dropped += static_cast<std::uint64_t>(missed);
    seq = sequence_base_ + sequence;
  } else {
    const std::uint32_t gap = sequence - last_driver_sequence_ - 1u;  // modulo 2^32
    if (sequence > last_driver_sequence_ || (last_driver_sequence_ - sequence) > 0x80000000u) {
      stats_.dropped += gap;
    } else {
      sequence_base_ = last_sequence_ + 1 - sequence;  // the driver restarted its count
    }
    seq = sequence_base_ + sequence;
  }
  rebase_pending_ = false;
  have_last_ = true;
  last_driver_sequence_ = sequence;
  last_sequence_ = seq;
  last_capture_ns_ = timestamp_ns;
  if (index < 0) return hal::Status::kSkipped;

  Mapping& m = maps_[static_cast<std::size_t>(index)];
  const auto* src = static_cast<const std::uint8_t*>(m.start);
  const int w = options_.width;
  const int h = options_.height;
  frame = hal::Frame{};
  frame.width = w;
  frame.height = h;
  frame.format = hal::PixelFormat::kGrey8;
  frame.capture_time_ns = timestamp_ns;
  frame.sequence = seq;

  if (fourcc_ == V4L2_PIX_FMT_GREY) {
    m.lent = true;
    frame.pixels = src;
    frame.stride = stride_;
    frame.buffer_index = index;
    ++stats_.delivered;
    return hal::Status::kOk;
  }

  const int slot = freePoolSlot();
  std::uint8_t* dst = pool_.data() + static_cast<std::size_t>(slot) * static_cast<std::size_t>(w) *
                                         static_cast<std::size_t>(h);
  bool good = true;
  if (fourcc_ == V4L2_PIX_FMT_YUYV) {
    const std::size_t needed = static_cast<std::size_t>(stride_) * static_cast<std::size_t>(h - 1) +
                               2u * static_cast<std::size_t>(w);
    good = bytesused >= needed && m.length >= needed;
    if (good) {
      // Y0 U Y1 V: luma is every other byte.
      for (int y = 0; y < h; ++y) {
        const std::uint8_t* row =
            src + static_cast<std::size_t>(y) * static_cast<std::size_t>(stride_);
        std::uint8_t* out = dst + static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
        for (int x = 0; x < w; ++x) out[x] = row[2 * x];
      }
    } else {
      setError("%s: short YUYV frame (%u bytes)", options_.device.c_str(), bytesused);
    }
  } else {
    auto* tj = static_cast<tjhandle>(jpeg_);
    int jw = 0;
    int jh = 0;
    int subsamp = 0;
    int colorspace = 0;
    const std::uint32_t size =
        std::min<std::uint32_t>(bytesused, static_cast<std::uint32_t>(m.length));
    good = size > 0 && tjDecompressHeader3(tj, src, size, &jw, &jh, &subsamp, &colorspace) == 0 &&
           jw == w && jh == h && tjDecompress2(tj, src, size, dst, w, w, h, TJPF_GRAY, 0) == 0;
    if (!good)
      setError("%s: frame %llu: MJPEG does not decode (%s)", options_.device.c_str(),
               static_cast<unsigned long long>(seq), tjGetErrorStr2(tj));
  }
  if (!requeue(index)) return loseDevice("VIDIOC_QBUF failed", errno);
  if (!good) {
    ++stats_.errors;
    return hal::Status::kSkipped;
  }
  pool_lent_[static_cast<std::size_t>(slot)] = true;
  frame.pixels = dst;
  frame.stride = w;
  frame.buffer_index = kPoolIndexBase + slot;
  ++stats_.delivered;
  return hal::Status::kOk;
}

void V4l2Camera::release(const hal::Frame& frame) {
  if (frame.buffer_index >= kPoolIndexBase) {
    const int slot = frame.buffer_index - kPoolIndexBase;
    if (slot < options_.pool_size) pool_lent_[static_cast<std::size_t>(slot)] = false;
    return;
  }
  for (Mapping& o : orphans_) {
    if (o.start != nullptr && o.start == frame.pixels) {
      io_.munmap(o.start, o.length);  // its device is gone
      o = Mapping{};
      return;
    }
  }
  const int i = frame.buffer_index;
  if (i < 0 || i >= buffer_count_) return;
  Mapping& m = maps_[static_cast<std::size_t>(i)];
  if (!m.lent || m.start != frame.pixels) return;
  m.lent = false;
  // A failing QBUF (device gone) is reported by the next acquire (see there).
  if (!requeue(i) && requeue_failed_errno_ == 0) requeue_failed_errno_ = errno != 0 ? errno : EIO;
}

}  // namespace tagtruth::platform
