#include "recording/avi_writer.hpp"

#include <fcntl.h>
#include <sys/uio.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstring>

#include "tagtruth/core/wire/little_endian.hpp"
#include "tagtruth/posix/write_all.hpp"

namespace tagtruth::firmware {
namespace {

// Header layout (bytes): RIFF(12) LIST hdrl(12) avih(8+56) LIST strl(12) strh(8+56)
// strf(8+40) LIST movi(12); frames follow.
constexpr std::uint32_t kHdrlSize = 4 + (8 + 56) + 12 + (8 + 56) + (8 + 40);
constexpr std::uint32_t kMoviListPos = 12 + 8 + kHdrlSize;  // 'LIST' of movi
constexpr std::uint32_t kMoviFourccPos = kMoviListPos + 8;
constexpr std::uint32_t kFirstFramePos = kMoviListPos + 12;
constexpr std::uint32_t kAvifHasIndex = 0x10;
constexpr std::uint32_t kAviifKeyframe = 0x10;

class Bytes {
 public:
  void fourcc(const char* c) { out_.insert(out_.end(), c, c + 4); }
  void u32(std::uint32_t v) { le(v); }
  void u16(std::uint16_t v) { le(v); }
  const std::vector<std::uint8_t>& data() const { return out_; }

 private:
  template <typename U>
  void le(U v) {
    std::uint8_t b[sizeof(U)];
    core::storeLe(b, v);
    out_.insert(out_.end(), b, b + sizeof(U));
  }

  std::vector<std::uint8_t> out_;
};

}  // namespace

void ignoreFileSizeSignal() {
  struct sigaction old {};
  if (sigaction(SIGXFSZ, nullptr, &old) == 0 && old.sa_handler == SIG_DFL)
    std::signal(SIGXFSZ, SIG_IGN);
}

AviWriter::~AviWriter() {
  close();
}

bool AviWriter::open(const std::string& path, int width, int height, double fps) {
  close();
  error_.clear();
  ignoreFileSizeSignal();
  path_ = path;
  width_ = width;
  height_ = height;
  fps_ = fps > 0 ? fps : 10.0;
  index_.clear();
  index_.reserve(1 << 14);
  max_frame_ = 0;
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    error_ = "cannot create " + path + ": " + std::strerror(errno);
    return false;
  }
  end_ = kFirstFramePos;
  if (!writeHeader()) {
    error_ = "cannot write " + path + ": " + std::strerror(errno);
    ::close(fd_);
    fd_ = -1;
    ::unlink(path.c_str());
    return false;
  }
  return true;
}

bool AviWriter::writeHeader() {
  const std::uint32_t frames = static_cast<std::uint32_t>(index_.size());
  const std::uint32_t movi_size = static_cast<std::uint32_t>(end_ - kMoviFourccPos);
  const std::uint32_t idx_bytes = 8 + 16 * frames;
  const std::uint32_t riff_size = static_cast<std::uint32_t>(end_ + idx_bytes - 8);
  // fps as a rational: rate / scale frames per second.
  const std::uint32_t scale = 1000;
  const std::uint32_t rate = static_cast<std::uint32_t>(std::lround(fps_ * scale));
  const std::uint32_t usec = static_cast<std::uint32_t>(std::lround(1e6 / fps_));
  const std::uint32_t suggested = max_frame_ + 8;
  const auto w = static_cast<std::uint32_t>(width_), h = static_cast<std::uint32_t>(height_);

  Bytes b;
  b.fourcc("RIFF");
  b.u32(riff_size);
  b.fourcc("AVI ");
  b.fourcc("LIST");
  b.u32(kHdrlSize);
  b.fourcc("hdrl");
  b.fourcc("avih");  // main header
  b.u32(56);
  b.u32(usec);
  b.u32(static_cast<std::uint32_t>(std::lround(suggested * fps_)));  // max bytes per second
  b.u32(0);                                                          // padding granularity
  b.u32(kAvifHasIndex);
  b.u32(frames);
  b.u32(0);  // initial frames
  b.u32(1);  // streams
  b.u32(suggested);
  b.u32(w);
  b.u32(h);
  for (int i = 0; i < 4; ++i) b.u32(0);
  b.fourcc("LIST");
  b.u32(4 + (8 + 56) + (8 + 40));
  b.fourcc("strl");
  b.fourcc("strh");  // stream header
  b.u32(56);
  b.fourcc("vids");
  b.fourcc("MJPG");
  b.u32(0);  // flags
  b.u16(0);  // priority
  b.u16(0);  // language
  b.u32(0);  // initial frames
  b.u32(scale);
  b.u32(rate);
  b.u32(0);  // start
  b.u32(frames);
  b.u32(suggested);
  b.u32(0xFFFFFFFFu);  // quality: default
  b.u32(0);            // sample size: varies
  b.u16(0);
  b.u16(0);
  b.u16(static_cast<std::uint16_t>(w));
  b.u16(static_cast<std::uint16_t>(h));
  b.fourcc("strf");  // BITMAPINFOHEADER
  b.u32(40);
  b.u32(40);
  b.u32(w);
  b.u32(h);
  b.u16(1);   // planes
  b.u16(24);  // bit count of the decoded image
  b.fourcc("MJPG");
  b.u32(w * h * 3);
  b.u32(0);
  b.u32(0);
  b.u32(0);
  b.u32(0);
  b.fourcc("LIST");
  b.u32(movi_size);
  b.fourcc("movi");
  return posix::pwriteAll(fd_, b.data().data(), b.data().size(), 0);
}

bool AviWriter::writeFrame(const std::uint8_t* jpeg, std::size_t size) {
  if (fd_ < 0) return false;
  const std::uint64_t chunk = 8 + size + (size & 1);
  if (end_ + chunk + 8 + 16 * (index_.size() + 1) > kMaxFileBytes) {
    error_ = path_ + ": reached the " + std::to_string(kMaxFileBytes >> 20) +
             " MiB limit of an AVI file; recording stopped";
    finalise();
    return false;
  }
  std::uint8_t head[8] = {'0', '0', 'd', 'c', 0, 0, 0, 0};
  for (int i = 0; i < 4; ++i) head[4 + i] = static_cast<std::uint8_t>(size >> (8 * i));
  const std::uint8_t pad = 0;
  bool ok = posix::pwriteAll(fd_, head, 8, end_) && posix::pwriteAll(fd_, jpeg, size, end_ + 8) &&
            ((size & 1) == 0 || posix::pwriteAll(fd_, &pad, 1, end_ + 8 + size));
  if (!ok) {
    error_ = path_ + ": write failed after " + std::to_string(index_.size()) +
             " frames: " + std::strerror(errno) + "; recording stopped, the file is kept";
    finalise();
    return false;
  }
  index_.push_back(
      {static_cast<std::uint32_t>(end_ - kMoviFourccPos), static_cast<std::uint32_t>(size)});
  if (size > max_frame_) max_frame_ = static_cast<std::uint32_t>(size);
  end_ += chunk;
  return true;
}

bool AviWriter::finalise() {
  // Cut away anything after the last complete frame (a half-written chunk), then append
  // the index. If even the index does not fit (disk full), drop frames from the end:
  // each frame dropped frees more bytes than its 16-byte index entry needs.
  for (;;) {
    if (::ftruncate(fd_, static_cast<off_t>(end_)) != 0) break;
    std::vector<std::uint8_t> idx;
    idx.reserve(8 + 16 * index_.size());
    Bytes b;
    b.fourcc("idx1");
    b.u32(static_cast<std::uint32_t>(16 * index_.size()));
    for (const IndexEntry& e : index_) {
      b.fourcc("00dc");
      b.u32(kAviifKeyframe);
      b.u32(e.offset);
      b.u32(e.size);
    }
    if (posix::pwriteAll(fd_, b.data().data(), b.data().size(), end_) && writeHeader()) {
      const bool synced = ::fsync(fd_) == 0 || errno == EINVAL;
      ::close(fd_);
      fd_ = -1;
      return synced;
    }
    if (index_.empty()) break;
    end_ = kMoviFourccPos + index_.back().offset;
    index_.pop_back();
  }
  const std::string why = std::strerror(errno);
  if (error_.empty()) error_ = path_ + ": cannot finalise: " + why;
  ::close(fd_);
  fd_ = -1;
  return false;
}

bool AviWriter::close() {
  if (fd_ < 0) return true;
  const bool ok = finalise();
  if (!ok && error_.empty()) error_ = path_ + ": cannot finalise";
  return ok;
}

}  // namespace tagtruth::firmware
