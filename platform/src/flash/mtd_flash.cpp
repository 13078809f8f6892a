#include "tagtruth/platform/flash/mtd_flash.hpp"

#include <fcntl.h>
#include <mtd/mtd-user.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "tagtruth/posix/write_all.hpp"

namespace tagtruth::platform::flash {

namespace {
// NOR MTD devices report writesize 1; the store still wants a page to bound programs.
constexpr std::uint32_t kNorPageSize = 256;
}  // namespace

MtdFlash::MtdFlash(int fd, std::string device, hal::FlashGeometry geometry)
    : fd_(fd), device_(std::move(device)), geometry_(geometry) {}

MtdFlash::~MtdFlash() {
  if (fd_ >= 0) ::close(fd_);
}

std::unique_ptr<MtdFlash> MtdFlash::open(const std::string& device, std::string& message) {
  const int fd = ::open(device.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    message = "cannot open MTD device '" + device + "': " + std::strerror(errno);
    return nullptr;
  }
  mtd_info_user info{};
  if (::ioctl(fd, MEMGETINFO, &info) != 0) {
    message = "'" + device + "' is not an MTD device (MEMGETINFO: " + std::strerror(errno) + ")";
    ::close(fd);
    return nullptr;
  }
  if (info.erasesize == 0 || info.size % info.erasesize != 0) {
    message = "MTD device '" + device + "' reports an unusable geometry";
    ::close(fd);
    return nullptr;
  }
  hal::FlashGeometry g;
  g.sector_size = info.erasesize;
  g.page_size = info.writesize > 1 ? info.writesize : kNorPageSize;
  if (g.page_size > g.sector_size) g.page_size = g.sector_size;
  g.sector_count = info.size / info.erasesize;
  return std::unique_ptr<MtdFlash>(new MtdFlash(fd, device, g));
}

hal::Status MtdFlash::ioFail(const char* what) {
  error_ = std::string(what) + " MTD device '" + device_ + "': " + std::strerror(errno);
  return hal::Status::kIoError;
}

hal::Status MtdFlash::read(std::uint32_t addr, std::span<std::uint8_t> out) {
  if (static_cast<std::uint64_t>(addr) + out.size() > geometry_.totalBytes()) {
    error_ = "read beyond the end of MTD device '" + device_ + "'";
    return hal::Status::kInvalidArgument;
  }
  std::size_t done = 0;
  while (done < out.size()) {
    const ssize_t r =
        ::pread(fd_, out.data() + done, out.size() - done, static_cast<off_t>(addr + done));
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) return ioFail("cannot read");
    if (r == 0) {
      errno = EIO;
      return ioFail("short read from");
    }
    done += static_cast<std::size_t>(r);
  }
  return hal::Status::kOk;
}

hal::Status MtdFlash::program(std::uint32_t addr, std::span<const std::uint8_t> data) {
  const std::uint64_t end = static_cast<std::uint64_t>(addr) + data.size();
  if (data.empty() || end > geometry_.totalBytes() ||
      addr / geometry_.page_size != (end - 1) / geometry_.page_size) {
    error_ = "program range empty, beyond the device or across a page boundary";
    return hal::Status::kInvalidArgument;
  }
  if (!posix::pwriteAll(fd_, data.data(), data.size(), addr)) return ioFail("cannot program");
  return hal::Status::kOk;
}

hal::Status MtdFlash::erase(std::uint32_t sector) {
  if (sector >= geometry_.sector_count) {
    error_ = "erase beyond the last sector of MTD device '" + device_ + "'";
    return hal::Status::kInvalidArgument;
  }
  erase_info_user e{};
  e.start = sector * geometry_.sector_size;
  e.length = geometry_.sector_size;
  if (::ioctl(fd_, MEMERASE, &e) != 0) return ioFail("MEMERASE failed on");
  return hal::Status::kOk;
}

}  // namespace tagtruth::platform::flash
