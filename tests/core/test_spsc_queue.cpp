#include <gtest/gtest.h>

#include <cstdint>
#include <thread>

#include "tagtruth/core/realtime/spsc_queue.hpp"

namespace tagtruth::core {
namespace {

TEST(SpscQueue, HoldsExactlyItsCapacityInOrder) {
  SpscQueue<int, 3> q;
  EXPECT_TRUE(q.empty());
  EXPECT_TRUE(q.push(1));
  EXPECT_TRUE(q.push(2));
  EXPECT_TRUE(q.push(3));
  EXPECT_FALSE(q.push(4)) << "a full queue must refuse, not overwrite";
  EXPECT_EQ(q.size(), 3u);
  int v = 0;
  ASSERT_TRUE(q.pop(v));
  EXPECT_EQ(v, 1);
  EXPECT_TRUE(q.push(4));
  for (int expected : {2, 3, 4}) {
    ASSERT_TRUE(q.pop(v));
    EXPECT_EQ(v, expected);
  }
  EXPECT_FALSE(q.pop(v));
  EXPECT_TRUE(q.empty());
  EXPECT_EQ(q.size(), 0u);
}

TEST(SpscQueue, WrapsAroundManyTimes) {
  SpscQueue<std::uint32_t, 2> q;
  std::uint32_t out = 0;
  for (std::uint32_t i = 0; i < 1000; ++i) {
    ASSERT_TRUE(q.push(i));
    ASSERT_EQ(q.size(), 1u);
    ASSERT_TRUE(q.pop(out));
    ASSERT_EQ(out, i);
  }
}

// Two threads: every value arrives exactly once and in order, under contention (the
// queue is small so both the full and the empty paths are taken constantly).
TEST(SpscQueue, TwoThreadStressDeliversEveryValueInOrder) {
  struct Item {
    std::uint64_t value;
    std::uint64_t check;  // torn or stale slots would break value/check consistency
  };
  SpscQueue<Item, 7> q;
  constexpr std::uint64_t kCount = 200000;
  std::thread producer([&] {
    for (std::uint64_t i = 0; i < kCount;) {
      if (q.push(Item{i, ~i * 0x9E3779B97F4A7C15ull}))
        ++i;
      else
        std::this_thread::yield();
    }
  });
  std::uint64_t expected = 0;
  std::uint64_t bad = 0;
  while (expected < kCount) {
    Item it{};
    if (!q.pop(it)) {
      std::this_thread::yield();
      continue;
    }
    if (it.value != expected || it.check != ~expected * 0x9E3779B97F4A7C15ull) ++bad;
    expected = it.value + 1;
  }
  producer.join();
  EXPECT_EQ(bad, 0u);
  EXPECT_EQ(expected, kCount);
  EXPECT_TRUE(q.empty());
}

}  // namespace
}  // namespace tagtruth::core
