// The A/B record store under power cuts at every program and erase operation of a save,
// torn page programs at every byte with partially cleared bits, erases stopped part way,
// bit flips, foreign contents and sequence-number wrap-around.
#include <gtest/gtest.h>

#include <cstdint>
#include <iostream>
#include <random>
#include <vector>

#include "tagtruth/core/storage/flash_record_store.hpp"
#include "tagtruth/platform/flash/ram_flash.hpp"

using namespace tagtruth;
using core::FlashRecordStore;
using core::RecordInfo;
using core::RecordStoreLayout;
using core::StoreStatus;
using platform::flash::PowerCut;
using platform::flash::RamFlash;

namespace {

using Bytes = std::vector<std::uint8_t>;

Bytes randomPayload(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  Bytes b(n);
  for (auto& x : b) x = static_cast<std::uint8_t>(rng());
  return b;
}

// Records the program/erase operations a save performs, to iterate cut points over them.
struct Op {
  bool erase = false;
  std::size_t bytes = 0;  // program: request length; erase: sector size
};

class LoggingFlash final : public hal::FlashDevice {
 public:
  explicit LoggingFlash(hal::FlashDevice& inner) : inner_(inner) {}
  hal::FlashGeometry geometry() const override { return inner_.geometry(); }
  hal::Status read(std::uint32_t a, std::span<std::uint8_t> o) override {
    return inner_.read(a, o);
  }
  hal::Status program(std::uint32_t a, std::span<const std::uint8_t> d) override {
    ops.push_back({false, d.size()});
    return inner_.program(a, d);
  }
  hal::Status erase(std::uint32_t s) override {
    ops.push_back({true, inner_.geometry().sector_size});
    return inner_.erase(s);
  }
  std::vector<Op> ops;

 private:
  hal::FlashDevice& inner_;
};

struct Loaded {
  StoreStatus status;
  Bytes payload;
  RecordInfo info;
};

Loaded loadFrom(hal::FlashDevice& flash, RecordStoreLayout layout) {
  FlashRecordStore store(flash, layout);
  Loaded l;
  Bytes buf(4096);
  l.status = store.load(buf, l.info);
  if (l.status == StoreStatus::kOk)
    l.payload.assign(buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(l.info.length));
  return l;
}

struct Scenario {
  const char* name;
  hal::FlashGeometry geometry;
  RecordStoreLayout layout;
  int prior_saves;  // 0: empty store, 1: one valid slot, 2: both slots valid
  std::size_t new_length;
};

// Runs one save with the power cut described by `cut`, then reboots and checks the
// invariant. Returns false (with a gtest failure) when it breaks.
void checkCut(const Scenario& sc, const Bytes& image, const Bytes& old_payload,
              const Bytes& new_payload, std::size_t commit_op, const PowerCut& cut,
              std::uint32_t old_sequence) {
  RamFlash flash(sc.geometry);
  flash.bytes() = image;
  flash.armPowerCut(cut);
  {
    FlashRecordStore store(flash, sc.layout);
    const StoreStatus s = store.save(new_payload);
    ASSERT_NE(s, StoreStatus::kOk) << "the save survived a power cut at op " << cut.at_operation;
  }
  flash.restorePower();
  const Loaded l = loadFrom(flash, sc.layout);
  const bool before_commit = cut.at_operation < commit_op;
  const std::string where =
      std::string(sc.name) + ": cut at op " + std::to_string(cut.at_operation) + " after " +
      std::to_string(cut.bytes_done) + " bytes, partial bits " + std::to_string(cut.partial_bits);
  if (sc.prior_saves == 0) {
    // Nothing to lose: either still empty or (only if the commit landed) the new record.
    if (l.status == StoreStatus::kOk) {
      ASSERT_FALSE(before_commit) << where;
      ASSERT_EQ(l.payload, new_payload) << where;
    } else {
      ASSERT_EQ(l.status, StoreStatus::kEmpty) << where;
    }
  } else {
    ASSERT_EQ(l.status, StoreStatus::kOk) << "old record lost, " << where;
    if (before_commit) {
      ASSERT_EQ(l.payload, old_payload) << where;
      ASSERT_EQ(l.info.sequence, old_sequence) << where;
    } else {
      ASSERT_TRUE(l.payload == old_payload || l.payload == new_payload) << where;
      if (l.payload == new_payload) {
        ASSERT_EQ(l.info.sequence, old_sequence + 1) << where;
      }
    }
  }
  // And the store recovers: the next save goes through and becomes the record.
  const Bytes again = randomPayload(new_payload.size() / 2 + 1, 99);
  FlashRecordStore store(flash, sc.layout);
  ASSERT_EQ(store.save(again), StoreStatus::kOk) << where << ": " << store.lastError();
  const Loaded after = loadFrom(flash, sc.layout);
  ASSERT_EQ(after.status, StoreStatus::kOk) << where;
  ASSERT_EQ(after.payload, again) << where;
}

std::size_t runScenario(const Scenario& sc) {
  // Prior state.
  RamFlash base(sc.geometry);
  Bytes old_payload;
  std::uint32_t old_sequence = 0;
  for (int i = 0; i < sc.prior_saves; ++i) {
    FlashRecordStore store(base, sc.layout);
    old_payload =
        randomPayload(200 + 37 * static_cast<std::size_t>(i), 10u + static_cast<unsigned>(i));
    RecordInfo info;
    EXPECT_EQ(store.save(old_payload, &info), StoreStatus::kOk);
    old_sequence = info.sequence;
  }
  const Bytes image = base.bytes();
  const Bytes new_payload = randomPayload(sc.new_length, 1234);

  // A clean save, logged, gives the operations to cut.
  std::vector<Op> ops;
  {
    RamFlash probe(sc.geometry);
    probe.bytes() = image;
    LoggingFlash logging(probe);
    FlashRecordStore store(logging, sc.layout);
    EXPECT_EQ(store.save(new_payload), StoreStatus::kOk);
    ops = logging.ops;
  }
  EXPECT_FALSE(ops.empty());
  const std::size_t commit_op = ops.size() - 1;  // the header program is the last operation
  EXPECT_FALSE(ops[commit_op].erase);

  std::size_t cuts = 0;
  const std::uint8_t partials[] = {0x00, 0x0F, 0xF0, 0x5A, 0xFF};
  for (std::size_t k = 0; k < ops.size(); ++k) {
    if (ops[k].erase) {
      // Erase stopped after every 16 bytes (part 0xFF, part old), including "not at all".
      for (std::size_t done = 0; done < ops[k].bytes; done += 16) {
        checkCut(sc, image, old_payload, new_payload, commit_op, {k, done, 0}, old_sequence);
        ++cuts;
        if (::testing::Test::HasFatalFailure()) return cuts;
      }
    } else {
      // Torn program at every byte, the next byte with some of its bits cleared.
      for (std::size_t done = 0; done <= ops[k].bytes; ++done) {
        for (std::uint8_t partial : partials) {
          if (done == ops[k].bytes && partial != 0) continue;
          checkCut(sc, image, old_payload, new_payload, commit_op, {k, done, partial},
                   old_sequence);
          ++cuts;
          if (::testing::Test::HasFatalFailure()) return cuts;
        }
      }
    }
  }
  std::cout << "[ cut points ] " << sc.name << ": " << ops.size() << " operations, " << cuts
            << " cut points\n";
  return cuts;
}

constexpr hal::FlashGeometry kSmall{1024, 64, 4};

}  // namespace

TEST(RecordStorePowerCut, EveryOperationEveryByteOneValidSlot) {
  const std::size_t cuts = runScenario({"one valid slot", kSmall, {0, 1}, 1, 300});
  ::testing::Test::RecordProperty("cut_points", static_cast<int>(cuts));
  EXPECT_GT(cuts, 1000u);
}

TEST(RecordStorePowerCut, EveryOperationEveryByteBothSlotsValid) {
  const std::size_t cuts = runScenario({"both slots valid", kSmall, {0, 1}, 2, 500});
  ::testing::Test::RecordProperty("cut_points", static_cast<int>(cuts));
  EXPECT_GT(cuts, 1000u);
}

TEST(RecordStorePowerCut, EveryOperationEmptyStore) {
  const std::size_t cuts = runScenario({"empty store", kSmall, {0, 1}, 0, 150});
  EXPECT_GT(cuts, 300u);
}

TEST(RecordStorePowerCut, MultiSectorSlots) {
  // 512-byte sectors, two per slot, starting at sector 1: a 700-byte payload spans both
  // sectors of the slot, so the cut also lands between the two erases.
  const std::size_t cuts = runScenario({"two sectors per slot", {512, 64, 6}, {1, 2}, 2, 700});
  EXPECT_GT(cuts, 1000u);
}

TEST(RecordStore, SaveLoadAlternatesSlotsAndKeepsTheNewest) {
  RamFlash flash(kSmall);
  FlashRecordStore store(flash);
  ASSERT_EQ(store.checkGeometry(), StoreStatus::kOk);
  EXPECT_EQ(store.capacity(), 1024u - 64u);
  Bytes buf(2048);
  RecordInfo info;
  EXPECT_EQ(store.load(buf, info), StoreStatus::kEmpty);
  EXPECT_NE(std::string(store.lastError()).find("slot A: erased"), std::string::npos);
  for (int i = 0; i < 5; ++i) {
    const Bytes p = randomPayload(100 + static_cast<std::size_t>(i), static_cast<unsigned>(i));
    RecordInfo w;
    ASSERT_EQ(store.save(p, &w), StoreStatus::kOk);
    EXPECT_EQ(w.slot, i % 2);
    EXPECT_EQ(w.sequence, static_cast<std::uint32_t>(i + 1));
    ASSERT_EQ(store.load(buf, info), StoreStatus::kOk);
    EXPECT_EQ(info.slot, i % 2);
    EXPECT_EQ(Bytes(buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(info.length)), p);
  }
  Bytes small(10);
  EXPECT_EQ(store.load(small, info), StoreStatus::kBufferTooSmall);
  EXPECT_EQ(store.save(Bytes(961)), StoreStatus::kTooLarge);
  EXPECT_EQ(store.save(Bytes(960, 0x42)), StoreStatus::kOk);
  EXPECT_EQ(store.save(Bytes{}), StoreStatus::kOk);  // an empty payload is a valid record
  ASSERT_EQ(store.load(buf, info), StoreStatus::kOk);
  EXPECT_EQ(info.length, 0u);
  ASSERT_EQ(store.eraseAll(), StoreStatus::kOk);
  EXPECT_EQ(store.load(buf, info), StoreStatus::kEmpty);
}

TEST(RecordStore, BitFlipInNewestSlotFallsBackToTheOther) {
  RamFlash flash(kSmall);
  FlashRecordStore store(flash);
  const Bytes older = randomPayload(300, 1), newer = randomPayload(300, 2);
  ASSERT_EQ(store.save(older), StoreStatus::kOk);  // slot A
  ASSERT_EQ(store.save(newer), StoreStatus::kOk);  // slot B
  const Bytes pristine = flash.bytes();
  Bytes buf(1024);
  RecordInfo info;
  // Every bit of slot B's header and payload, one at a time.
  int flips = 0;
  for (std::size_t byte = 1024; byte < 1024 + 64 + 300; ++byte) {
    if (byte >= 1024 + 20 && byte < 1024 + 64) continue;  // unused rest of the header page
    for (int bit = 0; bit < 8; ++bit) {
      flash.bytes() = pristine;
      flash.bytes()[byte] ^= static_cast<std::uint8_t>(1u << bit);
      ASSERT_EQ(store.load(buf, info), StoreStatus::kOk) << byte << ":" << bit;
      ASSERT_EQ(info.slot, 0) << byte << ":" << bit;
      ASSERT_EQ(Bytes(buf.begin(), buf.begin() + 300), older);
      ++flips;
    }
  }
  EXPECT_EQ(flips, (20 + 300) * 8);
  // Both slots damaged: nothing valid, and the message says what each slot holds.
  flash.bytes() = pristine;
  flash.bytes()[64 + 5] ^= 1;
  flash.bytes()[1024 + 64 + 5] ^= 1;
  EXPECT_EQ(store.load(buf, info), StoreStatus::kEmpty);
  EXPECT_NE(std::string(store.lastError()).find("corrupt"), std::string::npos);
  // A save then goes to a slot that is not the (still) valid one... none is: slot A.
  ASSERT_EQ(store.save(newer), StoreStatus::kOk);
  ASSERT_EQ(store.load(buf, info), StoreStatus::kOk);
}

TEST(RecordStore, ForeignContentsAreReportedAndNotOverwritten) {
  RamFlash flash(kSmall);
  std::mt19937 rng(5);
  for (auto& b : flash.bytes()) b = static_cast<std::uint8_t>(rng());
  const Bytes foreign = flash.bytes();
  FlashRecordStore store(flash);
  Bytes buf(1024);
  RecordInfo info;
  EXPECT_EQ(store.load(buf, info), StoreStatus::kEmpty);
  EXPECT_NE(std::string(store.lastError()).find("foreign"), std::string::npos);
  EXPECT_EQ(store.save(randomPayload(10, 1)), StoreStatus::kForeignContents);
  EXPECT_EQ(flash.bytes(), foreign);  // untouched
  ASSERT_EQ(store.eraseAll(), StoreStatus::kOk);
  EXPECT_EQ(store.save(randomPayload(10, 1)), StoreStatus::kOk);
}

TEST(RecordStore, BadGeometryIsRefused) {
  RamFlash tiny_pages({1024, 16, 4});  // page smaller than the header
  EXPECT_EQ(FlashRecordStore(tiny_pages).checkGeometry(), StoreStatus::kBadGeometry);
  RamFlash one_sector({1024, 64, 1});
  FlashRecordStore s1(one_sector);
  EXPECT_EQ(s1.checkGeometry(), StoreStatus::kBadGeometry);
  EXPECT_EQ(s1.save(Bytes(4)), StoreStatus::kBadGeometry);
  RamFlash ok({1024, 64, 4});
  EXPECT_EQ(FlashRecordStore(ok, {3, 1}).checkGeometry(), StoreStatus::kBadGeometry);
  EXPECT_EQ(FlashRecordStore(ok, {2, 1}).checkGeometry(), StoreStatus::kOk);
}

TEST(RecordStore, DeviceErrorsAreReportedWithTheDeviceMessage) {
  RamFlash flash(kSmall);
  FlashRecordStore store(flash);
  ASSERT_EQ(store.save(randomPayload(50, 1)), StoreStatus::kOk);
  flash.armPowerCut({flash.operationCount(), 0, 0});
  EXPECT_EQ(store.save(randomPayload(50, 2)), StoreStatus::kIoError);
  EXPECT_NE(std::string(store.lastError()).find("power lost"), std::string::npos);
  Bytes buf(1024);
  RecordInfo info;
  EXPECT_EQ(store.load(buf, info), StoreStatus::kIoError);  // still off
  flash.restorePower();
  EXPECT_EQ(store.load(buf, info), StoreStatus::kOk);
}

TEST(SequenceNumber, SerialNumberArithmeticAcrossTheWrap) {
  EXPECT_TRUE(core::sequenceNewer(2, 1));
  EXPECT_FALSE(core::sequenceNewer(1, 2));
  EXPECT_FALSE(core::sequenceNewer(7, 7));
  EXPECT_TRUE(core::sequenceNewer(0, UINT32_MAX));
  EXPECT_TRUE(core::sequenceNewer(5, UINT32_MAX - 5));
  EXPECT_FALSE(core::sequenceNewer(UINT32_MAX, 0));
}

TEST(RecordStorePowerCut, RepeatedSavesWithCutsWrapTheSequenceNumber) {
  RamFlash flash(kSmall);
  const std::uint32_t start = UINT32_MAX - 4;
  std::mt19937 rng(11);
  Bytes latest;
  std::uint32_t latest_seq = 0;
  bool saw_max = false, saw_zero = false;
  for (int round = 0; round < 12; ++round) {
    // A good save...
    {
      FlashRecordStore store(flash, {}, start);
      latest =
          randomPayload(100 + static_cast<std::size_t>(round) * 7, static_cast<unsigned>(round));
      RecordInfo w;
      ASSERT_EQ(store.save(latest, &w), StoreStatus::kOk) << round;
      if (round > 0) {
        EXPECT_EQ(w.sequence, static_cast<std::uint32_t>(latest_seq + 1u)) << round;
      } else {
        EXPECT_EQ(w.sequence, start);
      }
      latest_seq = w.sequence;
    }
    // ... then one cut part way through the next one, at a random operation and byte.
    {
      const std::uint64_t op = flash.operationCount() + rng() % 8;
      flash.armPowerCut({op, rng() % 64, static_cast<std::uint8_t>(rng())});
      FlashRecordStore store(flash, {}, start);
      const StoreStatus s = store.save(randomPayload(333, 1000u + static_cast<unsigned>(round)));
      flash.disarm();
      flash.restorePower();
      if (s == StoreStatus::kOk) {  // the cut fell after the save's last operation
        RecordInfo info;
        Bytes buf(1024);
        ASSERT_EQ(store.load(buf, info), StoreStatus::kOk);
        latest.assign(buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(info.length));
        latest_seq = info.sequence;
      }
    }
    const Loaded l = loadFrom(flash, {});
    ASSERT_EQ(l.status, StoreStatus::kOk) << round;
    // After a cut, the record is the last good one or (cut during the commit) the new one.
    if (l.info.sequence == latest_seq) {
      EXPECT_EQ(l.payload, latest) << round;
    } else {
      ASSERT_EQ(l.info.sequence, static_cast<std::uint32_t>(latest_seq + 1u)) << round;
      latest = l.payload;
      latest_seq = l.info.sequence;
    }
    saw_max = saw_max || l.info.sequence == UINT32_MAX;
    saw_zero = saw_zero || l.info.sequence == 0;
  }
  // The loaded record went through UINT32_MAX and on through 0: newest still won.
  EXPECT_TRUE(saw_max);
  EXPECT_TRUE(saw_zero);
  EXPECT_LT(latest_seq, start);
}
