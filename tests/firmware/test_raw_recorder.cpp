// Raw frame recording in the replay format: images + timestamps.csv + config.toml, and
// consistency when the files cannot grow.
#include <dirent.h>
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "recording/avi_writer.hpp"
#include "recording/raw_recorder.hpp"
#include "temp_dir.hpp"

namespace tagtruth::firmware {
namespace {

using tagtruth::testing::TempDir;

std::string readText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::set<std::string> listDir(const std::string& path) {
  std::set<std::string> names;
  DIR* d = opendir(path.c_str());
  if (d == nullptr) return names;
  while (dirent* e = readdir(d))
    if (e->d_name[0] != '.') names.insert(e->d_name);
  closedir(d);
  return names;
}

// A frame with a stride wider than its width, every pixel encoding (frame, x, y).
struct TestFrame {
  std::vector<std::uint8_t> pixels;
  hal::Frame frame;
  TestFrame(int w, int h, int k) : pixels(static_cast<std::size_t>(w + 7) * h, 0xEE) {
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        pixels[y * (w + 7) + x] = static_cast<std::uint8_t>(k * 31 + x + 3 * y);
    frame.pixels = pixels.data();
    frame.width = w;
    frame.height = h;
    frame.stride = w + 7;
    frame.capture_time_ns = 1'000'000'000LL + k * 33'333'333LL;
    frame.sequence = static_cast<std::uint64_t>(k);
  }
};

// Checks the folder is a consistent recording; returns the listed frame count.
int checkRecording(const std::string& dir, int w, int h) {
  const std::string listing = readText(dir + "/timestamps.csv");
  std::istringstream in(listing);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "frame,t_s,utc_s");
  int n = 0;
  std::set<std::string> listed;
  while (std::getline(in, line)) {
    const std::size_t comma = line.find(',');
    EXPECT_NE(comma, std::string::npos) << line;
    const std::string name = line.substr(0, comma);
    listed.insert(name);
    const std::string pgm = readText(dir + "/" + name);
    const std::string header = "P5\n" + std::to_string(w) + " " + std::to_string(h) + "\n255\n";
    EXPECT_EQ(pgm.size(), header.size() + static_cast<std::size_t>(w) * h)
        << name << " is incomplete";
    EXPECT_EQ(pgm.substr(0, header.size()), header);
    ++n;
  }
  EXPECT_FALSE(listing.empty() || listing.back() != '\n') << "last line incomplete";
  // No image that timestamps.csv does not list, no temporary files.
  for (const std::string& f : listDir(dir)) {
    if (f != "timestamps.csv" && f != "config.toml") {
      EXPECT_TRUE(listed.count(f)) << "unlisted " << f;
    }
  }
  return n;
}

void waitWritten(const RawRecorder& rec, std::uint64_t n) {
  for (int i = 0; i < 500 && rec.status().written < n && rec.active(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
}

TEST(RawRecorder, WritesTheReplayFormat) {
  TempDir dir;
  const std::string rec_dir = dir / "session";
  RawRecorder rec(64, 48, 4);
  std::string error;
  ASSERT_TRUE(rec.start(rec_dir, "[camera]\nsource = \"sim\"\n", error)) << error;
  for (int k = 0; k < 10; ++k) {
    TestFrame f(64, 48, k);
    // The frame's UTC (AttitudeSample::capture_utc_ns) when the loop knows it; frame 5 not.
    rec.offer(f.frame, k == 5 ? 0 : 1'797'400'000'000'000'000LL + f.frame.capture_time_ns);
    waitWritten(rec, static_cast<std::uint64_t>(k + 1));  // the ring holds 4: keep up
  }
  EXPECT_EQ(rec.stop(), 10u);
  EXPECT_EQ(checkRecording(rec_dir, 64, 48), 10);
  EXPECT_EQ(readText(rec_dir + "/config.toml"), "[camera]\nsource = \"sim\"\n");
  // Pixels are the frame's, without the stride padding; times in seconds.
  const std::string pgm = readText(rec_dir + "/frame_00000003.pgm");
  const std::size_t off = std::string("P5\n64 48\n255\n").size();
  EXPECT_EQ(static_cast<std::uint8_t>(pgm[off + 5 * 64 + 2]),
            static_cast<std::uint8_t>(3 * 31 + 2 + 15));
  const std::string listing = readText(rec_dir + "/timestamps.csv");
  EXPECT_NE(listing.find("frame_00000003.pgm,1.099999999,1797400001.100000\n"), std::string::npos)
      << listing;
  EXPECT_NE(listing.find("frame_00000005.pgm,1.166666665,\n"), std::string::npos) << listing;
  // An existing recording is not overwritten.
  EXPECT_FALSE(rec.start(rec_dir, "", error));
  EXPECT_NE(error.find("already holds a recording"), std::string::npos) << error;
  EXPECT_FALSE(rec.start("/nonexistent_parent_for_test/x", "", error));
  EXPECT_NE(error.find("cannot create the recording folder /nonexistent_parent_for_test/x"),
            std::string::npos)
      << error;
}

TEST(RawRecorder, FullRingDropsAndCountsWithoutBlocking) {
  TempDir dir;
  RawRecorder rec(640, 480, 2);
  std::string error;
  ASSERT_TRUE(rec.start(dir / "r", "", error)) << error;
  TestFrame f(640, 480, 1);
  for (int k = 0; k < 200; ++k) {
    f.frame.capture_time_ns += 1000;
    rec.offer(f.frame);
  }
  const std::uint64_t written = rec.stop();
  const RawRecorderStatus s = rec.status();
  EXPECT_EQ(written + s.dropped, 200u);
  EXPECT_EQ(checkRecording(dir / "r", 640, 480), static_cast<int>(written));
  // Not recording: offer does nothing.
  rec.offer(f.frame);
  EXPECT_EQ(rec.status().written, written);
}

// The image write fails (a frame larger than the file-size limit): the partial image is
// removed, the listing stays consistent, recording stops with a message.
TEST(RawRecorder, FailedImageWriteLeavesAConsistentRecording) {
  TempDir dir;
  const std::string rec_dir = dir / "r";
  ignoreFileSizeSignal();
  RawRecorder rec(400, 400, 4);
  std::string error;
  ASSERT_TRUE(rec.start(rec_dir, "", error)) << error;
  rlimit old{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
  rlimit lim = old;
  lim.rlim_cur = 100 * 1024;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &lim), 0);
  for (int k = 0; k < 5; ++k) {
    TestFrame f(64, 64, k);
    rec.offer(f.frame);
    waitWritten(rec, static_cast<std::uint64_t>(k + 1));
  }
  TestFrame big(400, 400, 5);  // 160 kB > the limit
  rec.offer(big.frame);
  for (int i = 0; i < 500 && rec.active(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  TestFrame after(64, 64, 6);
  rec.offer(after.frame);  // ignored: recording has stopped
  const std::uint64_t written = rec.stop();
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &old), 0);
  EXPECT_EQ(written, 5u);
  const RawRecorderStatus s = rec.status();
  EXPECT_FALSE(s.active);
  EXPECT_NE(s.error.find("frame_00000005.pgm failed: File too large"), std::string::npos)
      << s.error;
  EXPECT_EQ(checkRecording(rec_dir, 64, 64), 5);
}

// timestamps.csv itself cannot grow: the image it would list is removed again.
TEST(RawRecorder, FailedListingWriteRemovesTheUnlistedImage) {
  TempDir dir;
  const std::string rec_dir = dir / "r";
  ignoreFileSizeSignal();
  RawRecorder rec(8, 8, 4);
  std::string error;
  ASSERT_TRUE(rec.start(rec_dir, "", error)) << error;
  rlimit old{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
  rlimit lim = old;
  lim.rlim_cur = 10 + 4 * 31 + 20;  // header + 4 lines of 31 bytes; an 8x8 PGM is 75 bytes
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &lim), 0);
  for (int k = 0; k < 10 && rec.active(); ++k) {
    TestFrame f(8, 8, k);
    rec.offer(f.frame);
    waitWritten(rec, static_cast<std::uint64_t>(k + 1));
  }
  const std::uint64_t written = rec.stop();
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &old), 0);
  EXPECT_EQ(written, 4u);
  EXPECT_NE(rec.status().error.find("timestamps.csv in " + rec_dir + " failed: File too large"),
            std::string::npos)
      << rec.status().error;
  EXPECT_EQ(checkRecording(rec_dir, 8, 8), 4);
}

}  // namespace
}  // namespace tagtruth::firmware
