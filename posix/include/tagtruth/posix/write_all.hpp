// write(2) and pwrite(2) until every byte is written: a short write is retried (a disk
// nearly full, a signal), EINTR is retried, and a real failure returns false with errno
// set so the caller's message can name it. A write that makes no progress is ENOSPC.
#pragma once

#include <sys/types.h>
#include <unistd.h>

#include <cerrno>
#include <cstddef>
#include <cstdint>

namespace tagtruth::posix {

namespace detail {
// One step's outcome: bytes written (> 0), or false with errno set; EINTR is retried.
template <typename WriteOnce>
[[nodiscard]] bool writeLoop(const void* data, std::size_t size, WriteOnce once) noexcept {
  const auto* p = static_cast<const std::uint8_t*>(data);
  std::size_t done = 0;
  while (done < size) {
    const ssize_t n = once(p + done, size - done, done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      if (n == 0) errno = ENOSPC;
      return false;
    }
    done += static_cast<std::size_t>(n);
  }
  return true;
}
}  // namespace detail

// All size bytes at the file's current offset.
[[nodiscard]] inline bool writeAll(int fd, const void* data, std::size_t size) noexcept {
  return detail::writeLoop(data, size, [fd](const std::uint8_t* p, std::size_t n, std::size_t) {
    return ::write(fd, p, n);
  });
}

// All size bytes at file offset pos; the file's offset is left alone.
[[nodiscard]] inline bool pwriteAll(int fd, const void* data, std::size_t size,
                                    std::uint64_t pos) noexcept {
  return detail::writeLoop(data, size,
                           [fd, pos](const std::uint8_t* p, std::size_t n, std::size_t done) {
                             return ::pwrite(fd, p, n, static_cast<off_t>(pos + done));
                           });
}

}  // namespace tagtruth::posix
