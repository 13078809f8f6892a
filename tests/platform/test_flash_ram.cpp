// RamFlash: NOR semantics and the faults it injects (they are what the store tests rely on).
#include <gtest/gtest.h>

#include <vector>

#include "tagtruth/platform/flash/ram_flash.hpp"

using namespace tagtruth;
using platform::flash::RamFlash;

TEST(RamFlash, ProgramOnlyClearsBitsAndEraseSetsFF) {
  RamFlash f({256, 32, 2});
  std::vector<std::uint8_t> out(4);
  ASSERT_EQ(f.read(0, out), hal::Status::kOk);
  EXPECT_EQ(out, std::vector<std::uint8_t>(4, 0xFF));
  const std::uint8_t a[] = {0xF0, 0x0F, 0x00, 0xAA};
  ASSERT_EQ(f.program(0, a), hal::Status::kOk);
  const std::uint8_t b[] = {0x3C, 0xFF, 0xFF, 0x55};
  ASSERT_EQ(f.program(0, b), hal::Status::kOk);  // second program ANDs
  ASSERT_EQ(f.read(0, out), hal::Status::kOk);
  EXPECT_EQ(out, (std::vector<std::uint8_t>{0x30, 0x0F, 0x00, 0x00}));
  ASSERT_EQ(f.erase(0), hal::Status::kOk);
  ASSERT_EQ(f.read(0, out), hal::Status::kOk);
  EXPECT_EQ(out, std::vector<std::uint8_t>(4, 0xFF));
  EXPECT_EQ(f.operationCount(), 3u);
}

TEST(RamFlash, RangesAndPageBoundariesAreEnforced) {
  RamFlash f({256, 32, 2});
  std::vector<std::uint8_t> d(8, 0);
  EXPECT_EQ(f.program(28, d), hal::Status::kInvalidArgument);  // crosses 32
  EXPECT_EQ(f.program(24, d), hal::Status::kOk);               // ends exactly at 32
  EXPECT_EQ(f.program(508, d), hal::Status::kInvalidArgument);
  EXPECT_EQ(f.erase(2), hal::Status::kInvalidArgument);
  std::vector<std::uint8_t> out(8);
  EXPECT_EQ(f.read(505, out), hal::Status::kInvalidArgument);
}

TEST(RamFlash, TornProgramWritesAPrefixAndSomeBitsOfTheNextByte) {
  RamFlash f({256, 32, 1});
  f.armPowerCut({0, 2, 0x0F});  // two bytes done, low nibble of the third cleared
  const std::uint8_t d[] = {0x00, 0x00, 0x00, 0x00};
  EXPECT_EQ(f.program(0, d), hal::Status::kDeviceLost);
  EXPECT_FALSE(f.powered());
  std::vector<std::uint8_t> out(4);
  EXPECT_EQ(f.read(0, out), hal::Status::kDeviceLost);
  EXPECT_EQ(f.erase(0), hal::Status::kDeviceLost);  // nothing works until power returns
  f.restorePower();
  ASSERT_EQ(f.read(0, out), hal::Status::kOk);
  EXPECT_EQ(out, (std::vector<std::uint8_t>{0x00, 0x00, 0xF0, 0xFF}));
}

TEST(RamFlash, EraseStoppedHalfWayLeavesOldContentsBehind) {
  RamFlash f({64, 32, 1});
  for (auto& b : f.bytes()) b = 0x11;
  f.armPowerCut({0, 20, 0});
  EXPECT_EQ(f.erase(0), hal::Status::kDeviceLost);
  f.restorePower();
  for (std::size_t i = 0; i < 64; ++i) EXPECT_EQ(f.bytes()[i], i < 20 ? 0xFF : 0x11) << i;
}
