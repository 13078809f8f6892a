// A simulated V4L2 driver behind the V4l2Io seam: enough of the kernel's V4L2 API (as a
// UVC webcam such as the C920 presents it) for V4l2Camera and `tagtruth cameras` to run
// every path without hardware, plus fault injection.
//
// Answers QUERYCAP, ENUM_FMT, ENUM_FRAMESIZES, ENUM_FRAMEINTERVALS, G_FMT/S_FMT,
// G_PARM/S_PARM, QUERYCTRL (also with V4L2_CTRL_FLAG_NEXT_CTRL), QUERYMENU,
// G_CTRL/S_CTRL, REQBUFS, QUERYBUF, QBUF, DQBUF, STREAMON, STREAMOFF; mmap/munmap of the
// buffers; poll. Behaviour copied from real drivers where the capture code depends on it:
// S_FMT picks the nearest offered size, S_PARM the nearest offered rate, integer controls
// are clamped to their range and step, a manual value is refused with EACCES while its
// auto mode is on (uvcvideo), DQBUF on a non-blocking fd with nothing ready gives EAGAIN,
// poll with no queued buffer reports POLLERR (videobuf2), and after an unplug every call on
// the old fd fails with ENODEV while existing mappings stay readable until munmap.
//
// Frames are produced on demand (a queued buffer is always ready: tests run as fast as
// the code under test; or paced by the clock, see SimV4l2DeviceConfig::paced), rendered by the
// configured renderer or the default moving pattern simPatternValue(), with sequence numbers from 0
// and CLOCK_MONOTONIC timestamps spaced by the frame period (an unplug adds the real time it
// lasted). The device's clock is the middle of each frame's exposure (of its middle row); the
// buffer is stamped, as a real driver does, at the start of exposure (V4L2_BUF_FLAG_TSTAMP_SRC_SOE,
// uvcvideo) or at the end of the frame (V4L2_BUF_FLAG_TSTAMP_SRC_EOF), half the exposure time
// (exposure_time_absolute) and half the readout away from it.
//
// Thread-safe (one mutex): a capture thread may stream while a test thread injects faults.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "tagtruth/platform/linux/v4l2_io.hpp"

namespace tagtruth::platform::mock {

struct SimV4l2Size {
  int width = 0;
  int height = 0;
};

struct SimV4l2Format {
  std::uint32_t fourcc = 0;  // V4L2_PIX_FMT_GREY, _YUYV, _MJPEG
  std::vector<SimV4l2Size> sizes;
  std::vector<int> fps;  // discrete frame intervals 1/fps, for every size
};

struct SimV4l2Control {
  std::uint32_t id = 0;
  std::string name;
  std::uint32_t type = 1;  // V4L2_CTRL_TYPE_INTEGER (1), _BOOLEAN (2), _MENU (3)
  int minimum = 0;
  int maximum = 0;
  int step = 1;
  int default_value = 0;
  std::vector<std::string> menu;  // item names for menus (index minimum..maximum)
  int stuck_value = -1;           // >= 0: the device accepts writes but keeps this value
};

struct SimV4l2DeviceConfig {
  std::string path = "/dev/video0";
  std::string card = "Simulated UVC Camera";
  bool capture_node = true;  // false: a UVC metadata node (V4L2_CAP_META_CAPTURE only)
  std::vector<SimV4l2Format> formats = defaultFormats();
  std::vector<SimV4l2Control> controls = defaultControls();
  bool monotonic_timestamps = true;      // V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, else _UNKNOWN
  bool start_of_exposure_stamps = true;  // V4L2_BUF_FLAG_TSTAMP_SRC_SOE, else _EOF
  std::int64_t readout_ns = 0;           // rolling shutter: first to last row
  int grey_padding = 0;                  // extra bytes per GREY row (bytesperline > width)
  int max_buffers = 8;
  int jpeg_quality = 95;
  // false: a queued buffer is always ready (tests run as fast as the code under test).
  // true: a frame is ready only once the monotonic clock reaches its timestamp, like a
  // real camera; poll() sleeps for it (up to its timeout).
  bool paced = false;
  // Renders 8-bit luma for frame `sequence`; empty: the default pattern.
  std::function<void(std::uint8_t* luma, int width, int height, int stride, std::uint64_t sequence)>
      renderer;

  // A C920-like offer: GREY (for tests), YUYV and MJPEG at 640x480 and 1280x720.
  static std::vector<SimV4l2Format> defaultFormats();
  // focus_automatic_continuous, focus_absolute, auto_exposure, exposure_time_absolute,
  // gain, brightness with the C920's ranges.
  static std::vector<SimV4l2Control> defaultControls();
};

// The default pattern's luma at (x, y) in frame `sequence`: a diagonal ramp moving by
// 3 grey levels per frame. Tests compare delivered pixels with it.
[[nodiscard]] constexpr std::uint8_t simPatternValue(int x, int y, std::uint64_t sequence) {
  return static_cast<std::uint8_t>((static_cast<std::uint64_t>(x / 4 + y / 4) + 3u * sequence) &
                                   0xFFu);
}

class SimV4l2Driver final : public V4l2Io {
 public:
  explicit SimV4l2Driver(std::vector<SimV4l2DeviceConfig> devices = {SimV4l2DeviceConfig{}});
  ~SimV4l2Driver() override;
  SimV4l2Driver(const SimV4l2Driver&) = delete;
  SimV4l2Driver& operator=(const SimV4l2Driver&) = delete;

  int open(const char* path, int flags) override;
  int close(int fd) override;
  int ioctl(int fd, unsigned long request, void* arg) override;
  void* mmap(std::size_t length, int prot, int flags, int fd, off_t offset) override;
  int munmap(void* addr, std::size_t length) override;
  int poll(pollfd* fds, nfds_t count, int timeout_ms) override;

  // Faults, applied to the next streaming calls on any device.
  void injectEagain(int count);          // DQBUF fails with EAGAIN although poll said ready
  void injectPollTimeouts(int count);    // poll returns 0 (the caller's timeout expired)
  void injectSequenceGap(int frames);    // the next frame's sequence skips `frames` numbers
  void injectCorruptJpeg(int count);     // the next MJPEG frames are garbage after SOI
  void injectBufferErrors(int count);    // the next frames carry V4L2_BUF_FLAG_ERROR
  void unplug(const std::string& path);  // old fds fail ENODEV, open fails ENOENT
  void replug(const std::string& path);

  // Observations for tests.
  [[nodiscard]] std::vector<std::string> devicePaths() const;
  [[nodiscard]] int openCalls() const;
  [[nodiscard]] int openFiles() const;
  [[nodiscard]] int liveMappings() const;
  [[nodiscard]] int badMunmaps() const;
  [[nodiscard]] int streamOnCalls() const;
  [[nodiscard]] int controlValue(const std::string& path, std::uint32_t id) const;
  [[nodiscard]] std::uint64_t framesProduced() const;
  // The true mid-exposure time (middle row, CLOCK_MONOTONIC) of the last frame dequeued.
  [[nodiscard]] std::int64_t lastMidExposureNs() const;
  // The device changes one of its own controls (auto exposure moving the exposure time).
  void setControlValue(const std::string& path, std::uint32_t id, int value);

 private:
  struct BufferSet;
  struct Device;
  struct File;
  struct MappingEntry;

  Device* deviceOf(const std::string& path);
  File* fileOf(int fd);
  int deviceIoctl(File& file, Device& dev, unsigned long request, void* arg);
  void produce(Device& dev, File& file, int index);

  mutable std::mutex mutex_;
  std::vector<std::unique_ptr<Device>> devices_;
  std::map<int, std::unique_ptr<File>> files_;
  std::map<void*, std::unique_ptr<MappingEntry>> mappings_;
  int next_fd_ = 1000;
  int eagain_ = 0;
  int poll_timeouts_ = 0;
  int sequence_gap_ = 0;
  int corrupt_jpeg_ = 0;
  int buffer_errors_ = 0;
  int open_calls_ = 0;
  int bad_munmaps_ = 0;
  int stream_on_calls_ = 0;
  std::uint64_t frames_produced_ = 0;
  std::int64_t last_mid_exposure_ns_ = 0;
  void* jpeg_ = nullptr;  // tjhandle for the MJPEG encoder
};

}  // namespace tagtruth::platform::mock
