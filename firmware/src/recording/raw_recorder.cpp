#include "recording/raw_recorder.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "recording/avi_writer.hpp"
#include "tagtruth/posix/write_all.hpp"

namespace tagtruth::firmware {
namespace {

bool writeFile(const std::string& path, const std::string& text, std::string& error) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    error = "cannot create " + path + ": " + std::strerror(errno);
    return false;
  }
  const bool ok = posix::writeAll(fd, text.data(), text.size());
  const int saved = errno;
  if (::close(fd) != 0 || !ok) {
    error = "cannot write " + path + ": " + std::strerror(ok ? errno : saved);
    return false;
  }
  return true;
}

}  // namespace

RawRecorder::RawRecorder(int max_width, int max_height, int slots)
    : max_width_(max_width), max_height_(max_height), ring_(static_cast<std::size_t>(slots)) {
  for (Slot& s : ring_) s.pixels.resize(static_cast<std::size_t>(max_width) * max_height);
}

RawRecorder::~RawRecorder() {
  stop();
}

bool RawRecorder::start(const std::string& directory, const std::string& config_text,
                        std::string& error) {
  stop();
  ignoreFileSizeSignal();
  if (::mkdir(directory.c_str(), 0755) != 0 && errno != EEXIST) {
    error = "cannot create the recording folder " + directory + ": " + std::strerror(errno);
    return false;
  }
  const std::string listing = directory + "/timestamps.csv";
  if (::access(listing.c_str(), F_OK) == 0) {
    error = directory + " already holds a recording (timestamps.csv); choose another folder";
    return false;
  }
  if (!writeFile(directory + "/config.toml",
                 config_text.empty() ? std::string("# built-in defaults (no configuration file)\n")
                                     : config_text,
                 error))
    return false;
  timestamps_fd_ = ::open(listing.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  static const char kHeader[] = "frame,t_s,utc_s\n";
  if (timestamps_fd_ < 0 || !posix::writeAll(timestamps_fd_, kHeader, sizeof kHeader - 1)) {
    error = "cannot write " + listing + ": " + std::strerror(errno);
    if (timestamps_fd_ >= 0) ::close(timestamps_fd_);
    timestamps_fd_ = -1;
    return false;
  }
  timestamps_size_ = sizeof kHeader - 1;
  {
    std::lock_guard<std::mutex> lock(status_mutex_);
    directory_ = directory;
    error_.clear();
  }
  next_index_ = 0;
  written_ = 0;
  dropped_ = 0;
  // Frames a late offer() left from an earlier recording are skipped.
  tail_.store(head_.load(std::memory_order_acquire), std::memory_order_release);
  stopping_ = false;
  active_.store(true, std::memory_order_release);
  writer_ = std::thread([this] { writerLoop(); });
  return true;
}

std::uint64_t RawRecorder::stop() {
  if (!writer_.joinable()) return written_;
  stopping_ = true;  // the writer drains what is queued, then ends
  pending_.release();
  writer_.join();
  active_.store(false, std::memory_order_release);
  if (timestamps_fd_ >= 0) {
    ::fsync(timestamps_fd_);
    ::close(timestamps_fd_);
    timestamps_fd_ = -1;
  }
  return written_;
}

void RawRecorder::offer(const hal::Frame& frame, std::int64_t capture_utc_ns) {
  if (!active_.load(std::memory_order_acquire) || stopping_.load(std::memory_order_relaxed)) return;
  const std::uint64_t head = head_.load(std::memory_order_relaxed);
  if (head - tail_.load(std::memory_order_acquire) >= ring_.size() || frame.width > max_width_ ||
      frame.height > max_height_ || frame.pixels == nullptr) {
    dropped_.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  Slot& slot = ring_[head % ring_.size()];
  for (int y = 0; y < frame.height; ++y)
    std::memcpy(slot.pixels.data() + static_cast<long>(y) * frame.width,
                frame.pixels + static_cast<long>(y) * frame.stride,
                static_cast<std::size_t>(frame.width));
  slot.width = frame.width;
  slot.height = frame.height;
  slot.capture_time_ns = frame.capture_time_ns;
  slot.capture_utc_ns = capture_utc_ns;
  head_.store(head + 1, std::memory_order_release);
  pending_.release();
}

void RawRecorder::writerLoop() {
  for (;;) {
    pending_.acquire();
    const std::uint64_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) {
      if (stopping_) return;
      continue;
    }
    if (active_.load(std::memory_order_acquire)) {
      if (!writeOne(ring_[tail % ring_.size()])) active_.store(false, std::memory_order_release);
    }
    tail_.store(tail + 1, std::memory_order_release);
    if (stopping_) pending_.release();  // keep draining without waiting for offers
  }
}

bool RawRecorder::writeOne(const Slot& slot) {
  std::string directory;
  {
    std::lock_guard<std::mutex> lock(status_mutex_);
    directory = directory_;
  }
  char name[32];
  std::snprintf(name, sizeof name, "frame_%08llu.pgm",
                static_cast<unsigned long long>(next_index_));
  const std::string path = directory + "/" + name;
  const std::string part = path + ".part";
  const int fd = ::open(part.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    fail("cannot create " + part + ": " + std::strerror(errno));
    return false;
  }
  char header[32];
  const int header_len =
      std::snprintf(header, sizeof header, "P5\n%d %d\n255\n", slot.width, slot.height);
  bool ok =
      posix::writeAll(fd, header, static_cast<std::size_t>(header_len)) &&
      posix::writeAll(fd, slot.pixels.data(), static_cast<std::size_t>(slot.width) * slot.height);
  const int saved = errno;
  const bool closed = ::close(fd) == 0;
  if (!ok || !closed || ::rename(part.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(ok ? errno : saved);
    ::unlink(part.c_str());
    fail("writing " + path + " failed: " + why);
    return false;
  }
  char line[96];
  char utc[32] = "";
  if (slot.capture_utc_ns != 0)
    std::snprintf(utc, sizeof utc, "%.6f", static_cast<double>(slot.capture_utc_ns) * 1e-9);
  const int line_len = std::snprintf(line, sizeof line, "%s,%.9f,%s\n", name,
                                     static_cast<double>(slot.capture_time_ns) * 1e-9, utc);
  if (!posix::pwriteAll(timestamps_fd_, line, static_cast<std::size_t>(line_len),
                        timestamps_size_)) {
    const std::string why = std::strerror(errno);
    // Nothing half-listed: cut the listing back and remove the image it would name.
    if (::ftruncate(timestamps_fd_, static_cast<off_t>(timestamps_size_)) != 0) {
      // The listing could not be repaired; the image stays so the listed line is true.
      fail("timestamps.csv in " + directory + " could not be written or repaired: " + why);
      return false;
    }
    ::unlink(path.c_str());
    fail("writing timestamps.csv in " + directory + " failed: " + why);
    return false;
  }
  timestamps_size_ += static_cast<std::uint64_t>(line_len);
  ++next_index_;
  written_.fetch_add(1, std::memory_order_relaxed);
  return true;
}

void RawRecorder::fail(const std::string& message) {
  std::fprintf(stderr, "tagtruth: raw recording stopped after %llu frames: %s\n",
               static_cast<unsigned long long>(written_.load()), message.c_str());
  std::lock_guard<std::mutex> lock(status_mutex_);
  error_ = message;
}

RawRecorderStatus RawRecorder::status() const {
  RawRecorderStatus s;
  s.active = active();
  s.written = written_.load(std::memory_order_relaxed);
  s.dropped = dropped_.load(std::memory_order_relaxed);
  std::lock_guard<std::mutex> lock(status_mutex_);
  s.directory = directory_;
  s.error = error_;
  return s;
}

}  // namespace tagtruth::firmware
