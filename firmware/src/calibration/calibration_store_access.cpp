#include "calibration/calibration_store_access.hpp"

#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>

#include "tagtruth/core/storage/flash_record_store.hpp"

namespace tagtruth::firmware {

namespace {

constexpr const char* kMtdPrefix = kCalibrationMtdPrefix;

// One slot per erase sector is enough for the record on any device we know (erase
// sectors are >= 4 KiB); a slot of two pages at least.
core::RecordStoreLayout layoutFor(const hal::FlashGeometry& g) {
  core::RecordStoreLayout layout;
  const std::uint64_t need = core::kMaxCalibrationPayloadBytes + g.page_size;
  layout.sectors_per_slot =
      g.sector_size == 0 ? 1
                         : static_cast<std::uint32_t>((need + g.sector_size - 1) / g.sector_size);
  return layout;
}

}  // namespace

std::string calibrationTimeText(std::int64_t unix_s) {
  const auto t = static_cast<std::time_t>(unix_s);
  std::tm tm{};
  std::array<char, 32> buf{};
  if (gmtime_r(&t, &tm) == nullptr ||
      std::strftime(buf.data(), buf.size(), "%Y-%m-%d %H:%M:%S UTC", &tm) == 0)
    return std::to_string(unix_s);
  return buf.data();
}

StoreReadResult readCalibrationRecord(const std::string& store_path,
                                      core::CalibrationRecord& record, std::string& message,
                                      std::uint64_t* sequence) {
  // A missing image file is an empty store, not an error (nothing calibrated yet).
  struct stat st {};
  if (store_path.rfind(kMtdPrefix, 0) != 0 && ::stat(store_path.c_str(), &st) != 0 &&
      errno == ENOENT) {
    message = "no calibration store at '" + store_path + "' (not calibrated yet)";
    return StoreReadResult::kEmpty;
  }
  std::unique_ptr<hal::FlashDevice> flash = openCalibrationFlash(store_path, false, message);
  if (!flash) return StoreReadResult::kError;
  core::FlashRecordStore store(*flash, layoutFor(flash->geometry()));
  if (store.checkGeometry() != core::StoreStatus::kOk) {
    message = "calibration store '" + store_path + "': flash too small for two record slots";
    return StoreReadResult::kError;
  }
  std::array<std::uint8_t, core::kMaxCalibrationPayloadBytes> buf{};
  core::RecordInfo info;
  const core::StoreStatus s = store.load(buf, info);
  if (s == core::StoreStatus::kEmpty) {
    const std::string why = store.lastError();
    const bool foreign = store.inspect(0).state == core::SlotState::kForeign &&
                         store.inspect(1).state == core::SlotState::kForeign;
    message = "calibration store '" + store_path + "' holds " +
              (foreign ? "foreign data, not a tagtruth calibration store (" + why + ")" : why);
    return foreign ? StoreReadResult::kError : StoreReadResult::kEmpty;
  }
  if (s != core::StoreStatus::kOk) {
    message = "calibration store '" + store_path + "': " + core::storeStatusName(s) + ": " +
              store.lastError();
    return StoreReadResult::kError;
  }
  core::RecordCodecStatus c =
      core::decodeCalibrationRecord(std::span<const std::uint8_t>(buf.data(), info.length), record);
  if (c != core::RecordCodecStatus::kOk) {
    // The newest record does not decode (a newer tool's format?): fall back to the
    // other slot when it holds a record we can read, and say so.
    const int other = 1 - info.slot;
    core::RecordInfo older;
    if (store.loadSlot(other, buf, older) == core::StoreStatus::kOk &&
        core::decodeCalibrationRecord(std::span<const std::uint8_t>(buf.data(), older.length),
                                      record) == core::RecordCodecStatus::kOk) {
      message = "calibration store '" + store_path + "': newest record (sequence " +
                std::to_string(info.sequence) + ") unreadable (" + core::recordCodecStatusName(c) +
                "), using the previous one, sequence " + std::to_string(older.sequence);
      if (sequence != nullptr) *sequence = older.sequence;
      return StoreReadResult::kOk;
    }
    message = "calibration store '" + store_path + "': record sequence " +
              std::to_string(info.sequence) + ": " + core::recordCodecStatusName(c);
    return StoreReadResult::kError;
  }
  if (sequence != nullptr) *sequence = info.sequence;
  message = std::string("record ") + (info.slot == 0 ? "A" : "B") + " sequence " +
            std::to_string(info.sequence) + ", calibrated " +
            calibrationTimeText(record.time_unix_s) +
            (record.camera.length() > 0 ? std::string(" with ") + record.camera.c_str() : "");
  // The other slot is ours but damaged (a save cut short, a bit flip): it may have been
  // the newer record. The load above falls back to this one; say so instead of silently.
  const int other = 1 - info.slot;
  if (store.inspect(other).state == core::SlotState::kCorrupt)
    message += std::string("; note: record ") + (other == 0 ? "A" : "B") +
               " is corrupt (an interrupted save or a damaged store) and was skipped: if it "
               "held a newer calibration, that one is lost";
  return StoreReadResult::kOk;
}

bool writeCalibrationRecord(const std::string& store_path, const core::CalibrationRecord& record,
                            std::string& message) {
  std::array<std::uint8_t, core::kMaxCalibrationPayloadBytes> buf{};
  std::size_t n = 0;
  const core::RecordCodecStatus c = core::encodeCalibrationRecord(record, buf, n);
  if (c != core::RecordCodecStatus::kOk) {
    message =
        std::string("cannot encode the calibration record: ") + core::recordCodecStatusName(c);
    return false;
  }
  std::unique_ptr<hal::FlashDevice> flash = openCalibrationFlash(store_path, true, message);
  if (!flash) return false;
  core::FlashRecordStore store(*flash, layoutFor(flash->geometry()));
  core::RecordInfo info;
  const core::StoreStatus s = store.save(std::span<const std::uint8_t>(buf.data(), n), &info);
  if (s != core::StoreStatus::kOk) {
    message = "cannot save to calibration store '" + store_path + "': " + core::storeStatusName(s) +
              ": " + store.lastError();
    return false;
  }
  message = "saved to '" + store_path + "' as record " + (info.slot == 0 ? "A" : "B") +
            ", sequence " + std::to_string(info.sequence);
  return true;
}

namespace {

// An image file of the wrong size (not a store of this geometry, or cut short) is
// replaced by a blank one: written under another name, then renamed over it.
bool reinitialiseImage(const std::string& store_path, std::string& message) {
  const std::string fresh = store_path + ".new";
  ::unlink(fresh.c_str());
  std::unique_ptr<hal::FlashDevice> blank = openCalibrationFlash(fresh, true, message);
  if (!blank) return false;
  blank.reset();
  if (::rename(fresh.c_str(), store_path.c_str()) != 0) {
    message = "cannot replace '" + store_path + "': " + std::strerror(errno);
    ::unlink(fresh.c_str());
    return false;
  }
  return true;
}

}  // namespace

bool eraseCalibrationStore(const std::string& store_path, std::string& message) {
  struct stat st {};
  const bool wrong_size_file = store_path.rfind(kMtdPrefix, 0) != 0 &&
                               ::stat(store_path.c_str(), &st) == 0 && S_ISREG(st.st_mode) &&
                               static_cast<std::uint64_t>(st.st_size) != calibrationImageBytes();
  if (wrong_size_file) {
    if (!reinitialiseImage(store_path, message)) return false;
    message = "'" + store_path + "' had " + std::to_string(st.st_size) +
              " bytes, not a store of this geometry: replaced by a blank store of " +
              std::to_string(calibrationImageBytes()) + " bytes";
    return true;
  }
  std::unique_ptr<hal::FlashDevice> flash = openCalibrationFlash(store_path, false, message);
  if (!flash) return false;
  core::FlashRecordStore store(*flash, layoutFor(flash->geometry()));
  const core::StoreStatus s = store.eraseAll();
  if (s != core::StoreStatus::kOk) {
    message = "cannot erase calibration store '" + store_path + "': " + store.lastError();
    return false;
  }
  message = "erased both slots of '" + store_path + "'";
  return true;
}

StoredCalibration toStoredCalibration(const core::CalibrationRecord& record) {
  StoredCalibration s;
  s.R_IC = record.R_IC;
  s.has_intrinsics = record.has_intrinsics;
  s.intrinsics = record.intrinsics;
  s.rms_deg = record.rms_deg;
  s.time_unix_s = record.time_unix_s;
  s.camera = record.camera.c_str();
  s.intrinsics_source = record.intrinsics_source.c_str();
  if (record.has_pivot) s.pivot = record.pivot;
  return s;
}

std::optional<StoredCalibration> loadStoredCalibration(const std::string& store_path,
                                                       std::string& message) {
  core::CalibrationRecord record;
  std::uint64_t sequence = 0;
  if (readCalibrationRecord(store_path, record, message, &sequence) != StoreReadResult::kOk)
    return std::nullopt;
  if (!record.has_extrinsics) {
    message = "calibration store '" + store_path +
              "' holds camera intrinsics only (no R_IC yet: run tagtruth calibrate)";
    return std::nullopt;
  }
  char rms[32];
  std::snprintf(rms, sizeof(rms), ", RMS residual %.3f deg", record.rms_deg);
  message += rms;
  StoredCalibration stored = toStoredCalibration(record);
  stored.sequence = sequence;
  return stored;
}

}  // namespace tagtruth::firmware
