// FileFlash (the default store backend) on real files, and MtdFlash's refusal of a
// non-MTD file.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <vector>

#include "tagtruth/core/storage/flash_record_store.hpp"
#include "tagtruth/platform/flash/file_flash.hpp"
#include "tagtruth/platform/flash/mtd_flash.hpp"
#include "temp_dir.hpp"

using namespace tagtruth;
using platform::flash::FileFlash;
namespace fs = std::filesystem;

namespace {

using tagtruth::testing::TempDir;
constexpr hal::FlashGeometry kGeom = platform::flash::kDefaultImageGeometry;
}  // namespace

TEST(FileFlash, CreatesAnErasedImageAndKeepsDataAcrossReopen) {
  TempDir dir;
  const std::string img = (dir.path / "store.img").string();
  std::string msg;
  EXPECT_EQ(FileFlash::open(img, kGeom, false, msg), nullptr);
  EXPECT_NE(msg.find("does not exist"), std::string::npos);
  EXPECT_NE(msg.find(img), std::string::npos);
  {
    auto f = FileFlash::open(img, kGeom, true, msg);
    ASSERT_NE(f, nullptr) << msg;
    EXPECT_EQ(fs::file_size(img), kGeom.totalBytes());
    std::vector<std::uint8_t> out(kGeom.sector_size);
    ASSERT_EQ(f->read(0, out), hal::Status::kOk);
    EXPECT_EQ(out, std::vector<std::uint8_t>(kGeom.sector_size, 0xFF));
    const std::uint8_t a[] = {0x0F, 0xF0};
    const std::uint8_t b[] = {0x3C, 0x3C};
    ASSERT_EQ(f->program(100, a), hal::Status::kOk);
    ASSERT_EQ(f->program(100, b), hal::Status::kOk);
    EXPECT_EQ(f->program(255, a), hal::Status::kInvalidArgument);  // crosses a page
    EXPECT_EQ(f->erase(kGeom.sector_count), hal::Status::kInvalidArgument);
  }
  auto f = FileFlash::open(img, kGeom, false, msg);
  ASSERT_NE(f, nullptr) << msg;
  std::vector<std::uint8_t> out(2);
  ASSERT_EQ(f->read(100, out), hal::Status::kOk);
  EXPECT_EQ(out, (std::vector<std::uint8_t>{0x0C, 0x30}));  // ANDed, on disk
  ASSERT_EQ(f->erase(0), hal::Status::kOk);
  ASSERT_EQ(f->read(100, out), hal::Status::kOk);
  EXPECT_EQ(out, (std::vector<std::uint8_t>{0xFF, 0xFF}));
}

TEST(FileFlash, RecordStoreRoundTripsThroughTheFile) {
  TempDir dir;
  const std::string img = (dir.path / "store.img").string();
  std::string msg;
  const std::vector<std::uint8_t> payload = {1, 2, 3, 4, 5, 6, 7};
  {
    auto f = FileFlash::open(img, kGeom, true, msg);
    ASSERT_NE(f, nullptr);
    core::FlashRecordStore store(*f);
    ASSERT_EQ(store.save(payload), core::StoreStatus::kOk) << store.lastError();
  }
  auto f = FileFlash::open(img, kGeom, false, msg);
  ASSERT_NE(f, nullptr);
  core::FlashRecordStore store(*f);
  std::vector<std::uint8_t> buf(64);
  core::RecordInfo info;
  ASSERT_EQ(store.load(buf, info), core::StoreStatus::kOk);
  EXPECT_EQ(std::vector<std::uint8_t>(buf.begin(), buf.begin() + 7), payload);
}

TEST(FileFlash, WrongSizeDirectoryAndUnreadableFilesAreClearErrors) {
  TempDir dir;
  std::string msg;
  const std::string wrong = (dir.path / "wrong.img").string();
  std::ofstream(wrong) << "this is a text file, not a flash image\n";
  EXPECT_EQ(FileFlash::open(wrong, kGeom, true, msg), nullptr);
  EXPECT_NE(msg.find("expected 16384"), std::string::npos) << msg;
  EXPECT_NE(msg.find(wrong), std::string::npos);
  EXPECT_EQ(fs::file_size(wrong), 39u);  // not "repaired" behind the user's back

  EXPECT_EQ(FileFlash::open(dir.path.string(), kGeom, true, msg), nullptr);
  EXPECT_FALSE(msg.empty());

  const std::string missing_dir = (dir.path / "no" / "such" / "x.img").string();
  EXPECT_EQ(FileFlash::open(missing_dir, kGeom, true, msg), nullptr);
  EXPECT_NE(msg.find("cannot create"), std::string::npos) << msg;

  if (::geteuid() != 0) {  // root reads anything
    const std::string locked = (dir.path / "locked.img").string();
    {
      std::string m;
      ASSERT_NE(FileFlash::open(locked, kGeom, true, m), nullptr);
    }
    ::chmod(locked.c_str(), 0);
    EXPECT_EQ(FileFlash::open(locked, kGeom, false, msg), nullptr);
    EXPECT_NE(msg.find("Permission denied"), std::string::npos) << msg;
  }
}

TEST(MtdFlash, ARegularFileIsNotAnMtdDevice) {
  TempDir dir;
  const std::string path = (dir.path / "fake-mtd").string();
  std::ofstream(path) << "x";
  std::string msg;
  EXPECT_EQ(platform::flash::MtdFlash::open(path, msg), nullptr);
  EXPECT_NE(msg.find("is not an MTD device"), std::string::npos) << msg;
  EXPECT_EQ(platform::flash::MtdFlash::open((dir.path / "none").string(), msg), nullptr);
  EXPECT_NE(msg.find("cannot open MTD device"), std::string::npos) << msg;
}
