#include "tagtruth/platform/flash/file_flash.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <vector>

#include "tagtruth/posix/write_all.hpp"

namespace tagtruth::platform::flash {

namespace {

bool readAll(int fd, std::uint8_t* p, std::size_t n, off_t offset) {
  while (n > 0) {
    const ssize_t r = ::pread(fd, p, n, offset);
    if (r < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    if (r == 0) {
      errno = EIO;  // the file shrank under us
      return false;
    }
    p += r;
    n -= static_cast<std::size_t>(r);
    offset += r;
  }
  return true;
}

}  // namespace

FileFlash::FileFlash(int fd, std::string path, hal::FlashGeometry geometry)
    : fd_(fd), path_(std::move(path)), geometry_(geometry), page_buffer_(geometry.page_size) {}

FileFlash::~FileFlash() {
  if (fd_ >= 0) ::close(fd_);
}

std::unique_ptr<FileFlash> FileFlash::open(const std::string& path, hal::FlashGeometry geometry,
                                           bool create, std::string& message) {
  if (!geometry.valid()) {
    message = "flash image '" + path + "': invalid geometry";
    return nullptr;
  }
  const auto total = static_cast<off_t>(geometry.totalBytes());
  int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0 && errno == ENOENT && create) {
    // Create under a temporary name and rename, so a crash never leaves a short image
    // that later reads as "wrong size".
    const std::string tmp = path + ".tmp";
    fd = ::open(tmp.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) {
      message = "cannot create flash image '" + path + "': " + std::strerror(errno);
      return nullptr;
    }
    const std::vector<std::uint8_t> blank(static_cast<std::size_t>(total), 0xFF);
    if (!posix::pwriteAll(fd, blank.data(), blank.size(), 0) || ::fsync(fd) != 0 ||
        ::rename(tmp.c_str(), path.c_str()) != 0) {
      message = "cannot create flash image '" + path + "': " + std::strerror(errno);
      ::close(fd);
      ::unlink(tmp.c_str());
      return nullptr;
    }
    return std::unique_ptr<FileFlash>(new FileFlash(fd, path, geometry));
  }
  if (fd < 0) {
    message = errno == ENOENT ? "flash image '" + path + "' does not exist"
                              : "cannot open flash image '" + path + "': " + std::strerror(errno);
    return nullptr;
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    message = "cannot stat flash image '" + path + "': " + std::strerror(errno);
    ::close(fd);
    return nullptr;
  }
  if (!S_ISREG(st.st_mode)) {
    message = "flash image '" + path + "' is not a regular file (use mtd:/dev/mtdN for MTD)";
    ::close(fd);
    return nullptr;
  }
  if (st.st_size != total) {
    message = "flash image '" + path + "' has " + std::to_string(st.st_size) + " bytes, expected " +
              std::to_string(total) +
              ": not a tagtruth calibration store (or made with another geometry)";
    ::close(fd);
    return nullptr;
  }
  // Probe one read so an unreadable file is reported here, by name.
  std::uint8_t probe = 0;
  if (!readAll(fd, &probe, 1, 0)) {
    message = "cannot read flash image '" + path + "': " + std::strerror(errno);
    ::close(fd);
    return nullptr;
  }
  return std::unique_ptr<FileFlash>(new FileFlash(fd, path, geometry));
}

hal::Status FileFlash::ioFail(const char* what) {
  error_ = std::string(what) + " '" + path_ + "': " + std::strerror(errno);
  return hal::Status::kIoError;
}

hal::Status FileFlash::read(std::uint32_t addr, std::span<std::uint8_t> out) {
  if (static_cast<std::uint64_t>(addr) + out.size() > geometry_.totalBytes()) {
    error_ = "read beyond the end of flash image '" + path_ + "'";
    return hal::Status::kInvalidArgument;
  }
  if (!readAll(fd_, out.data(), out.size(), static_cast<off_t>(addr)))
    return ioFail("cannot read flash image");
  return hal::Status::kOk;
}

hal::Status FileFlash::program(std::uint32_t addr, std::span<const std::uint8_t> data) {
  const std::uint64_t end = static_cast<std::uint64_t>(addr) + data.size();
  if (data.empty() || end > geometry_.totalBytes() ||
      addr / geometry_.page_size != (end - 1) / geometry_.page_size) {
    error_ = "program range empty, beyond the image or across a page boundary";
    return hal::Status::kInvalidArgument;
  }
  // At most one page: NOR semantics, the cells become old & new.
  std::uint8_t* buf = page_buffer_.data();
  if (!readAll(fd_, buf, data.size(), static_cast<off_t>(addr)))
    return ioFail("cannot read flash image");
  for (std::size_t i = 0; i < data.size(); ++i) buf[i] &= data[i];
  if (!posix::pwriteAll(fd_, buf, data.size(), addr) || ::fdatasync(fd_) != 0)
    return ioFail("cannot write flash image");
  return hal::Status::kOk;
}

hal::Status FileFlash::erase(std::uint32_t sector) {
  if (sector >= geometry_.sector_count) {
    error_ = "erase beyond the last sector of flash image '" + path_ + "'";
    return hal::Status::kInvalidArgument;
  }
  const std::vector<std::uint8_t> blank(geometry_.sector_size, 0xFF);
  const std::uint64_t offset = static_cast<std::uint64_t>(sector) * geometry_.sector_size;
  if (!posix::pwriteAll(fd_, blank.data(), blank.size(), offset) || ::fdatasync(fd_) != 0)
    return ioFail("cannot erase in flash image");
  return hal::Status::kOk;
}

}  // namespace tagtruth::platform::flash
