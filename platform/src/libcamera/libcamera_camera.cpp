#include "tagtruth/platform/libcamera/libcamera_camera.hpp"

#include <libcamera/libcamera.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>

#include "tagtruth/core/realtime/spsc_queue.hpp"
#include "tagtruth/platform/frame_time.hpp"
#include "tagtruth/posix/monotonic_ns.hpp"

namespace tagtruth::platform {

namespace lc = libcamera;

namespace {
constexpr int kMaxBuffers = 16;
}  // namespace

struct LibcameraCamera::Impl {
  explicit Impl(LibcameraCameraOptions o) : options(o) {}

  void setError(const char* text) { std::snprintf(error.data(), error.size(), "%s", text); }
  template <typename... Args>
  void setErrorf(const char* fmt, Args... args) {
    std::snprintf(error.data(), error.size(), fmt, args...);
  }

  // libcamera's thread: the single producer of `completed`.
  void onRequestCompleted(lc::Request* request) {
    if (request->status() == lc::Request::RequestCancelled) return;
    if (completed.push(request)) {
      const std::uint64_t one = 1;
      [[maybe_unused]] const ssize_t n = ::write(event_fd, &one, sizeof(one));
    }
  }

  LibcameraCameraOptions options;
  std::unique_ptr<lc::CameraManager> manager;
  std::shared_ptr<lc::Camera> camera;
  std::unique_ptr<lc::CameraConfiguration> config;
  lc::Stream* stream = nullptr;
  std::unique_ptr<lc::FrameBufferAllocator> allocator;
  std::vector<std::unique_ptr<lc::Request>> requests;  // index = buffer cookie
  struct Mapping {
    void* base = nullptr;
    std::size_t length = 0;
    std::size_t luma_offset = 0;
  };
  std::array<Mapping, kMaxBuffers> maps{};
  core::SpscQueue<lc::Request*, kMaxBuffers> completed;
  int event_fd = -1;
  int stride = 0;
  bool started = false;
  bool acquired = false;
  bool have_last = false;
  unsigned int last_sequence = 0;
  hal::CameraStats stats{};
  std::array<char, 256> error{};
};

LibcameraCamera::LibcameraCamera(LibcameraCameraOptions options)
    : impl_(std::make_unique<Impl>(options)) {}

LibcameraCamera::~LibcameraCamera() {
  stop();
}

hal::Status LibcameraCamera::start() {
  Impl& m = *impl_;
  if (m.started) return hal::Status::kOk;
  const LibcameraCameraOptions& o = m.options;
  if (o.buffer_count < 2 || o.buffer_count > kMaxBuffers) {
    m.setErrorf("libcamera: buffer_count %d is outside 2..%d", o.buffer_count, kMaxBuffers);
    return hal::Status::kInvalidArgument;
  }
  m.manager = std::make_unique<lc::CameraManager>();
  if (const int rc = m.manager->start(); rc != 0) {
    m.setErrorf("libcamera: the camera manager does not start: %s", std::strerror(-rc));
    m.manager.reset();
    return hal::Status::kIoError;
  }
  const auto cameras = m.manager->cameras();
  if (o.index < 0 || static_cast<std::size_t>(o.index) >= cameras.size()) {
    m.setErrorf("libcamera: no camera %d (libcamera found %zu camera%s; see `tagtruth cameras`)",
                o.index, cameras.size(), cameras.size() == 1 ? "" : "s");
    stop();
    return hal::Status::kIoError;
  }
  m.camera = cameras[static_cast<std::size_t>(o.index)];
  if (m.camera->acquire() != 0) {
    m.setErrorf("libcamera: camera %s is in use by another process", m.camera->id().c_str());
    stop();
    return hal::Status::kIoError;
  }
  m.acquired = true;
  m.config = m.camera->generateConfiguration({lc::StreamRole::Viewfinder});
  if (!m.config || m.config->empty()) {
    m.setError("libcamera: the camera offers no viewfinder stream");
    stop();
    return hal::Status::kNotSupported;
  }
  lc::StreamConfiguration& sc = m.config->at(0);
  sc.pixelFormat = lc::formats::YUV420;
  sc.size = lc::Size(static_cast<unsigned>(o.width), static_cast<unsigned>(o.height));
  sc.bufferCount = static_cast<unsigned>(o.buffer_count);
  const lc::CameraConfiguration::Status vs = m.config->validate();
  if (vs == lc::CameraConfiguration::Invalid || sc.pixelFormat != lc::formats::YUV420 ||
      sc.size.width != static_cast<unsigned>(o.width) ||
      sc.size.height != static_cast<unsigned>(o.height)) {
    m.setErrorf(
        "libcamera: asked for YUV420 %dx%d, the camera offers %s (configure a size it "
        "supports: the intrinsics belong to one size)",
        o.width, o.height, sc.toString().c_str());
    stop();
    return hal::Status::kInvalidArgument;
  }
  if (m.camera->configure(m.config.get()) != 0) {
    m.setError("libcamera: configure() failed");
    stop();
    return hal::Status::kIoError;
  }
  m.stream = sc.stream();
  m.stride = static_cast<int>(sc.stride);
  m.allocator = std::make_unique<lc::FrameBufferAllocator>(m.camera);
  if (m.allocator->allocate(m.stream) < 0) {
    m.setError("libcamera: buffer allocation failed");
    stop();
    return hal::Status::kIoError;
  }
  const auto& buffers = m.allocator->buffers(m.stream);
  for (std::size_t i = 0; i < buffers.size() && i < kMaxBuffers; ++i) {
    const lc::FrameBuffer::Plane& luma = buffers[i]->planes()[0];
    // Map the dmabuf once from 0 to the end of the luma plane.
    const std::size_t length = luma.offset + luma.length;
    void* base = mmap(nullptr, length, PROT_READ, MAP_SHARED, luma.fd.get(), 0);
    if (base == MAP_FAILED) {
      m.setErrorf("libcamera: mmap of buffer %zu failed: %s", i, std::strerror(errno));
      stop();
      return hal::Status::kIoError;
    }
    m.maps[i] = Impl::Mapping{base, length, luma.offset};
    std::unique_ptr<lc::Request> request = m.camera->createRequest(i);
    if (!request || request->addBuffer(m.stream, buffers[i].get()) != 0) {
      m.setError("libcamera: cannot create a request");
      stop();
      return hal::Status::kIoError;
    }
    m.requests.push_back(std::move(request));
  }
  m.event_fd = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  m.camera->requestCompleted.connect(&m, &Impl::onRequestCompleted);
  lc::ControlList controls(lc::controls::controls);
  const auto frame_us = static_cast<std::int64_t>(1e6 / o.fps);
  controls.set(lc::controls::FrameDurationLimits,
               lc::Span<const std::int64_t, 2>({frame_us, frame_us}));
  if (m.camera->start(&controls) != 0) {
    m.setError("libcamera: start() failed");
    stop();
    return hal::Status::kIoError;
  }
  m.started = true;
  for (auto& r : m.requests) (void)m.camera->queueRequest(r.get());
  return hal::Status::kOk;
}

void LibcameraCamera::stop() {
  Impl& m = *impl_;
  if (m.camera) {
    if (m.started) m.camera->stop();
    m.camera->requestCompleted.disconnect(&m);
  }
  m.started = false;
  lc::Request* r = nullptr;
  while (m.completed.pop(r)) {
  }
  for (auto& map : m.maps) {
    if (map.base != nullptr) munmap(map.base, map.length);
    map = Impl::Mapping{};
  }
  m.requests.clear();
  if (m.allocator && m.stream) m.allocator->free(m.stream);
  m.allocator.reset();
  m.config.reset();
  if (m.camera && m.acquired) m.camera->release();
  m.acquired = false;
  m.camera.reset();
  if (m.manager) m.manager->stop();
  m.manager.reset();
  if (m.event_fd >= 0) ::close(m.event_fd);
  m.event_fd = -1;
}

hal::Status LibcameraCamera::acquire(hal::Frame& frame, int timeout_ms) {
  Impl& m = *impl_;
  if (!m.started) {
    m.setError("libcamera: acquire() before start()");
    return hal::Status::kInvalidArgument;
  }
  const std::int64_t deadline =
      posix::monotonicNs() + static_cast<std::int64_t>(timeout_ms) * 1000000LL;
  lc::Request* request = nullptr;
  while (!m.completed.pop(request)) {
    const std::int64_t left = deadline - posix::monotonicNs();
    if (left <= 0) {
      m.setErrorf("libcamera: no frame within %d ms", timeout_ms);
      return hal::Status::kTimeout;
    }
    pollfd p{m.event_fd, POLLIN, 0};
    if (poll(&p, 1, static_cast<int>((left + 999999) / 1000000)) > 0) {
      std::uint64_t v = 0;
      [[maybe_unused]] const ssize_t n = ::read(m.event_fd, &v, sizeof(v));
    }
  }
  const auto index = static_cast<std::size_t>(request->cookie());
  lc::FrameBuffer* buffer = request->buffers().begin()->second;
  const lc::FrameMetadata& md = buffer->metadata();
  if (m.have_last && md.sequence > m.last_sequence + 1)
    m.stats.dropped += md.sequence - m.last_sequence - 1;
  m.have_last = true;
  m.last_sequence = md.sequence;
  if (md.status != lc::FrameMetadata::FrameSuccess ||
      request->status() != lc::Request::RequestComplete) {
    ++m.stats.errors;
    m.setErrorf("libcamera: frame %u did not complete", md.sequence);
    request->reuse(lc::Request::ReuseBuffers);
    (void)m.camera->queueRequest(request);
    return hal::Status::kSkipped;
  }
  const std::optional<std::int64_t> sensor_ts =
      request->metadata().get(lc::controls::SensorTimestamp);
  frame = hal::Frame{};
  frame.pixels = static_cast<const std::uint8_t*>(m.maps[index].base) + m.maps[index].luma_offset;
  frame.width = m.options.width;
  frame.height = m.options.height;
  frame.stride = m.stride;
  // SensorTimestamp: "the time when the first row of the image sensor active array is
  // exposed"; ExposureTime in microseconds (libcamera control_ids.yaml). The frame's time
  // is the middle row's mid-exposure (platform/frame_time.hpp). Without SensorTimestamp,
  // the buffer's timestamp (the V4L2 stamp of the pipeline's capture node, end of frame).
  const std::optional<std::int32_t> exposure_us =
      request->metadata().get(lc::controls::ExposureTime);
  const std::int64_t exposure_ns = exposure_us && *exposure_us > 0 ? *exposure_us * 1000LL : 0;
  const std::int64_t readout_ns = std::llround(std::max(0.0, m.options.readout_s) * 1e9);
  frame.capture_time_ns =
      sensor_ts
          ? midExposureNs(*sensor_ts, TimestampSource::kStartOfExposure, exposure_ns, readout_ns)
          : midExposureNs(static_cast<std::int64_t>(md.timestamp), TimestampSource::kEndOfFrame,
                          exposure_ns, readout_ns);
  frame.sequence = md.sequence;
  frame.buffer_index = static_cast<int>(index);
  ++m.stats.delivered;
  return hal::Status::kOk;
}

void LibcameraCamera::release(const hal::Frame& frame) {
  Impl& m = *impl_;
  if (!m.started || frame.buffer_index < 0 ||
      static_cast<std::size_t>(frame.buffer_index) >= m.requests.size())
    return;
  lc::Request* request = m.requests[static_cast<std::size_t>(frame.buffer_index)].get();
  request->reuse(lc::Request::ReuseBuffers);
  (void)m.camera->queueRequest(request);
}

hal::CameraStats LibcameraCamera::stats() const {
  return impl_->stats;
}
const char* LibcameraCamera::lastError() const {
  return impl_->error.data();
}

bool listLibcameraCameras(std::vector<std::string>& ids, std::string& error) {
  ids.clear();
  lc::CameraManager manager;
  if (const int rc = manager.start(); rc != 0) {
    error = std::string("libcamera: the camera manager does not start: ") + std::strerror(-rc);
    return false;
  }
  for (const auto& c : manager.cameras()) ids.push_back(c->id());
  manager.stop();
  return true;
}

}  // namespace tagtruth::platform
