#include "tagtruth/core/storage/flash_record_store.hpp"

#include <algorithm>
#include <cstdio>
#include <cstring>

#include "tagtruth/core/wire/crc32.hpp"
#include "tagtruth/core/wire/little_endian.hpp"

namespace tagtruth::core {

namespace {

constexpr std::size_t kChunkBytes = 64;  // stack buffer for streaming reads
constexpr std::size_t kCrcCoveredHeaderBytes = 16;

}  // namespace

const char* slotStateName(SlotState s) {
  switch (s) {
    case SlotState::kErased:
      return "erased";
    case SlotState::kValid:
      return "valid";
    case SlotState::kCorrupt:
      return "corrupt (bad CRC or header)";
    case SlotState::kForeign:
      return "foreign data";
    case SlotState::kUnreadable:
      return "unreadable";
  }
  return "unknown";
}

const char* storeStatusName(StoreStatus s) {
  switch (s) {
    case StoreStatus::kOk:
      return "ok";
    case StoreStatus::kEmpty:
      return "no valid record";
    case StoreStatus::kBadGeometry:
      return "flash geometry does not fit the store layout";
    case StoreStatus::kTooLarge:
      return "record too large for a slot";
    case StoreStatus::kBufferTooSmall:
      return "buffer too small for the record";
    case StoreStatus::kIoError:
      return "flash I/O error";
    case StoreStatus::kVerifyFailed:
      return "read-back verification failed";
    case StoreStatus::kForeignContents:
      return "the flash holds foreign data";
  }
  return "unknown";
}

FlashRecordStore::FlashRecordStore(hal::FlashDevice& flash, RecordStoreLayout layout,
                                   std::uint32_t first_sequence)
    : flash_(flash), layout_(layout), first_sequence_(first_sequence) {}

StoreStatus FlashRecordStore::fail(StoreStatus s, const char* why) {
  std::snprintf(message_.data(), message_.size(), "%s", why);
  return s;
}

StoreStatus FlashRecordStore::deviceFail(StoreStatus s, const char* why) {
  const char* dev = flash_.lastError();
  std::snprintf(message_.data(), message_.size(), "%s%s%s", why, dev[0] != '\0' ? ": " : "", dev);
  return s;
}

std::uint32_t FlashRecordStore::slotBytes() const {
  return flash_.geometry().sector_size * layout_.sectors_per_slot;
}

std::uint32_t FlashRecordStore::slotAddress(int slot) const {
  const hal::FlashGeometry g = flash_.geometry();
  return (layout_.first_sector + static_cast<std::uint32_t>(slot) * layout_.sectors_per_slot) *
         g.sector_size;
}

StoreStatus FlashRecordStore::checkGeometry() const {
  const hal::FlashGeometry g = flash_.geometry();
  if (!g.valid() || layout_.sectors_per_slot == 0) return StoreStatus::kBadGeometry;
  if (g.page_size < kRecordHeaderBytes) return StoreStatus::kBadGeometry;
  const std::uint64_t end_sector =
      static_cast<std::uint64_t>(layout_.first_sector) + 2ull * layout_.sectors_per_slot;
  if (end_sector > g.sector_count) return StoreStatus::kBadGeometry;
  if (g.totalBytes() > 0xFFFFFFFFull) return StoreStatus::kBadGeometry;  // 32-bit addresses
  // A slot must hold the header page and at least one payload page.
  if (static_cast<std::uint64_t>(g.sector_size) * layout_.sectors_per_slot < 2ull * g.page_size)
    return StoreStatus::kBadGeometry;
  return StoreStatus::kOk;
}

std::size_t FlashRecordStore::capacity() const {
  if (checkGeometry() != StoreStatus::kOk) return 0;
  return slotBytes() - flash_.geometry().page_size;
}

SlotInfo FlashRecordStore::inspect(int slot) {
  SlotInfo info;
  if (slot < 0 || slot >= kSlotCount || checkGeometry() != StoreStatus::kOk) {
    info.state = SlotState::kUnreadable;
    return info;
  }
  const std::uint32_t base = slotAddress(slot);
  std::uint8_t header[kRecordHeaderBytes];
  if (flash_.read(base, header) != hal::Status::kOk) {
    (void)deviceFail(StoreStatus::kIoError, "reading a slot header");
    info.state = SlotState::kUnreadable;
    return info;
  }
  if (loadLe<std::uint32_t>(header) != kRecordMagic) {
    const bool erased =
        std::all_of(std::begin(header), std::end(header), [](std::uint8_t b) { return b == 0xFF; });
    info.state = erased ? SlotState::kErased : SlotState::kForeign;
    return info;
  }
  const std::uint16_t version = loadLe<std::uint16_t>(header + 4);
  const std::uint16_t header_bytes = loadLe<std::uint16_t>(header + 6);
  const std::uint32_t sequence = loadLe<std::uint32_t>(header + 8);
  const std::uint32_t length = loadLe<std::uint32_t>(header + 12);
  const std::uint32_t stored_crc = loadLe<std::uint32_t>(header + 16);
  if (version != kRecordStoreFormatVersion || header_bytes != kRecordHeaderBytes ||
      length > capacity()) {
    info.state = SlotState::kCorrupt;
    return info;
  }
  std::uint32_t crc = crc32Update(0, {header, kCrcCoveredHeaderBytes});
  const std::uint32_t payload_base = base + flash_.geometry().page_size;
  std::uint8_t chunk[kChunkBytes];
  for (std::uint32_t done = 0; done < length;) {
    const std::uint32_t n = std::min<std::uint32_t>(kChunkBytes, length - done);
    if (flash_.read(payload_base + done, std::span<std::uint8_t>(chunk, n)) != hal::Status::kOk) {
      (void)deviceFail(StoreStatus::kIoError, "reading a slot payload");
      info.state = SlotState::kUnreadable;
      return info;
    }
    crc = crc32Update(crc, {chunk, n});
    done += n;
  }
  if (crc != stored_crc) {
    info.state = SlotState::kCorrupt;
    return info;
  }
  info.state = SlotState::kValid;
  info.sequence = sequence;
  info.length = length;
  return info;
}

StoreStatus FlashRecordStore::loadSlot(int slot, std::span<std::uint8_t> out, RecordInfo& info) {
  if (checkGeometry() != StoreStatus::kOk)
    return fail(StoreStatus::kBadGeometry, storeStatusName(StoreStatus::kBadGeometry));
  const SlotInfo s = inspect(slot);
  if (s.state == SlotState::kUnreadable) return StoreStatus::kIoError;  // message set
  if (s.state != SlotState::kValid) return fail(StoreStatus::kEmpty, slotStateName(s.state));
  if (out.size() < s.length)
    return fail(StoreStatus::kBufferTooSmall, storeStatusName(StoreStatus::kBufferTooSmall));
  const std::uint32_t base = slotAddress(slot);
  std::uint8_t header[kRecordHeaderBytes];
  const std::span<std::uint8_t> payload = out.first(s.length);
  if (flash_.read(base, header) != hal::Status::kOk ||
      flash_.read(base + flash_.geometry().page_size, payload) != hal::Status::kOk)
    return deviceFail(StoreStatus::kIoError, "reading a record");
  // Check the bytes actually handed out, not only the ones inspect() streamed.
  const std::uint32_t crc = crc32Update(crc32Update(0, {header, kCrcCoveredHeaderBytes}), payload);
  if (crc != loadLe<std::uint32_t>(header + 16) || loadLe<std::uint32_t>(header + 8) != s.sequence)
    return fail(StoreStatus::kIoError, "record changed while being read (unstable flash?)");
  info.slot = slot;
  info.sequence = s.sequence;
  info.length = s.length;
  return StoreStatus::kOk;
}

StoreStatus FlashRecordStore::load(std::span<std::uint8_t> out, RecordInfo& info) {
  if (checkGeometry() != StoreStatus::kOk)
    return fail(StoreStatus::kBadGeometry, storeStatusName(StoreStatus::kBadGeometry));
  SlotInfo slots[kSlotCount];
  int newest = -1;
  for (int i = 0; i < kSlotCount; ++i) {
    slots[i] = inspect(i);
    if (slots[i].state == SlotState::kUnreadable) return StoreStatus::kIoError;
    if (slots[i].state != SlotState::kValid) continue;
    if (newest < 0 || sequenceNewer(slots[i].sequence, slots[newest].sequence)) newest = i;
  }
  if (newest < 0) {
    std::snprintf(message_.data(), message_.size(), "no valid record (slot A: %s, slot B: %s)",
                  slotStateName(slots[0].state), slotStateName(slots[1].state));
    return StoreStatus::kEmpty;
  }
  return loadSlot(newest, out, info);
}

StoreStatus FlashRecordStore::save(std::span<const std::uint8_t> payload, RecordInfo* written) {
  if (checkGeometry() != StoreStatus::kOk)
    return fail(StoreStatus::kBadGeometry, storeStatusName(StoreStatus::kBadGeometry));
  if (payload.size() > capacity())
    return fail(StoreStatus::kTooLarge, storeStatusName(StoreStatus::kTooLarge));
  const hal::FlashGeometry g = flash_.geometry();

  // Target: the slot NOT holding the newest valid copy.
  SlotInfo slots[kSlotCount];
  int newest = -1;
  int foreign = 0;
  for (int i = 0; i < kSlotCount; ++i) {
    slots[i] = inspect(i);
    if (slots[i].state == SlotState::kUnreadable) return StoreStatus::kIoError;
    if (slots[i].state == SlotState::kForeign) ++foreign;
    if (slots[i].state != SlotState::kValid) continue;
    if (newest < 0 || sequenceNewer(slots[i].sequence, slots[newest].sequence)) newest = i;
  }
  // A half-finished erase of ours can look foreign in one slot, but never in both (the
  // other slot is then valid or erased).
  if (foreign == kSlotCount)
    return fail(StoreStatus::kForeignContents,
                "every slot holds foreign data: not a tagtruth calibration store (erase it first)");
  const int target = newest < 0 ? 0 : 1 - newest;
  const std::uint32_t sequence =
      newest < 0 ? first_sequence_ : static_cast<std::uint32_t>(slots[newest].sequence + 1u);
  const std::uint32_t base = slotAddress(target);

  // 1. Erase, header sector first: from here on the target slot never validates.
  const std::uint32_t first =
      layout_.first_sector + static_cast<std::uint32_t>(target) * layout_.sectors_per_slot;
  for (std::uint32_t s = 0; s < layout_.sectors_per_slot; ++s)
    if (flash_.erase(first + s) != hal::Status::kOk)
      return deviceFail(StoreStatus::kIoError, "erasing the target slot");

  // 2. Check it is blank: programming ANDs, so leftovers would corrupt the new record.
  std::uint8_t chunk[kChunkBytes];
  const std::uint32_t slot_bytes = slotBytes();
  for (std::uint32_t done = 0; done < slot_bytes;) {
    const std::uint32_t n = std::min<std::uint32_t>(kChunkBytes, slot_bytes - done);
    if (flash_.read(base + done, std::span<std::uint8_t>(chunk, n)) != hal::Status::kOk)
      return deviceFail(StoreStatus::kIoError, "reading back the erased slot");
    for (std::uint32_t i = 0; i < n; ++i)
      if (chunk[i] != 0xFF) return fail(StoreStatus::kVerifyFailed, "the slot did not erase");
    done += n;
  }

  // 3. Payload, page by page (a program never crosses a page).
  const std::uint32_t payload_base = base + g.page_size;
  const auto length = static_cast<std::uint32_t>(payload.size());
  for (std::uint32_t done = 0; done < length;) {
    const std::uint32_t n = std::min<std::uint32_t>(g.page_size, length - done);
    if (flash_.program(payload_base + done, payload.subspan(done, n)) != hal::Status::kOk)
      return deviceFail(StoreStatus::kIoError, "programming the payload");
    done += n;
  }

  // 4. Read back and compare.
  for (std::uint32_t done = 0; done < length;) {
    const std::uint32_t n = std::min<std::uint32_t>(kChunkBytes, length - done);
    if (flash_.read(payload_base + done, std::span<std::uint8_t>(chunk, n)) != hal::Status::kOk)
      return deviceFail(StoreStatus::kIoError, "reading back the payload");
    if (std::memcmp(chunk, payload.data() + done, n) != 0)
      return fail(StoreStatus::kVerifyFailed, "payload read-back differs from what was written");
    done += n;
  }

  // 5. Commit: the header, last.
  std::uint8_t header[kRecordHeaderBytes];
  storeLe<std::uint32_t>(header, kRecordMagic);
  storeLe<std::uint16_t>(header + 4, kRecordStoreFormatVersion);
  storeLe<std::uint16_t>(header + 6, static_cast<std::uint16_t>(kRecordHeaderBytes));
  storeLe<std::uint32_t>(header + 8, sequence);
  storeLe<std::uint32_t>(header + 12, length);
  const std::uint32_t crc = crc32Update(crc32Update(0, {header, kCrcCoveredHeaderBytes}), payload);
  storeLe<std::uint32_t>(header + 16, crc);
  if (flash_.program(base, header) != hal::Status::kOk)
    return deviceFail(StoreStatus::kIoError, "programming the record header");

  // 6. The slot must now validate as the newest record.
  const SlotInfo check = inspect(target);
  if (check.state == SlotState::kUnreadable) return StoreStatus::kIoError;
  if (check.state != SlotState::kValid || check.sequence != sequence || check.length != length)
    return fail(StoreStatus::kVerifyFailed, "the committed record does not validate");
  if (written != nullptr) *written = RecordInfo{target, sequence, length};
  message_[0] = '\0';
  return StoreStatus::kOk;
}

StoreStatus FlashRecordStore::eraseAll() {
  if (checkGeometry() != StoreStatus::kOk)
    return fail(StoreStatus::kBadGeometry, storeStatusName(StoreStatus::kBadGeometry));
  for (std::uint32_t s = 0; s < 2u * layout_.sectors_per_slot; ++s)
    if (flash_.erase(layout_.first_sector + s) != hal::Status::kOk)
      return deviceFail(StoreStatus::kIoError, "erasing the store");
  return StoreStatus::kOk;
}

}  // namespace tagtruth::core
