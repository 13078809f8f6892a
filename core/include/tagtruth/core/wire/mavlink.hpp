// MAVLink v2 encoding of the messages tagtruth sends, by hand (no MAVLink library is
// packaged in Debian). From the MAVLink v2 serialisation spec and common.xml /
// minimal.xml:
//   frame = 0xFD, len, incompat_flags, compat_flags, seq, sysid, compid, msgid (3 bytes
//   LE), payload (fields sorted by type size, largest first, little-endian; trailing
//   zero bytes removed, at least one byte kept), checksum (2 bytes LE).
//   checksum = X.25 CRC-16 (CRC-16/MCRF4XX: poly 0x1021 reflected, init 0xFFFF) over
//   len..payload, then over the message's CRC_EXTRA byte.
// Messages: HEARTBEAT #0 (CRC_EXTRA 50), SYSTEM_TIME #2 (137), ATTITUDE #30 (39),
// ATTITUDE_QUATERNION #31 (246), TIMESYNC #111 (34), ODOMETRY #331 (91). Angles in rad,
// rates in rad/s, MAVLink's body frame is FRD like our B; our I (x forward, y right,
// z down) is MAVLink's MAV_FRAME_LOCAL_FRD. docs/telemetry.md "MAVLink v2" maps every field.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "tagtruth/core/estimation/attitude_sample.hpp"

namespace tagtruth::core {

inline constexpr std::uint8_t kMavlinkV2Stx = 0xFD;
inline constexpr std::size_t kMavlinkHeaderSize = 10;
inline constexpr std::size_t kMavlinkChecksumSize = 2;
inline constexpr std::size_t kMavlinkMaxPayload = 255;
inline constexpr std::size_t kMavlinkMaxFrame =
    kMavlinkHeaderSize + kMavlinkMaxPayload + kMavlinkChecksumSize;

inline constexpr std::uint32_t kMavlinkMsgHeartbeat = 0;
inline constexpr std::uint32_t kMavlinkMsgAttitude = 30;
inline constexpr std::uint32_t kMavlinkMsgAttitudeQuaternion = 31;
inline constexpr std::uint8_t kMavlinkCrcExtraHeartbeat = 50;
inline constexpr std::uint8_t kMavlinkCrcExtraAttitude = 39;
inline constexpr std::uint8_t kMavlinkCrcExtraAttitudeQuaternion = 246;
inline constexpr std::uint32_t kMavlinkMsgSystemTime = 2;
inline constexpr std::uint32_t kMavlinkMsgTimesync = 111;
inline constexpr std::uint32_t kMavlinkMsgOdometry = 331;
inline constexpr std::uint8_t kMavlinkCrcExtraSystemTime = 137;
inline constexpr std::uint8_t kMavlinkCrcExtraTimesync = 34;
inline constexpr std::uint8_t kMavlinkCrcExtraOdometry = 91;
inline constexpr std::uint8_t kMavlinkV1Stx = 0xFE;
inline constexpr std::size_t kMavlinkV1HeaderSize = 6;

// Enumerations from minimal.xml / common.xml used in our HEARTBEAT.
inline constexpr std::uint8_t kMavTypeOnboardController = 18;  // MAV_TYPE_ONBOARD_CONTROLLER
inline constexpr std::uint8_t kMavAutopilotInvalid =
    8;  // MAV_AUTOPILOT_INVALID: not a flight controller
inline constexpr std::uint8_t kMavStateStandby = 3;         // MAV_STATE_STANDBY
inline constexpr std::uint8_t kMavStateActive = 4;          // MAV_STATE_ACTIVE
inline constexpr std::uint8_t kMavlinkVersion = 3;          // HEARTBEAT.mavlink_version
inline constexpr std::uint8_t kMavFrameLocalFrd = 20;       // MAV_FRAME_LOCAL_FRD: our I
inline constexpr std::uint8_t kMavFrameBodyFrd = 12;        // MAV_FRAME_BODY_FRD: our B
inline constexpr std::uint8_t kMavEstimatorTypeVision = 2;  // MAV_ESTIMATOR_TYPE_VISION

// CRC-16/MCRF4XX (MAVLink's "X.25" checksum), continuing from `crc`.
[[nodiscard]] std::uint16_t crcX25(std::span<const std::uint8_t> bytes, std::uint16_t crc = 0xFFFF);

struct MavlinkHeartbeat {
  std::uint32_t custom_mode = 0;
  std::uint8_t type = kMavTypeOnboardController;
  std::uint8_t autopilot = kMavAutopilotInvalid;
  std::uint8_t base_mode = 0;
  std::uint8_t system_status = kMavStateActive;
  std::uint8_t mavlink_version = kMavlinkVersion;
};

struct MavlinkAttitude {
  std::uint32_t time_boot_ms = 0;
  float roll = 0, pitch = 0, yaw = 0;                 // rad
  float rollspeed = 0, pitchspeed = 0, yawspeed = 0;  // body rates p, q, r (rad/s)
};

struct MavlinkAttitudeQuaternion {
  std::uint32_t time_boot_ms = 0;
  float q1 = 1, q2 = 0, q3 = 0, q4 = 0;               // w, x, y, z
  float rollspeed = 0, pitchspeed = 0, yawspeed = 0;  // body rates p, q, r (rad/s)
  std::array<float, 4> repr_offset_q{};               // extension; zeros = "not supported"
};

struct MavlinkSystemTime {
  std::uint64_t time_unix_usec = 0;  // CLOCK_REALTIME, us since 1970
  std::uint32_t time_boot_ms = 0;    // CLOCK_MONOTONIC, ms
};

// TIMESYNC (common.xml; the MAVLink time synchronisation protocol): a request has
// tc1 = 0 and ts1 = the requester's time (ns); the answer carries ts1 back unchanged and
// tc1 = the answerer's time (ns), addressed to the requester.
struct MavlinkTimesync {
  std::int64_t tc1 = 0;
  std::int64_t ts1 = 0;
  std::uint8_t target_system = 0;     // extension
  std::uint8_t target_component = 0;  // extension
};

// ODOMETRY: 6x6 covariances as the row-major upper triangle (21 values), states
// x y z roll pitch yaw (pose) and vx vy vz rollspeed pitchspeed yawspeed (velocity).
inline constexpr int kMavlinkCovarianceSize = 21;
struct MavlinkOdometry {
  std::uint64_t time_usec = 0;
  float x = 0, y = 0, z = 0;                          // m
  std::array<float, 4> q{1, 0, 0, 0};                 // w, x, y, z
  float vx = 0, vy = 0, vz = 0;                       // m/s
  float rollspeed = 0, pitchspeed = 0, yawspeed = 0;  // body rates p, q, r (rad/s)
  std::array<float, kMavlinkCovarianceSize> pose_covariance{};
  std::array<float, kMavlinkCovarianceSize> velocity_covariance{};
  std::uint8_t frame_id = kMavFrameLocalFrd;
  std::uint8_t child_frame_id = kMavFrameBodyFrd;
  std::uint8_t reset_counter = 0;                         // extension
  std::uint8_t estimator_type = kMavEstimatorTypeVision;  // extension
  std::int8_t quality = 0;                                // extension, percent
};

// Index of element (row, col), row <= col, of a 6x6 upper triangle stored row-major.
[[nodiscard]] constexpr int mavlinkUpperTriangleIndex(int row, int col) {
  return row * 6 - row * (row - 1) / 2 + (col - row);
}

// Builds the frames of one link: sequence byte, system and component ids.
class MavlinkEncoder {
 public:
  MavlinkEncoder(std::uint8_t system_id, std::uint8_t component_id)
      : system_id_(system_id), component_id_(component_id) {}

  // Each returns the frame size written to `out`, or 0 if `out` is smaller than
  // kMavlinkMaxFrame for the message; the sequence byte advances on success only.
  [[nodiscard]] std::size_t encode(const MavlinkHeartbeat& m, std::span<std::uint8_t> out);
  [[nodiscard]] std::size_t encode(const MavlinkAttitude& m, std::span<std::uint8_t> out);
  [[nodiscard]] std::size_t encode(const MavlinkAttitudeQuaternion& m, std::span<std::uint8_t> out);
  [[nodiscard]] std::size_t encode(const MavlinkSystemTime& m, std::span<std::uint8_t> out);
  [[nodiscard]] std::size_t encode(const MavlinkTimesync& m, std::span<std::uint8_t> out);
  [[nodiscard]] std::size_t encode(const MavlinkOdometry& m, std::span<std::uint8_t> out);

  [[nodiscard]] std::uint8_t nextSequence() const { return sequence_; }

 private:
  std::size_t finish(std::uint32_t msgid, std::uint8_t crc_extra, std::size_t payload_len,
                     std::span<std::uint8_t> out);

  std::uint8_t system_id_;
  std::uint8_t component_id_;
  std::uint8_t sequence_ = 0;
};

// time_boot_ms from a CLOCK_MONOTONIC time (Linux: time since boot), wrapping at 2^32 ms.
[[nodiscard]] std::uint32_t mavlinkTimeBootMs(std::int64_t monotonic_ns);

[[nodiscard]] MavlinkAttitude mavlinkAttitudeFromSample(const AttitudeSample& s);
[[nodiscard]] MavlinkAttitudeQuaternion mavlinkAttitudeQuaternionFromSample(
    const AttitudeSample& s);

// ODOMETRY from a sample (docs/telemetry.md "MAVLink v2"): the quaternion of ATTITUDE_QUATERNION,
// body rates, time_usec at mid-exposure; position and linear velocity unknown (NaN, and
// NaN in every covariance entry that involves them), the attitude and rate blocks from
// the filter; reset_counter = the filter's re-initialisations modulo 256.
[[nodiscard]] MavlinkOdometry mavlinkOdometryFromSample(const AttitudeSample& s);

// ODOMETRY.quality (1..100) from the frame's NIS, tags used and tracking state; the
// table is in docs/telemetry.md "MAVLink v2".
[[nodiscard]] std::int8_t odometryQuality(const AttitudeSample& s);

// One MAVLink message received (v1 or v2, CRC checked).
struct MavlinkMessage {
  std::uint32_t msgid = 0;
  std::uint8_t sysid = 0;
  std::uint8_t compid = 0;
  std::uint8_t sequence = 0;
  std::size_t length = 0;  // payload bytes on the wire (v2 may truncate trailing zeros)
  std::array<std::uint8_t, kMavlinkMaxPayload> payload{};  // zero-filled past length
};

// Splits a byte stream (or one datagram after another) into MAVLink messages. Only the
// messages whose CRC_EXTRA it knows are returned (their CRC is checked); others are
// skipped whole. Signed v2 frames are skipped (we do not check signatures). Fixed
// buffers, no allocation.
class MavlinkParser {
 public:
  // Feeds one byte; true when a whole, CRC-checked message is in message().
  bool push(std::uint8_t byte);
  [[nodiscard]] const MavlinkMessage& message() const { return message_; }
  [[nodiscard]] std::uint64_t crcErrors() const { return crc_errors_; }
  [[nodiscard]] std::uint64_t unknownMessages() const { return unknown_; }

 private:
  bool finishFrame();

  std::array<std::uint8_t, kMavlinkMaxFrame + 13> frame_{};  // + room for a signature
  std::size_t have_ = 0;
  std::size_t need_ = 0;
  MavlinkMessage message_;
  std::uint64_t crc_errors_ = 0;
  std::uint64_t unknown_ = 0;
};

// CRC_EXTRA of the messages tagtruth sends or reads; false for any other id.
[[nodiscard]] bool mavlinkCrcExtra(std::uint32_t msgid, std::uint8_t& crc_extra);

// Decodes a TIMESYNC payload (extension bytes may be truncated: read as zero).
[[nodiscard]] MavlinkTimesync decodeMavlinkTimesync(const MavlinkMessage& m);

}  // namespace tagtruth::core
