#include "config/bounded_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace tagtruth::firmware {

bool readTextFile(const std::string& path, const char* what, std::size_t max_bytes,
                  std::string& text, std::string& error) {
  text.clear();
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    error = path + ": cannot read " + what + ": " + std::strerror(errno);
    return false;
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0 || S_ISDIR(st.st_mode)) {
    error = path + ": " + what + " is a directory, not a file";
    ::close(fd);
    return false;
  }
  // Read one byte past the cap: devices and pipes have no size to check beforehand.
  char chunk[16384];
  for (;;) {
    const ssize_t n = ::read(fd, chunk, sizeof(chunk));
    if (n < 0) {
      if (errno == EINTR) continue;
      error = path + ": cannot read " + what + ": " + std::strerror(errno);
      ::close(fd);
      return false;
    }
    if (n == 0) break;
    text.append(chunk, static_cast<std::size_t>(n));
    if (text.size() > max_bytes) {
      error = path + ": " + what + " is larger than " + std::to_string(max_bytes) +
              " bytes (is this the right file?)";
      ::close(fd);
      text.clear();
      return false;
    }
  }
  ::close(fd);
  return true;
}

}  // namespace tagtruth::firmware
