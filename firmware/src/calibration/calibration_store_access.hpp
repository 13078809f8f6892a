// Access to the stored extrinsic calibration for the rest of the firmware (`run`, `replay`):
// opens the flash-style store named by `[calibration] store`, takes its newest valid record
// and hands back what the pipeline needs. The store itself is core/flash_record_store.hpp on
// a platform/flash backend; the record format is core/calibration_record.hpp.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/storage/calibration_record.hpp"
#include "tagtruth/hal/flash.hpp"

namespace tagtruth::firmware {

// Default `[calibration] store`: an image file in the working directory.
inline constexpr const char* kDefaultCalibrationStore = "tagtruth-calibration.img";

struct StoredCalibration {
  core::Mat3 R_IC = core::Mat3::Identity();  // camera frame C -> inertial frame I
  bool has_intrinsics = false;
  core::CameraIntrinsics intrinsics;
  double rms_deg = 0.0;           // RMS placement residual of the calibration
  std::int64_t time_unix_s = 0;   // when it was calibrated (wall clock)
  std::string camera;             // camera identity (source string / device name)
  std::uint64_t sequence = 0;     // the record's sequence number in the store
  std::string intrinsics_source;  // where the record's intrinsics came from
  // The air bearing's pivot a run learnt with this calibration (stored_pivot.hpp).
  std::optional<core::RecordPivot> pivot;
};

// A record's time as "YYYY-MM-DD HH:MM:SS UTC" (the number itself when out of range).
[[nodiscard]] std::string calibrationTimeText(std::int64_t unix_s);

// The newest valid calibration with an R_IC, or nullopt with `message` saying why
// (no store file, empty store, intrinsics only, corrupt or foreign store, I/O error).
// On success `message` says where the calibration came from (slot, sequence, time).
[[nodiscard]] std::optional<StoredCalibration> loadStoredCalibration(const std::string& store_path,
                                                                     std::string& message);

// --- Lower-level access, used by `calibrate` and `calib` -----------------------------

// A store path starting with this names a Linux MTD partition ("mtd:/dev/mtdN").
inline constexpr const char* kCalibrationMtdPrefix = "mtd:";

// Opens the flash device behind a store path: "mtd:/dev/mtdN" is a Linux MTD partition,
// anything else an image file (created 0xFF-filled when create is true and it is missing).
// nullptr with `message` on failure. Defined by the composition root
// (app/system_flash.cpp), the one place that knows the flash drivers.
[[nodiscard]] std::unique_ptr<hal::FlashDevice> openCalibrationFlash(const std::string& store_path,
                                                                     bool create,
                                                                     std::string& message);
// The size in bytes of a store image file (what openCalibrationFlash creates); also
// defined by the composition root.
[[nodiscard]] std::uint64_t calibrationImageBytes();

enum class StoreReadResult { kOk, kEmpty, kError };

// Reads the newest valid record. kEmpty: the store holds no valid record (message says
// what the slots hold); kError: I/O error, foreign or undecodable contents.
[[nodiscard]] StoreReadResult readCalibrationRecord(const std::string& store_path,
                                                    core::CalibrationRecord& record,
                                                    std::string& message,
                                                    std::uint64_t* sequence = nullptr);

// Saves a record (A/B, power-loss safe). false with message on failure; the previous
// record is then still the one loaded.
[[nodiscard]] bool writeCalibrationRecord(const std::string& store_path,
                                          const core::CalibrationRecord& record,
                                          std::string& message);

// Erases both slots. false with message on failure.
[[nodiscard]] bool eraseCalibrationStore(const std::string& store_path, std::string& message);

// The record as StoredCalibration (for `run`).
[[nodiscard]] StoredCalibration toStoredCalibration(const core::CalibrationRecord& record);

}  // namespace tagtruth::firmware
