// tagtruth's native telemetry packet: fixed layouts, little-endian. Version 1 is 208
// bytes; version 2 (280 bytes) keeps every version-1 field at its offset, defines the
// two reserved bytes and appends fields before its CRC (docs/telemetry.md "The native packet").
// Field by field in README.md; a consumer reads it with Python's
// struct.unpack('<IHHIIQqqq19dHHI', data) and checks zlib.crc32(data[:204]).
//
//   off size type  field
//     0    4 u32   magic 0x52544754 ("TGTR" on the wire)
//     4    2 u16   version (1)
//     6    2 u16   length of the packet in bytes (208)
//     8    4 u32   sequence: +1 per packet on this output (a gap = packets lost)
//    12    4 u32   flags (core::AttitudeFlags bits)
//    16    8 u64   frame: camera frame sequence number
//    24    8 i64   capture time, us, CLOCK_MONOTONIC
//    32    8 i64   send time, us, CLOCK_MONOTONIC
//    40    8 i64   wall-clock offset, us: CLOCK_REALTIME - CLOCK_MONOTONIC at send time
//    48   24 f64x3 roll, pitch, yaw (rad, 3-2-1 Euler of R_IB)
//    72   24 f64x3 Euler rates d/dt [roll pitch yaw] (rad/s)
//    96   24 f64x3 body rates p, q, r (rad/s)
//   120   24 f64x3 1-sigma of roll, pitch, yaw (rad)
//   144   24 f64x3 1-sigma of p, q, r (rad/s)
//   168   32 f64x4 attitude quaternion q_IB w, x, y, z
//   200    2 u16   tags used
//   202    2 u16   reserved (0)
//   204    4 u32   CRC-32 (zlib) of bytes 0..203
//
// Version 2: bytes 0..201 as above (version 2, length 280), then
//   202    1 u8    tracking state (core::SampleTracking)
//   203    1 u8    pivot state (core::PivotState)
//   204    8 i64   mid-exposure time, us, CLOCK_MONOTONIC (+ [camera] time_offset_s)
//   212   48 f64x6 attitude covariance upper triangle, rad^2: rr rp ry pp py yy
//   260    8 f64   NIS of the frame's measurement (NaN when there was none)
//   268    4 u32   loop latency, us: from the loop taking the frame to the send
//   272    4 u32   filter re-initialisations so far
//   276    4 u32   CRC-32 (zlib) of bytes 0..275
//
// Encoding only here: no heap, no I/O (core/ is pure). The decoder serves
// `tagtruth listen` and the tests, and rejects anything malformed with a reason.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "tagtruth/core/estimation/attitude_sample.hpp"

namespace tagtruth::core {

inline constexpr std::uint32_t kTelemetryMagic = 0x52544754u;  // bytes 'T' 'G' 'T' 'R'
inline constexpr std::uint16_t kTelemetryVersion = 1;
inline constexpr std::size_t kTelemetryPacketSize = 208;
inline constexpr std::size_t kTelemetryCrcOffset = 204;
inline constexpr std::uint16_t kTelemetryVersion2 = 2;
inline constexpr std::size_t kTelemetryV2PacketSize = 280;
inline constexpr std::size_t kTelemetryV2CrcOffset = 276;
inline constexpr std::size_t kTelemetryMaxPacketSize = kTelemetryV2PacketSize;

// The decoded content of one packet (plain values, as on the wire).
struct TelemetryPacket {
  std::uint16_t version = kTelemetryVersion;
  std::uint32_t sequence = 0;
  std::uint32_t flags = 0;
  std::uint64_t frame = 0;
  std::int64_t capture_time_us = 0;
  std::int64_t send_time_us = 0;
  std::int64_t wall_offset_us = 0;
  std::array<double, 3> attitude{};                // roll, pitch, yaw (rad)
  std::array<double, 3> euler_rates{};             // rad/s
  std::array<double, 3> body_rates{};              // p, q, r (rad/s)
  std::array<double, 3> sigma_attitude{};          // rad
  std::array<double, 3> sigma_body_rates{};        // rad/s
  std::array<double, 4> q_IB{1.0, 0.0, 0.0, 0.0};  // w, x, y, z
  std::uint16_t tags_used = 0;
  // Version 2 only (zero / NaN when decoded from version 1).
  std::uint8_t tracking_state = 0;
  std::uint8_t pivot_state = 0;
  std::int64_t mid_exposure_us = 0;
  std::array<double, 6> attitude_covariance{};  // upper triangle rr rp ry pp py yy (rad^2)
  double nis = 0.0;                             // NaN: no measurement
  std::uint32_t loop_latency_us = 0;
  std::uint32_t reinitialisations = 0;
};

// Fills a packet of `version` (1 or 2) from a sample. Times are truncated to whole
// microseconds.
[[nodiscard]] TelemetryPacket telemetryFromSample(const AttitudeSample& sample,
                                                  std::uint32_t sequence,
                                                  std::int64_t wall_offset_ns,
                                                  std::uint16_t version = kTelemetryVersion);

// Writes the packet of packet.version (1: 208 bytes, 2: 280; CRC included). Returns
// the size written, or 0 if `out` is too small or the version unknown.
[[nodiscard]] std::size_t encodeTelemetry(const TelemetryPacket& packet,
                                          std::span<std::uint8_t> out);

enum class TelemetryDecodeStatus {
  kOk = 0,
  kBadLength,   // shorter or longer than the packet its header announces (truncated, padded)
  kBadMagic,    // not a tagtruth packet (garbage, another protocol)
  kBadVersion,  // a tagtruth packet of a version this decoder does not know
  kBadCrc,      // damaged in transit
};
inline constexpr int kTelemetryDecodeStatusCount = 5;

[[nodiscard]] const char* telemetryDecodeStatusName(TelemetryDecodeStatus s);

// Checks and decodes one datagram (exactly one packet of version 1 or 2, nothing before
// or after it).
[[nodiscard]] TelemetryDecodeStatus decodeTelemetry(std::span<const std::uint8_t> bytes,
                                                    TelemetryPacket& out);

}  // namespace tagtruth::core
