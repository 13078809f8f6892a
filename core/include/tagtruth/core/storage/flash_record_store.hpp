// A power-loss-safe record store on NOR-style flash (hal/flash.hpp): two slots A and B,
// each one or more erase sectors. The newest valid slot is the record; a save always goes
// to the other slot, so the only valid copy is never touched.
//
// Slot layout: page 0 holds the header, the payload starts at page 1.
//   header (little-endian, 20 bytes):
//     u32 magic "TTCR", u16 store format version, u16 header bytes,
//     u32 sequence (serial-number arithmetic, RFC 1982: wraps safely),
//     u32 payload length, u32 CRC-32 (as zlib's, wire/crc32.hpp) over the first 16 header bytes +
//     the payload.
//
// Save order: erase the target slot (header sector first) -> check it is blank ->
// program the payload page by page -> read it back and compare -> program the header
// (the commit) -> read the slot back and validate. A power cut at any point leaves the
// target slot without a valid header (the header is written last, and its CRC covers the
// payload), so load returns the previous record; once the header is in, the new one.
// A torn header program can leave a half-written header, which the CRC rejects.
//
// No heap: reads stream through a small stack buffer.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "tagtruth/hal/flash.hpp"

namespace tagtruth::core {

inline constexpr std::uint32_t kRecordMagic = 0x52435454u;  // bytes "TTCR"
inline constexpr std::uint16_t kRecordStoreFormatVersion = 1;
inline constexpr std::size_t kRecordHeaderBytes = 20;

struct RecordStoreLayout {
  std::uint32_t first_sector = 0;  // slot A starts here, slot B right after it
  std::uint32_t sectors_per_slot = 1;
};

enum class SlotState {
  kErased,      // header area all 0xFF: nothing committed
  kValid,       // header and CRC check out
  kCorrupt,     // our magic, but a bad header field, length or CRC (torn write, bit flip)
  kForeign,     // neither erased nor our magic: not a tagtruth store, or a torn erase
  kUnreadable,  // the device returned an error
};

[[nodiscard]] const char* slotStateName(SlotState s);

struct SlotInfo {
  SlotState state = SlotState::kErased;
  std::uint32_t sequence = 0;  // valid when state == kValid
  std::uint32_t length = 0;    // payload bytes, valid when state == kValid
};

enum class StoreStatus {
  kOk,
  kEmpty,            // no valid record (load)
  kBadGeometry,      // the device is too small or its pages do not fit the layout
  kTooLarge,         // payload larger than a slot can hold
  kBufferTooSmall,   // load: caller's buffer shorter than the record
  kIoError,          // the device failed (see lastError())
  kVerifyFailed,     // read-back after programming did not match
  kForeignContents,  // every slot holds foreign data: refuse to overwrite it
};

[[nodiscard]] const char* storeStatusName(StoreStatus s);

struct RecordInfo {
  int slot = -1;  // 0 = A, 1 = B
  std::uint32_t sequence = 0;
  std::size_t length = 0;
};

// True when sequence a is newer than b (RFC 1982 serial-number arithmetic, 32 bits).
[[nodiscard]] constexpr bool sequenceNewer(std::uint32_t a, std::uint32_t b) {
  return a != b && static_cast<std::uint32_t>(a - b) < 0x80000000u;
}

class FlashRecordStore {
 public:
  static constexpr int kSlotCount = 2;

  // first_sequence: the sequence number of the first record written to an empty store.
  FlashRecordStore(hal::FlashDevice& flash, RecordStoreLayout layout = {},
                   std::uint32_t first_sequence = 1);

  // kOk when the device can hold both slots with room for a header page and payload.
  [[nodiscard]] StoreStatus checkGeometry() const;
  // Largest payload a slot holds, in bytes (0 when the geometry is unusable).
  [[nodiscard]] std::size_t capacity() const;

  [[nodiscard]] SlotInfo inspect(int slot);
  // Reads the newest valid record into out.
  [[nodiscard]] StoreStatus load(std::span<std::uint8_t> out, RecordInfo& info);
  // Reads one slot's record (when it is valid) into out: lets a caller fall back to the
  // older slot when the newest one's payload does not decode.
  [[nodiscard]] StoreStatus loadSlot(int slot, std::span<std::uint8_t> out, RecordInfo& info);
  // Writes payload as the new newest record (see the save order above).
  [[nodiscard]] StoreStatus save(std::span<const std::uint8_t> payload,
                                 RecordInfo* written = nullptr);
  // Erases both slots.
  [[nodiscard]] StoreStatus eraseAll();

  // What went wrong in the last failing call (static text or the device's message).
  [[nodiscard]] const char* lastError() const { return message_.data(); }

 private:
  [[nodiscard]] std::uint32_t slotAddress(int slot) const;
  [[nodiscard]] std::uint32_t slotBytes() const;
  [[nodiscard]] StoreStatus fail(StoreStatus s, const char* why);
  [[nodiscard]] StoreStatus deviceFail(StoreStatus s, const char* why);

  hal::FlashDevice& flash_;
  RecordStoreLayout layout_;
  std::uint32_t first_sequence_;
  std::array<char, 256> message_{};
};

}  // namespace tagtruth::core
