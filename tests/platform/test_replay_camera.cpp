// Replay camera on real files in a temporary folder: PGM, PPM, PNG and JPEG decoding,
// timestamps.csv, and every fault reported, counted and skipped.
// GCC 12 false positive in libstdc++ string concatenation at -O2/-O3 (GCC bug 105329).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wrestrict"
#endif

#include <gtest/gtest.h>
#include <png.h>
#include <turbojpeg.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "tagtruth/platform/replay/replay_camera.hpp"

namespace tagtruth::platform {
namespace {

namespace fs = std::filesystem;

constexpr int kW = 64, kH = 48;

std::vector<std::uint8_t> pattern(int seed) {
  std::vector<std::uint8_t> p(kW * kH);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x)
      p[static_cast<std::size_t>(y * kW + x)] =
          static_cast<std::uint8_t>((x * 3 + y * 5 + seed * 17) & 0xff);
  return p;
}

void writeBytes(const fs::path& path, const void* data, std::size_t n) {
  std::ofstream f(path, std::ios::binary);
  f.write(static_cast<const char*>(data), static_cast<std::streamsize>(n));
}

void writePgm(const fs::path& path, const std::vector<std::uint8_t>& px, int w = kW, int h = kH) {
  std::string header = "P5\n# comment\n" + std::to_string(w) + " " + std::to_string(h) + "\n255\n";
  std::string all = header + std::string(px.begin(), px.end());
  writeBytes(path, all.data(), all.size());
}

void writePpm(const fs::path& path, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
  std::string all = "P6\n" + std::to_string(kW) + " " + std::to_string(kH) + "\n255\n";
  for (int i = 0; i < kW * kH; ++i) {
    all += static_cast<char>(r);
    all += static_cast<char>(g);
    all += static_cast<char>(b);
  }
  writeBytes(path, all.data(), all.size());
}

void writePng(const fs::path& path, const std::vector<std::uint8_t>& px) {
  png_image img;
  std::memset(&img, 0, sizeof(img));
  img.version = PNG_IMAGE_VERSION;
  img.width = kW;
  img.height = kH;
  img.format = PNG_FORMAT_GRAY;
  ASSERT_NE(png_image_write_to_file(&img, path.c_str(), 0, px.data(), kW, nullptr), 0);
}

std::vector<unsigned char> jpegBytes(const std::vector<std::uint8_t>& px) {
  tjhandle h = tjInitCompress();
  unsigned char* buf = nullptr;
  unsigned long size = 0;
  EXPECT_EQ(tjCompress2(h, px.data(), kW, kW, kH, TJPF_GRAY, &buf, &size, TJSAMP_GRAY, 95, 0), 0);
  std::vector<unsigned char> out(buf, buf + size);
  tjFree(buf);
  tjDestroy(h);
  return out;
}

class ReplayDir : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           (std::string("tagtruth_replay_") +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::unique_ptr<ReplayCamera> open(std::string& error) {
    ReplayCameraOptions o;
    o.directory = dir_.string();
    o.fps = 10.0;
    o.log = nullptr;
    auto cam = ReplayCamera::open(o, error);
    if (cam) {
      EXPECT_EQ(cam->start(), hal::Status::kOk);
    }
    return cam;
  }
  fs::path dir_;
};

TEST_F(ReplayDir, DecodesEveryFormatInLexicalOrderSpacedByFps) {
  writePgm(dir_ / "a.pgm", pattern(0));
  writePng(dir_ / "b.png", pattern(1));
  const auto jpg = jpegBytes(pattern(2));
  writeBytes(dir_ / "c.jpg", jpg.data(), jpg.size());
  writePpm(dir_ / "d.ppm", 200, 100, 50);
  writeBytes(dir_ / "notes.txt", "x", 1);  // not an image: ignored
  std::string error;
  auto cam = open(error);
  ASSERT_TRUE(cam) << error;
  EXPECT_EQ(cam->width(), kW);
  hal::Frame f;
  const char* names[] = {"a.pgm", "b.png", "c.jpg", "d.ppm"};
  for (int i = 0; i < 4; ++i) {
    ASSERT_EQ(cam->acquire(f, 0), hal::Status::kOk) << cam->lastError();
    EXPECT_STREQ(f.name, names[i]);
    EXPECT_EQ(f.sequence, static_cast<std::uint64_t>(i));
    EXPECT_EQ(f.capture_time_ns, i * 100000000LL);
    EXPECT_EQ(f.width, kW);
    EXPECT_EQ(f.stride, kW);
    if (i < 2) {
      const auto expect = pattern(i);
      EXPECT_EQ(std::memcmp(f.pixels, expect.data(), expect.size()), 0) << names[i];
    } else if (i == 2) {
      const auto expect = pattern(2);
      int worst = 0;
      for (std::size_t k = 0; k < expect.size(); ++k)
        worst = std::max(worst, std::abs(int(f.pixels[k]) - int(expect[k])));
      EXPECT_LE(worst, 12);
    } else {
      // BT.601 luma of (200, 100, 50) = 124.3
      EXPECT_NEAR(f.pixels[0], 124, 1);
    }
    cam->release(f);
  }
  EXPECT_EQ(cam->acquire(f, 0), hal::Status::kEndOfStream);
  EXPECT_EQ(cam->stats().delivered, 4u);
  EXPECT_EQ(cam->stats().errors, 0u);
}

TEST_F(ReplayDir, TimestampsCsvGivesTheCaptureTimes) {
  writePgm(dir_ / "f0.pgm", pattern(0));
  writePgm(dir_ / "f1.pgm", pattern(1));
  writeBytes(dir_ / "timestamps.csv", "frame,t_s\nf0.pgm,12.5\nf1.pgm,12.5333\n", 37);
  std::string error;
  auto cam = open(error);
  ASSERT_TRUE(cam) << error;
  hal::Frame f;
  ASSERT_EQ(cam->acquire(f, 0), hal::Status::kOk);
  EXPECT_EQ(f.capture_time_ns, 12500000000LL);
  cam->release(f);
  ASSERT_EQ(cam->acquire(f, 0), hal::Status::kOk);
  EXPECT_EQ(f.capture_time_ns, 12533300000LL);
  cam->release(f);
}

TEST_F(ReplayDir, TimestampsCsvSetsTheOrderNotTheNames) {
  // Names that sort against time (a counter that wrapped, a renamed file): the listed
  // times decide the order, so nothing is reported as a time going backwards.
  writePgm(dir_ / "b.pgm", pattern(0));
  writePgm(dir_ / "a.pgm", pattern(1));
  writePgm(dir_ / "c.pgm", pattern(2));
  const std::string csv = "frame,t_s\nb.pgm,1.0\na.pgm,1.1\nc.pgm,1.2\n";
  writeBytes(dir_ / "timestamps.csv", csv.data(), csv.size());
  std::string error;
  auto cam = open(error);
  ASSERT_TRUE(cam) << error;
  hal::Frame f;
  const char* names[] = {"b.pgm", "a.pgm", "c.pgm"};
  for (int i = 0; i < 3; ++i) {
    ASSERT_EQ(cam->acquire(f, 0), hal::Status::kOk) << cam->lastError();
    EXPECT_STREQ(f.name, names[i]);
    EXPECT_EQ(f.capture_time_ns, 1000000000LL + i * 100000000LL);
    cam->release(f);
  }
  EXPECT_EQ(cam->acquire(f, 0), hal::Status::kEndOfStream);
  EXPECT_EQ(cam->stats().errors, 0u);
}

TEST_F(ReplayDir, TimestampsCsvNamesWithACommaOrAQuoteAreWrittenInDoubleQuotes) {
  // RFC 4180 quoting: "a,b.pgm" and "say ""hi"".pgm"; an unquoted name ends at its comma.
  writePgm(dir_ / "a,b.pgm", pattern(0));
  writePgm(dir_ / "say \"hi\".pgm", pattern(1));
  writePgm(dir_ / "plain.pgm", pattern(2));
  const std::string csv =
      "frame,t_s\n\"a,b.pgm\",1.0\n\"say \"\"hi\"\".pgm\" , 1.1\nplain.pgm,1.2\n";
  writeBytes(dir_ / "timestamps.csv", csv.data(), csv.size());
  std::string error;
  auto cam = open(error);
  ASSERT_TRUE(cam) << error;
  hal::Frame f;
  const char* names[] = {"a,b.pgm", "say \"hi\".pgm", "plain.pgm"};
  for (int i = 0; i < 3; ++i) {
    ASSERT_EQ(cam->acquire(f, 0), hal::Status::kOk) << cam->lastError();
    EXPECT_STREQ(f.name, names[i]);
    EXPECT_EQ(f.capture_time_ns, 1000000000LL + i * 100000000LL);
    cam->release(f);
  }
  EXPECT_EQ(cam->stats().errors, 0u);

  // An unclosed quote is a bad row, named with its line.
  const std::string bad = "frame,t_s\n\"a,b.pgm,1.0\n";
  writeBytes(dir_ / "timestamps.csv", bad.data(), bad.size());
  EXPECT_FALSE(open(error));
  EXPECT_NE(error.find("timestamps.csv:2: expected 'file,t_s' (a name with a comma in double "
                       "quotes"),
            std::string::npos)
      << error;
}

TEST_F(ReplayDir, TimestampsCsvWithUtcGivesEachFrameItsUnixTime) {
  writePgm(dir_ / "f0.pgm", pattern(0));
  writePgm(dir_ / "f1.pgm", pattern(1));
  const std::string listing = "frame,t_s,utc_s\nf0.pgm,12.5,1797400000.250000\nf1.pgm,12.5333,\n";
  writeBytes(dir_ / "timestamps.csv", listing.data(), listing.size());
  std::string error;
  auto cam = open(error);
  ASSERT_TRUE(cam) << error;
  hal::Frame f;
  ASSERT_EQ(cam->acquire(f, 0), hal::Status::kOk);
  EXPECT_EQ(f.capture_time_ns, 12500000000LL);
  EXPECT_NEAR(static_cast<double>(f.utc_ns), 1797400000.25e9, 1e3);
  cam->release(f);
  ASSERT_EQ(cam->acquire(f, 0), hal::Status::kOk);
  EXPECT_EQ(f.utc_ns, 0) << "an empty utc_s cell: unknown";
  cam->release(f);
}

TEST_F(ReplayDir, ABadUtcCellNamesTheFileAndLine) {
  writePgm(dir_ / "f0.pgm", pattern(0));
  const std::string listing = "frame,t_s,utc_s\nf0.pgm,12.5,soon\n";
  writeBytes(dir_ / "timestamps.csv", listing.data(), listing.size());
  std::string error;
  EXPECT_FALSE(open(error));
  EXPECT_NE(error.find("timestamps.csv:2: bad utc_s 'soon'"), std::string::npos) << error;
}

TEST_F(ReplayDir, EveryFaultIsReportedCountedAndSkipped) {
  writePgm(dir_ / "00.pgm", pattern(0));
  writeBytes(dir_ / "01.png", "this is not a png at all", 24);  // corrupt
  const auto jpg = jpegBytes(pattern(2));
  writeBytes(dir_ / "02.jpg", jpg.data(), jpg.size() / 2);                // truncated
  writePgm(dir_ / "03.pgm", std::vector<std::uint8_t>(32 * 32), 32, 32);  // wrong size
  writePgm(dir_ / "04.pgm", pattern(4));                                  // time repeats
  writeBytes(dir_ / "05.pgm", "", 0);                                     // empty
  writePgm(dir_ / "07.pgm", pattern(7));
  const std::string csv =
      "frame,t_s\n00.pgm,1.0\n01.png,1.1\n02.jpg,1.2\n03.pgm,1.3\n04.pgm,1.0\n05.pgm,1.5\n"
      "06.pgm,1.6\n07.pgm,1.7\n";  // 06.pgm is listed but missing
  writeBytes(dir_ / "timestamps.csv", csv.data(), csv.size());
  std::string error;
  auto cam = open(error);
  ASSERT_TRUE(cam) << error;
  hal::Frame f;
  ASSERT_EQ(cam->acquire(f, 0), hal::Status::kOk);
  EXPECT_STREQ(f.name, "00.pgm");
  cam->release(f);
  // In time order (timestamps.csv sets it): 04.pgm right after 00.pgm, at the same time.
  const char* skipped[] = {"04.pgm", "01.png", "02.jpg", "03.pgm", "05.pgm", "06.pgm"};
  for (const char* name : skipped) {
    ASSERT_EQ(cam->acquire(f, 0), hal::Status::kSkipped) << name;
    EXPECT_EQ(std::string(cam->lastError()).rfind(name, 0), 0u) << cam->lastError();
  }
  EXPECT_NE(std::string(cam->lastError()).find("timestamps.csv"), std::string::npos);
  ASSERT_EQ(cam->acquire(f, 0), hal::Status::kOk);
  EXPECT_STREQ(f.name, "07.pgm");
  EXPECT_EQ(f.sequence, 1u);  // sequence counts delivered frames
  cam->release(f);
  EXPECT_EQ(cam->acquire(f, 0), hal::Status::kEndOfStream);
  EXPECT_EQ(cam->stats().errors, 6u);
  EXPECT_EQ(cam->stats().delivered, 2u);
}

TEST_F(ReplayDir, MissingAndEmptyFoldersAndBadTimestampsAreOneLineErrors) {
  std::string error;
  ReplayCameraOptions o;
  o.directory = (dir_ / "nope").string();
  EXPECT_FALSE(ReplayCamera::open(o, error));
  EXPECT_NE(error.find("does not exist"), std::string::npos) << error;
  o.directory = dir_.string();
  EXPECT_FALSE(ReplayCamera::open(o, error));
  EXPECT_NE(error.find("holds no images"), std::string::npos) << error;
  writePgm(dir_ / "a.pgm", pattern(0));
  writeBytes(dir_ / "timestamps.csv", "name,time\na.pgm,1\n", 18);
  EXPECT_FALSE(ReplayCamera::open(o, error));
  EXPECT_NE(error.find("timestamps.csv:1"), std::string::npos) << error;
  writeBytes(dir_ / "timestamps.csv", "frame,t_s\na.pgm,soon\n", 21);
  EXPECT_FALSE(ReplayCamera::open(o, error));
  EXPECT_NE(error.find("timestamps.csv:2"), std::string::npos) << error;
}

TEST_F(ReplayDir, PoolBuffersAreReusedNotReallocated) {
  for (int i = 0; i < 6; ++i) writePgm(dir_ / ("f" + std::to_string(i) + ".pgm"), pattern(i));
  std::string error;
  auto cam = open(error);
  ASSERT_TRUE(cam) << error;
  hal::Frame f;
  std::vector<const std::uint8_t*> seen;
  while (cam->acquire(f, 0) == hal::Status::kOk) {
    if (std::find(seen.begin(), seen.end(), f.pixels) == seen.end()) seen.push_back(f.pixels);
    cam->release(f);
  }
  EXPECT_LE(seen.size(), 2u);  // the pool
}

}  // namespace
}  // namespace tagtruth::platform
