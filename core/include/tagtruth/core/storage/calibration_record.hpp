// The calibration record: what `tagtruth calibrate` stores in the flash-style store
// (flash_record_store.hpp) and `run` loads. The payload is versioned and serialised
// field by field in little-endian order (never a struct memcpy), so a record written on
// the x86 host reads back on the ARM board and a future format can still read old ones.
//
// Payload version 1:
//   u16 payload_version, u16 flags (bit 0: has extrinsics, bit 1: has intrinsics)
//   f64[9] R_IC row-major
//   i32 width, i32 height, f64 fx fy cx cy, f64[5] distortion k1 k2 p1 p2 k3
//   f64 rms_deg, i64 time_unix_s
//   u8 placement_count, then per placement: f64 roll pitch yaw (deg, the entered plate
//     attitude in I), f64 residual_deg, f64 loo_residual_deg, u16 frames, u16 tags
//   u8 camera length + bytes, u8 tool_version length + bytes, u8 intrinsics_source
//     length + bytes
// Payload version 2: version 1's fields (flags bit 2: has pivot), then, with the pivot:
//   f64[3] p_B, f64[3] p_C (metres), f64[21] the covariance of [p_B; p_C] (m^2, its upper
//   triangle row by row), i64 learnt_unix_s, u16 frames (in its fit)
// A record without a pivot is written as version 1, so that an older tool still reads it.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "tagtruth/core/geometry/camera_model.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/vision/tag_pose.hpp"

namespace tagtruth::core {

inline constexpr std::uint16_t kCalibrationPayloadVersion = 2;  // the newest this tool reads
inline constexpr std::size_t kMaxRecordPlacements = 16;
inline constexpr std::size_t kRecordTextCapacity = 96;  // bytes, including the NUL
// Upper bound of an encoded payload (fits one 4 KiB sector with room to spare; the
// fullest record, 16 placements, three full texts and a pivot, takes 1391 bytes).
inline constexpr std::size_t kMaxCalibrationPayloadBytes = 2048;

// A fixed-capacity, NUL-terminated string (no heap in core).
struct RecordText {
  std::array<char, kRecordTextCapacity> chars{};

  // Copies at most capacity-1 bytes; returns false when it had to truncate.
  bool assign(const char* text);
  [[nodiscard]] const char* c_str() const { return chars.data(); }
  [[nodiscard]] std::size_t length() const;
};

struct RecordPlacement {
  Euler321 plate_attitude_deg;  // the entered R_IP as 3-2-1 angles, degrees
  double residual_deg = 0.0;
  double loo_residual_deg = 0.0;  // leave-one-out residual
  std::uint16_t frames = 0;       // frames averaged
  std::uint16_t tags = 0;         // plate tags seen (mean over the frames, rounded)
};

// The air bearing's pivot a run learnt with this calibration (core/pivot_estimator.hpp),
// so that the next start holds it from its first frame.
struct RecordPivot {
  Vec3 p_B = Vec3::Zero();                      // in B, metres
  Vec3 p_C = Vec3::Zero();                      // in C, metres
  PoseCovariance cov = PoseCovariance::Zero();  // of [p_B; p_C], m^2
  std::int64_t learnt_unix_s = 0;               // when the run that learnt it ended
  std::uint16_t frames = 0;                     // frames in its fit
};

struct CalibrationRecord {
  bool has_extrinsics = false;  // false: the record holds imported intrinsics only
  Mat3 R_IC = Mat3::Identity();
  bool has_intrinsics = false;
  CameraIntrinsics intrinsics;
  double rms_deg = 0.0;
  std::int64_t time_unix_s = 0;
  std::array<RecordPlacement, kMaxRecordPlacements> placements{};
  std::size_t placement_count = 0;
  RecordText camera;             // camera identity: source string / device name
  RecordText tool_version;       // tagtruth version that wrote the record
  RecordText intrinsics_source;  // config, or the imported file's path
  bool has_pivot = false;
  RecordPivot pivot;
};

enum class RecordCodecStatus {
  kOk,
  kBufferTooSmall,
  kTruncated,           // payload ends before its fields do
  kUnsupportedVersion,  // written by a newer tool
  kBadValue,            // non-finite number, R_IC not a rotation, bad counts, a pivot
                        // covariance that is not one
};

[[nodiscard]] const char* recordCodecStatusName(RecordCodecStatus s);

// Serialises into out; `written` is the payload length.
[[nodiscard]] RecordCodecStatus encodeCalibrationRecord(const CalibrationRecord& record,
                                                        std::span<std::uint8_t> out,
                                                        std::size_t& written);

// Parses and validates a payload. On failure `record` is unspecified.
[[nodiscard]] RecordCodecStatus decodeCalibrationRecord(std::span<const std::uint8_t> payload,
                                                        CalibrationRecord& record);

}  // namespace tagtruth::core
