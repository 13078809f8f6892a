#include "tagtruth/core/wire/telemetry_packet.hpp"

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

#include "tagtruth/core/wire/crc32.hpp"
#include "tagtruth/core/wire/little_endian.hpp"

namespace tagtruth::core {

namespace {

void putF64(std::uint8_t* p, double v) {
  storeLe<std::uint64_t>(p, std::bit_cast<std::uint64_t>(v));
}
double getF64(const std::uint8_t* p) {
  return std::bit_cast<double>(loadLe<std::uint64_t>(p));
}

std::int64_t nsToUs(std::int64_t ns) {
  return ns / 1000;
}

// Field offsets (the table in the header).
constexpr std::size_t kOffVersion = 4;
constexpr std::size_t kOffLength = 6;
constexpr std::size_t kOffSequence = 8;
constexpr std::size_t kOffFlags = 12;
constexpr std::size_t kOffFrame = 16;
constexpr std::size_t kOffCapture = 24;
constexpr std::size_t kOffSend = 32;
constexpr std::size_t kOffWallOffset = 40;
constexpr std::size_t kOffAttitude = 48;
constexpr std::size_t kOffEulerRates = 72;
constexpr std::size_t kOffBodyRates = 96;
constexpr std::size_t kOffSigmaAttitude = 120;
constexpr std::size_t kOffSigmaBodyRates = 144;
constexpr std::size_t kOffQuaternion = 168;
constexpr std::size_t kOffTags = 200;
constexpr std::size_t kOffReserved = 202;
static_assert(kOffQuaternion + 4 * 8 == kOffTags);
static_assert(kTelemetryCrcOffset == kOffReserved + 2);
static_assert(kTelemetryPacketSize == kTelemetryCrcOffset + 4);
// Version 2: the reserved u16 split in two bytes, then the appended fields.
constexpr std::size_t kOffTracking = 202;
constexpr std::size_t kOffPivot = 203;
constexpr std::size_t kOffMidExposure = 204;
constexpr std::size_t kOffAttitudeCovariance = 212;
constexpr std::size_t kOffNis = 260;
constexpr std::size_t kOffLoopLatency = 268;
constexpr std::size_t kOffReinitialisations = 272;
static_assert(kOffAttitudeCovariance + 6 * 8 == kOffNis);
static_assert(kTelemetryV2CrcOffset == kOffReinitialisations + 4);
static_assert(kTelemetryV2PacketSize == kTelemetryV2CrcOffset + 4);

std::size_t packetSize(std::uint16_t version) {
  return version == kTelemetryVersion    ? kTelemetryPacketSize
         : version == kTelemetryVersion2 ? kTelemetryV2PacketSize
                                         : 0;
}

template <std::size_t N>
void putF64s(std::uint8_t* p, const std::array<double, N>& v) {
  for (std::size_t i = 0; i < N; ++i) putF64(p + 8 * i, v[i]);
}

template <std::size_t N>
void getF64s(const std::uint8_t* p, std::array<double, N>& v) {
  for (std::size_t i = 0; i < N; ++i) v[i] = getF64(p + 8 * i);
}

std::array<double, 3> toArray(const Vec3& v) {
  return {v.x(), v.y(), v.z()};
}

}  // namespace

TelemetryPacket telemetryFromSample(const AttitudeSample& sample, std::uint32_t sequence,
                                    std::int64_t wall_offset_ns, std::uint16_t version) {
  TelemetryPacket p;
  p.version = version;
  p.sequence = sequence;
  p.flags = sample.flags;
  p.frame = sample.sequence;
  p.capture_time_us = nsToUs(sample.capture_time_ns);
  p.send_time_us = nsToUs(sample.send_time_ns);
  p.wall_offset_us = nsToUs(wall_offset_ns);
  p.attitude = {sample.attitude.roll, sample.attitude.pitch, sample.attitude.yaw};
  p.euler_rates = toArray(sample.euler_rates);
  p.body_rates = toArray(sample.body_rates);
  p.sigma_attitude = toArray(sample.sigma_attitude);
  p.sigma_body_rates = toArray(sample.sigma_body_rates);
  p.q_IB = {sample.q_IB.w(), sample.q_IB.x(), sample.q_IB.y(), sample.q_IB.z()};
  p.tags_used = sample.tags_used;
  if (version < kTelemetryVersion2) return p;
  p.tracking_state = sample.tracking_state;
  p.pivot_state = sample.pivot_state;
  p.mid_exposure_us = nsToUs(sample.mid_exposure_ns);
  const Mat3& c = sample.attitude_covariance;
  p.attitude_covariance = {c(0, 0), c(0, 1), c(0, 2), c(1, 1), c(1, 2), c(2, 2)};
  p.nis = sample.nis_valid ? sample.nis : std::numeric_limits<double>::quiet_NaN();
  const std::int64_t latency_us = nsToUs(sample.send_time_ns - sample.acquired_time_ns);
  p.loop_latency_us = latency_us < 0 ? 0u : static_cast<std::uint32_t>(latency_us);
  p.reinitialisations = sample.reinitialisations;
  return p;
}

std::size_t encodeTelemetry(const TelemetryPacket& packet, std::span<std::uint8_t> out) {
  const std::size_t size = packetSize(packet.version);
  if (size == 0 || out.size() < size) return 0;
  std::uint8_t* b = out.data();
  storeLe<std::uint32_t>(b, kTelemetryMagic);
  storeLe<std::uint16_t>(b + kOffVersion, packet.version);
  storeLe<std::uint16_t>(b + kOffLength, static_cast<std::uint16_t>(size));
  storeLe<std::uint32_t>(b + kOffSequence, packet.sequence);
  storeLe<std::uint32_t>(b + kOffFlags, packet.flags);
  storeLe<std::uint64_t>(b + kOffFrame, packet.frame);
  storeLe<std::uint64_t>(b + kOffCapture, static_cast<std::uint64_t>(packet.capture_time_us));
  storeLe<std::uint64_t>(b + kOffSend, static_cast<std::uint64_t>(packet.send_time_us));
  storeLe<std::uint64_t>(b + kOffWallOffset, static_cast<std::uint64_t>(packet.wall_offset_us));
  putF64s(b + kOffAttitude, packet.attitude);
  putF64s(b + kOffEulerRates, packet.euler_rates);
  putF64s(b + kOffBodyRates, packet.body_rates);
  putF64s(b + kOffSigmaAttitude, packet.sigma_attitude);
  putF64s(b + kOffSigmaBodyRates, packet.sigma_body_rates);
  putF64s(b + kOffQuaternion, packet.q_IB);
  storeLe<std::uint16_t>(b + kOffTags, packet.tags_used);
  if (packet.version == kTelemetryVersion) {
    storeLe<std::uint16_t>(b + kOffReserved, 0);
  } else {
    b[kOffTracking] = packet.tracking_state;
    b[kOffPivot] = packet.pivot_state;
    storeLe<std::uint64_t>(b + kOffMidExposure, static_cast<std::uint64_t>(packet.mid_exposure_us));
    putF64s(b + kOffAttitudeCovariance, packet.attitude_covariance);
    putF64(b + kOffNis, packet.nis);
    storeLe<std::uint32_t>(b + kOffLoopLatency, packet.loop_latency_us);
    storeLe<std::uint32_t>(b + kOffReinitialisations, packet.reinitialisations);
  }
  const std::size_t crc_at = size - 4;
  storeLe<std::uint32_t>(b + crc_at, crc32({b, crc_at}));
  return size;
}

const char* telemetryDecodeStatusName(TelemetryDecodeStatus s) {
  switch (s) {
    case TelemetryDecodeStatus::kOk:
      return "ok";
    case TelemetryDecodeStatus::kBadLength:
      return "bad length";
    case TelemetryDecodeStatus::kBadMagic:
      return "bad magic";
    case TelemetryDecodeStatus::kBadVersion:
      return "bad version";
    case TelemetryDecodeStatus::kBadCrc:
      return "bad CRC";
  }
  return "unknown";
}

TelemetryDecodeStatus decodeTelemetry(std::span<const std::uint8_t> bytes, TelemetryPacket& out) {
  // Order of checks: identify the protocol first (magic), then the version (a newer
  // packet may be longer), then its length, then the CRC over the announced length.
  if (bytes.size() < 4) return TelemetryDecodeStatus::kBadLength;
  const std::uint8_t* b = bytes.data();
  if (loadLe<std::uint32_t>(b) != kTelemetryMagic) return TelemetryDecodeStatus::kBadMagic;
  if (bytes.size() < kOffLength + 2) return TelemetryDecodeStatus::kBadLength;
  const std::uint16_t version = loadLe<std::uint16_t>(b + kOffVersion);
  const std::size_t size = packetSize(version);
  if (size == 0) return TelemetryDecodeStatus::kBadVersion;
  if (loadLe<std::uint16_t>(b + kOffLength) != size || bytes.size() != size)
    return TelemetryDecodeStatus::kBadLength;
  const std::size_t crc_at = size - 4;
  if (loadLe<std::uint32_t>(b + crc_at) != crc32({b, crc_at}))
    return TelemetryDecodeStatus::kBadCrc;

  out = TelemetryPacket{};
  out.version = version;
  out.sequence = loadLe<std::uint32_t>(b + kOffSequence);
  out.flags = loadLe<std::uint32_t>(b + kOffFlags);
  out.frame = loadLe<std::uint64_t>(b + kOffFrame);
  out.capture_time_us = static_cast<std::int64_t>(loadLe<std::uint64_t>(b + kOffCapture));
  out.send_time_us = static_cast<std::int64_t>(loadLe<std::uint64_t>(b + kOffSend));
  out.wall_offset_us = static_cast<std::int64_t>(loadLe<std::uint64_t>(b + kOffWallOffset));
  getF64s(b + kOffAttitude, out.attitude);
  getF64s(b + kOffEulerRates, out.euler_rates);
  getF64s(b + kOffBodyRates, out.body_rates);
  getF64s(b + kOffSigmaAttitude, out.sigma_attitude);
  getF64s(b + kOffSigmaBodyRates, out.sigma_body_rates);
  getF64s(b + kOffQuaternion, out.q_IB);
  out.tags_used = loadLe<std::uint16_t>(b + kOffTags);
  if (version == kTelemetryVersion) {
    out.nis = std::numeric_limits<double>::quiet_NaN();
    return TelemetryDecodeStatus::kOk;
  }
  out.tracking_state = b[kOffTracking];
  out.pivot_state = b[kOffPivot];
  out.mid_exposure_us = static_cast<std::int64_t>(loadLe<std::uint64_t>(b + kOffMidExposure));
  getF64s(b + kOffAttitudeCovariance, out.attitude_covariance);
  out.nis = getF64(b + kOffNis);
  out.loop_latency_us = loadLe<std::uint32_t>(b + kOffLoopLatency);
  out.reinitialisations = loadLe<std::uint32_t>(b + kOffReinitialisations);
  return TelemetryDecodeStatus::kOk;
}

}  // namespace tagtruth::core
