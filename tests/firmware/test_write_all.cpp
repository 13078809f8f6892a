// posix::writeAll / pwriteAll (tagtruth/posix/write_all.hpp): every byte lands where it
// should, and a failure comes back with the errno a message can name.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cerrno>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>

#include "tagtruth/posix/write_all.hpp"
#include "temp_dir.hpp"

namespace tagtruth::posix {
namespace {

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

TEST(WriteAll, PwriteAllWritesAtTheOffsetAndLeavesTheFileOffsetAlone) {
  const testing::TempDir dir;
  const std::string path = dir / "f.bin";
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_TRUE(writeAll(fd, "0123456789", 10));
  ASSERT_TRUE(pwriteAll(fd, "ab", 2, 3));
  ASSERT_TRUE(writeAll(fd, "XY", 2));  // continues at 10, not after the pwrite
  ::close(fd);
  EXPECT_EQ(readFile(path), "012ab56789XY");
}

TEST(WriteAll, AWriteLargerThanAPipeBufferArrivesWhole) {
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  const std::string big(1 << 20, 'q');  // far beyond the pipe's 64 KiB buffer
  std::string got;
  std::thread reader([&] {
    char buf[4096];
    ssize_t n;
    while ((n = ::read(fds[0], buf, sizeof buf)) > 0) got.append(buf, static_cast<std::size_t>(n));
  });
  EXPECT_TRUE(writeAll(fds[1], big.data(), big.size()));
  ::close(fds[1]);
  reader.join();
  ::close(fds[0]);
  EXPECT_EQ(got.size(), big.size());
  EXPECT_EQ(got, big);
}

TEST(WriteAll, FailuresReturnFalseWithTheirErrno) {
  const int full = ::open("/dev/full", O_WRONLY | O_CLOEXEC);
  if (full >= 0) {
    errno = 0;
    EXPECT_FALSE(writeAll(full, "x", 1));
    EXPECT_EQ(errno, ENOSPC);
    ::close(full);
  }
  const testing::TempDir dir;
  const std::string path = dir / "ro.bin";
  std::ofstream(path) << "x";
  const int ro = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  ASSERT_GE(ro, 0);
  errno = 0;
  EXPECT_FALSE(pwriteAll(ro, "y", 1, 0));
  EXPECT_EQ(errno, EBADF);
  ::close(ro);
}

}  // namespace
}  // namespace tagtruth::posix
