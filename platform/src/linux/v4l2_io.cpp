#include "tagtruth/platform/linux/v4l2_io.hpp"

#include <fcntl.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>

namespace tagtruth::platform {

namespace {
class SystemV4l2Io final : public V4l2Io {
 public:
  int open(const char* path, int flags) override { return ::open(path, flags); }
  int close(int fd) override { return ::close(fd); }
  int ioctl(int fd, unsigned long request, void* arg) override { return ::ioctl(fd, request, arg); }
  void* mmap(std::size_t length, int prot, int flags, int fd, off_t offset) override {
    return ::mmap(nullptr, length, prot, flags, fd, offset);
  }
  int munmap(void* addr, std::size_t length) override { return ::munmap(addr, length); }
  int poll(pollfd* fds, nfds_t count, int timeout_ms) override {
    return ::poll(fds, count, timeout_ms);
  }
};
}  // namespace

V4l2Io& systemV4l2Io() {
  static SystemV4l2Io io;
  return io;
}

int v4l2Ioctl(V4l2Io& io, int fd, unsigned long request, void* arg) {
  int r = 0;
  do {
    r = io.ioctl(fd, request, arg);
  } while (r == -1 && errno == EINTR);
  return r;
}

void fourccToString(std::uint32_t fourcc, char (&out)[5]) {
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((fourcc >> (8 * i)) & 0xFFu);
    out[i] = (c >= 0x20 && c < 0x7F) ? c : '?';
  }
  out[4] = '\0';
}

}  // namespace tagtruth::platform
