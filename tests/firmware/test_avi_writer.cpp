// AVI (MJPEG) recording: structure, playability by ffprobe, the burned-in attitude, and
// what happens when the file cannot grow (file-size limit, as a full disk would).
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "recording/avi_writer.hpp"
#include "recording/jpeg_codec.hpp"
#include "recording/overlay.hpp"
#include "recording/video_recorder.hpp"
#include "temp_dir.hpp"

namespace tagtruth::firmware {
namespace {

using tagtruth::testing::TempDir;

std::vector<std::uint8_t> readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::uint32_t u32(const std::vector<std::uint8_t>& b, std::size_t at) {
  return b[at] | (b[at + 1] << 8) | (b[at + 2] << 16) |
         (static_cast<std::uint32_t>(b[at + 3]) << 24);
}

bool fourcc(const std::vector<std::uint8_t>& b, std::size_t at, const char* c) {
  return at + 4 <= b.size() && std::memcmp(b.data() + at, c, 4) == 0;
}

// A moving grey test pattern with noise, so JPEG frames have realistic sizes.
std::vector<std::uint8_t> pattern(int w, int h, int k) {
  std::vector<std::uint8_t> img(static_cast<std::size_t>(w) * h);
  unsigned seed = 12345u + static_cast<unsigned>(k);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      seed = seed * 1664525u + 1013904223u;
      img[y * w + x] = static_cast<std::uint8_t>((((x + 3 * k) / 16 + y / 16) % 2 ? 170 : 90) +
                                                 static_cast<int>((seed >> 24) % 16));
    }
  return img;
}

// ffprobe's decoded frame count, or -1 when ffprobe is not installed (-2 if it failed).
int ffprobeFrames(const std::string& path) {
  if (std::system("command -v ffprobe >/dev/null 2>&1") != 0) return -1;
  const std::string cmd =
      "ffprobe -v error -count_frames -select_streams v:0 -show_entries "
      "stream=nb_read_frames,codec_name -of csv=p=0 '" +
      path + "' 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  char buf[256] = {0};
  const std::size_t n = std::fread(buf, 1, sizeof buf - 1, p);
  pclose(p);
  const std::string out(buf, n);
  // "mjpeg,25"
  if (out.rfind("mjpeg,", 0) != 0) {
    ADD_FAILURE() << "ffprobe said: " << out;
    return -2;
  }
  return std::atoi(out.c_str() + 6);
}

// Walks the RIFF structure; returns the number of '00dc' chunks in movi and checks the
// header fields and index agree with it.
int checkStructure(const std::vector<std::uint8_t>& b, int width, int height) {
  EXPECT_TRUE(fourcc(b, 0, "RIFF") && fourcc(b, 8, "AVI "));
  EXPECT_EQ(u32(b, 4) + 8, b.size());
  EXPECT_TRUE(fourcc(b, 12, "LIST") && fourcc(b, 20, "hdrl") && fourcc(b, 24, "avih"));
  const std::uint32_t total_frames = u32(b, 32 + 16);
  EXPECT_EQ(u32(b, 32 + 32), static_cast<std::uint32_t>(width));
  EXPECT_EQ(u32(b, 32 + 36), static_cast<std::uint32_t>(height));
  // movi list follows hdrl.
  const std::size_t movi = 20 + u32(b, 16);
  EXPECT_TRUE(fourcc(b, movi, "LIST") && fourcc(b, movi + 8, "movi"));
  const std::size_t movi_end = movi + 8 + u32(b, movi + 4);
  int chunks = 0;
  std::vector<std::size_t> offsets;
  for (std::size_t p = movi + 12; p < movi_end;) {
    EXPECT_TRUE(fourcc(b, p, "00dc")) << "at " << p;
    const std::uint32_t size = u32(b, p + 4);
    int w = 0, h = 0;
    EXPECT_TRUE(jpegDimensions(b.data() + p + 8, size, w, h)) << "frame " << chunks;
    EXPECT_EQ(w, width);
    offsets.push_back(p - (movi + 8));
    p += 8 + size + (size & 1);
    ++chunks;
  }
  EXPECT_EQ(total_frames, static_cast<std::uint32_t>(chunks));
  EXPECT_TRUE(fourcc(b, movi_end, "idx1"));
  EXPECT_EQ(u32(b, movi_end + 4), 16u * static_cast<std::uint32_t>(chunks));
  for (int i = 0; i < chunks; ++i)
    EXPECT_EQ(u32(b, movi_end + 8 + 16 * i + 8), offsets[i]) << "index entry " << i;
  EXPECT_EQ(movi_end + 8 + 16 * chunks, b.size());
  return chunks;
}

TEST(AviWriter, WritesAPlayableFileWithTheRightFrameCount) {
  TempDir dir;
  const std::string path = dir / "v.avi";
  const int w = 320, h = 240, n = 25;
  JpegEncoder enc;
  AviWriter avi;
  ASSERT_TRUE(avi.open(path, w, h, 30.0)) << avi.error();
  std::vector<std::uint8_t> jpeg;
  for (int k = 0; k < n; ++k) {
    const std::vector<std::uint8_t> img = pattern(w, h, k);
    ASSERT_TRUE(enc.encodeGrey(img.data(), w, h, w, 80, jpeg));
    ASSERT_TRUE(avi.writeFrame(jpeg.data(), jpeg.size())) << avi.error();
  }
  EXPECT_TRUE(avi.close()) << avi.error();
  EXPECT_EQ(checkStructure(readFile(path), w, h), n);
  const int probed = ffprobeFrames(path);
  if (probed == -1) GTEST_SKIP() << "ffprobe not installed (scripts/setup.sh installs ffmpeg)";
  EXPECT_EQ(probed, n);
}

TEST(AviWriter, RefusesToOverwriteAndNamesAnUnwritableFolder) {
  TempDir dir;
  AviWriter avi;
  EXPECT_FALSE(avi.open("/nonexistent_folder_for_test/v.avi", 64, 48, 10));
  EXPECT_NE(avi.error().find("cannot create /nonexistent_folder_for_test/v.avi"), std::string::npos)
      << avi.error();
  std::ofstream(dir / "exists.avi") << "x";
  EXPECT_FALSE(avi.open(dir / "exists.avi", 64, 48, 10));
  EXPECT_EQ(readFile(dir / "exists.avi").size(), 1u);
}

// A file-size limit makes writes fail with EFBIG exactly as a full disk fails with ENOSPC.
// The recording must stop with a message and leave a valid file of the frames before.
TEST(AviWriter, FileSizeLimitStopsRecordingAndKeepsAValidFile) {
  TempDir dir;
  const std::string path = dir / "full.avi";
  const int w = 320, h = 240;
  ignoreFileSizeSignal();
  rlimit old{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
  rlimit lim = old;
  lim.rlim_cur = 150 * 1024;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &lim), 0);

  JpegEncoder enc;
  AviWriter avi;
  bool opened = avi.open(path, w, h, 10.0);
  int accepted = 0;
  std::vector<std::uint8_t> jpeg;
  for (int k = 0; opened && k < 500; ++k) {
    const std::vector<std::uint8_t> img = pattern(w, h, k);
    ASSERT_TRUE(enc.encodeGrey(img.data(), w, h, w, 90, jpeg));
    if (!avi.writeFrame(jpeg.data(), jpeg.size())) break;
    ++accepted;
  }
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &old), 0);
  ASSERT_TRUE(opened) << avi.error();
  EXPECT_FALSE(avi.isOpen());
  EXPECT_GT(accepted, 2);
  EXPECT_LT(accepted, 500);
  EXPECT_NE(avi.error().find("File too large"), std::string::npos) << avi.error();
  EXPECT_NE(avi.error().find("recording stopped"), std::string::npos) << avi.error();

  const std::vector<std::uint8_t> bytes = readFile(path);
  EXPECT_LE(bytes.size(), 150u * 1024u);
  const int chunks = checkStructure(bytes, w, h);
  // Every frame accepted is there, unless the index needed the room of the last ones.
  EXPECT_LE(chunks, accepted);
  EXPECT_GE(chunks, accepted - 1);
  EXPECT_EQ(static_cast<int>(avi.frames()), chunks);
  const int probed = ffprobeFrames(path);
  if (probed == -1) GTEST_SKIP() << "ffprobe not installed";
  EXPECT_EQ(probed, chunks);
}

TEST(VideoRecorder, BurnsTheAttitudeIntoTheCorner) {
  TempDir dir;
  const std::string path = dir / "att.avi";
  const int w = 640, h = 480;
  std::vector<std::uint8_t> grey(static_cast<std::size_t>(w) * h, 128);
  core::AttitudeSample s;
  s.attitude = {core::deg2rad(12.5), core::deg2rad(-3.25), core::deg2rad(171.0)};
  s.capture_time_ns = 12'345'000'000;
  s.tags_used = 3;
  VideoRecorder rec;
  std::string error;
  ASSERT_TRUE(rec.start(path, w, h, 10.0, 95, error)) << error;
  ASSERT_TRUE(rec.addFrame(grey.data(), w, h, w, s)) << rec.error();
  EXPECT_EQ(rec.stop(), 1u);

  // The text is what formatAttitudeLines says, drawn as drawAttitudeBox draws it.
  char lines[4][48];
  formatAttitudeLines(s, lines);
  EXPECT_STREQ(lines[0], "ROLL    +12.50 DEG");
  EXPECT_STREQ(lines[2], "YAW    +171.00 DEG");
  std::vector<std::uint8_t> expected(grey);
  drawAttitudeBox({expected.data(), w, h, w}, s);

  const std::vector<std::uint8_t> b = readFile(path);
  const std::size_t movi = 20 + u32(b, 16);
  const std::uint32_t size = u32(b, movi + 16);
  std::vector<std::uint8_t> decoded;
  int dw = 0, dh = 0;
  ASSERT_TRUE(decodeJpegGrey(b.data() + movi + 20, size, decoded, dw, dh));
  ASSERT_EQ(dw, w);
  double ink = 0, bg = 0, far = 0;
  int n_ink = 0, n_bg = 0, n_far = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const std::uint8_t e = expected[y * w + x];
      const double d = decoded[y * w + x];
      if (e == 255)
        ink += d, ++n_ink;
      else if (e == 0)
        bg += d, ++n_bg;
      else
        far += d, ++n_far;
    }
  ASSERT_GT(n_ink, 200);
  EXPECT_GT(ink / n_ink, 200.0);         // the glyphs are there, bright
  EXPECT_LT(bg / n_bg, 60.0);            // on their dark box
  EXPECT_NEAR(far / n_far, 128.0, 3.0);  // and the rest of the frame is untouched
}

}  // namespace
}  // namespace tagtruth::firmware
