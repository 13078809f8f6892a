#include "tagtruth/core/wire/mavlink.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>

#include "tagtruth/core/wire/little_endian.hpp"

namespace tagtruth::core {

namespace {

// Payload writer: fields in wire order, little-endian.
class PayloadWriter {
 public:
  explicit PayloadWriter(std::uint8_t* p) : p_(p) {}
  void u8(std::uint8_t v) { p_[n_++] = v; }
  void u32(std::uint32_t v) {
    storeLe(p_ + n_, v);
    n_ += 4;
  }
  void u64(std::uint64_t v) {
    storeLe(p_ + n_, v);
    n_ += 8;
  }
  void i64(std::int64_t v) { u64(static_cast<std::uint64_t>(v)); }
  void f32(float v) { u32(std::bit_cast<std::uint32_t>(v)); }
  template <std::size_t N>
  void f32s(const std::array<float, N>& v) {
    for (const float x : v) f32(x);
  }
  [[nodiscard]] std::size_t size() const { return n_; }

 private:
  std::uint8_t* p_;
  std::size_t n_ = 0;
};

}  // namespace

std::uint16_t crcX25(std::span<const std::uint8_t> bytes, std::uint16_t crc) {
  // The byte-wise form of CRC-16/MCRF4XX given in the MAVLink checksum spec.
  for (const std::uint8_t b : bytes) {
    std::uint8_t t = static_cast<std::uint8_t>(b ^ static_cast<std::uint8_t>(crc & 0xFF));
    t = static_cast<std::uint8_t>(t ^ static_cast<std::uint8_t>(t << 4));
    crc = static_cast<std::uint16_t>((crc >> 8) ^ (static_cast<std::uint16_t>(t) << 8) ^
                                     (static_cast<std::uint16_t>(t) << 3) ^ (t >> 4));
  }
  return crc;
}

std::size_t MavlinkEncoder::finish(std::uint32_t msgid, std::uint8_t crc_extra,
                                   std::size_t payload_len, std::span<std::uint8_t> out) {
  std::uint8_t* f = out.data();
  // MAVLink v2 payload truncation: drop trailing zero bytes, keep at least one.
  while (payload_len > 1 && f[kMavlinkHeaderSize + payload_len - 1] == 0) --payload_len;
  f[0] = kMavlinkV2Stx;
  f[1] = static_cast<std::uint8_t>(payload_len);
  f[2] = 0;  // incompat_flags: not signed
  f[3] = 0;  // compat_flags
  f[4] = sequence_;
  f[5] = system_id_;
  f[6] = component_id_;
  f[7] = static_cast<std::uint8_t>(msgid);
  f[8] = static_cast<std::uint8_t>(msgid >> 8);
  f[9] = static_cast<std::uint8_t>(msgid >> 16);
  std::uint16_t crc = crcX25({f + 1, kMavlinkHeaderSize - 1 + payload_len});
  crc = crcX25({&crc_extra, 1}, crc);
  storeLe(f + kMavlinkHeaderSize + payload_len, crc);
  ++sequence_;
  return kMavlinkHeaderSize + payload_len + kMavlinkChecksumSize;
}

std::size_t MavlinkEncoder::encode(const MavlinkHeartbeat& m, std::span<std::uint8_t> out) {
  if (out.size() < kMavlinkMaxFrame) return 0;
  PayloadWriter w(out.data() + kMavlinkHeaderSize);
  w.u32(m.custom_mode);
  w.u8(m.type);
  w.u8(m.autopilot);
  w.u8(m.base_mode);
  w.u8(m.system_status);
  w.u8(m.mavlink_version);
  return finish(kMavlinkMsgHeartbeat, kMavlinkCrcExtraHeartbeat, w.size(), out);
}

std::size_t MavlinkEncoder::encode(const MavlinkAttitude& m, std::span<std::uint8_t> out) {
  if (out.size() < kMavlinkMaxFrame) return 0;
  PayloadWriter w(out.data() + kMavlinkHeaderSize);
  w.u32(m.time_boot_ms);
  w.f32(m.roll);
  w.f32(m.pitch);
  w.f32(m.yaw);
  w.f32(m.rollspeed);
  w.f32(m.pitchspeed);
  w.f32(m.yawspeed);
  return finish(kMavlinkMsgAttitude, kMavlinkCrcExtraAttitude, w.size(), out);
}

std::size_t MavlinkEncoder::encode(const MavlinkAttitudeQuaternion& m,
                                   std::span<std::uint8_t> out) {
  if (out.size() < kMavlinkMaxFrame) return 0;
  PayloadWriter w(out.data() + kMavlinkHeaderSize);
  w.u32(m.time_boot_ms);
  w.f32(m.q1);
  w.f32(m.q2);
  w.f32(m.q3);
  w.f32(m.q4);
  w.f32(m.rollspeed);
  w.f32(m.pitchspeed);
  w.f32(m.yawspeed);
  for (const float v : m.repr_offset_q) w.f32(v);  // extension field, after the base fields
  return finish(kMavlinkMsgAttitudeQuaternion, kMavlinkCrcExtraAttitudeQuaternion, w.size(), out);
}

std::size_t MavlinkEncoder::encode(const MavlinkSystemTime& m, std::span<std::uint8_t> out) {
  if (out.size() < kMavlinkMaxFrame) return 0;
  PayloadWriter w(out.data() + kMavlinkHeaderSize);
  w.u64(m.time_unix_usec);
  w.u32(m.time_boot_ms);
  return finish(kMavlinkMsgSystemTime, kMavlinkCrcExtraSystemTime, w.size(), out);
}

std::size_t MavlinkEncoder::encode(const MavlinkTimesync& m, std::span<std::uint8_t> out) {
  if (out.size() < kMavlinkMaxFrame) return 0;
  PayloadWriter w(out.data() + kMavlinkHeaderSize);
  w.i64(m.tc1);
  w.i64(m.ts1);
  w.u8(m.target_system);  // extensions, after the base fields
  w.u8(m.target_component);
  return finish(kMavlinkMsgTimesync, kMavlinkCrcExtraTimesync, w.size(), out);
}

std::size_t MavlinkEncoder::encode(const MavlinkOdometry& m, std::span<std::uint8_t> out) {
  if (out.size() < kMavlinkMaxFrame) return 0;
  PayloadWriter w(out.data() + kMavlinkHeaderSize);
  // Wire order: by type size (u64, then the floats in declaration order, then the u8s),
  // extensions last in declaration order.
  w.u64(m.time_usec);
  w.f32(m.x);
  w.f32(m.y);
  w.f32(m.z);
  w.f32s(m.q);
  w.f32(m.vx);
  w.f32(m.vy);
  w.f32(m.vz);
  w.f32(m.rollspeed);
  w.f32(m.pitchspeed);
  w.f32(m.yawspeed);
  w.f32s(m.pose_covariance);
  w.f32s(m.velocity_covariance);
  w.u8(m.frame_id);
  w.u8(m.child_frame_id);
  w.u8(m.reset_counter);
  w.u8(m.estimator_type);
  w.u8(static_cast<std::uint8_t>(m.quality));
  return finish(kMavlinkMsgOdometry, kMavlinkCrcExtraOdometry, w.size(), out);
}

std::uint32_t mavlinkTimeBootMs(std::int64_t monotonic_ns) {
  return static_cast<std::uint32_t>(static_cast<std::uint64_t>(monotonic_ns / 1'000'000));
}

MavlinkAttitude mavlinkAttitudeFromSample(const AttitudeSample& s) {
  MavlinkAttitude m;
  m.time_boot_ms = mavlinkTimeBootMs(s.capture_time_ns);
  m.roll = static_cast<float>(s.attitude.roll);
  m.pitch = static_cast<float>(s.attitude.pitch);
  m.yaw = static_cast<float>(s.attitude.yaw);
  // common.xml calls these "roll/pitch/yaw angular speed"; autopilots (ArduPilot, PX4)
  // fill them with the body-frame gyro rates, so they carry p, q, r, not Euler rates.
  m.rollspeed = static_cast<float>(s.body_rates.x());
  m.pitchspeed = static_cast<float>(s.body_rates.y());
  m.yawspeed = static_cast<float>(s.body_rates.z());
  return m;
}

MavlinkAttitudeQuaternion mavlinkAttitudeQuaternionFromSample(const AttitudeSample& s) {
  MavlinkAttitudeQuaternion m;
  m.time_boot_ms = mavlinkTimeBootMs(s.capture_time_ns);
  m.q1 = static_cast<float>(s.q_IB.w());
  m.q2 = static_cast<float>(s.q_IB.x());
  m.q3 = static_cast<float>(s.q_IB.y());
  m.q4 = static_cast<float>(s.q_IB.z());
  m.rollspeed = static_cast<float>(s.body_rates.x());
  m.pitchspeed = static_cast<float>(s.body_rates.y());
  m.yawspeed = static_cast<float>(s.body_rates.z());
  return m;
}

namespace {

// The 3x3 block of a 6x6 upper triangle that starts at (3, 3): attitude in the pose
// covariance, body rates in the velocity covariance.
void putLowerRightBlock(const Mat3& c, std::array<float, kMavlinkCovarianceSize>& out) {
  for (int r = 0; r < 3; ++r)
    for (int k = r; k < 3; ++k)
      out[static_cast<std::size_t>(mavlinkUpperTriangleIndex(3 + r, 3 + k))] =
          static_cast<float>(c(r, k));
}

}  // namespace

MavlinkOdometry mavlinkOdometryFromSample(const AttitudeSample& s) {
  constexpr float kUnknown = std::numeric_limits<float>::quiet_NaN();
  const MavlinkAttitudeQuaternion aq = mavlinkAttitudeQuaternionFromSample(s);
  MavlinkOdometry m;
  m.time_usec = static_cast<std::uint64_t>(std::max<std::int64_t>(0, s.mid_exposure_ns / 1000));
  // tagtruth measures attitude only: position and linear velocity are unknown. PX4 uses
  // position (and its variance) only when x, y, z are finite, velocity only when vx, vy,
  // vz are; docs/telemetry.md "MAVLink v2" cites the code.
  m.x = m.y = m.z = kUnknown;
  m.vx = m.vy = m.vz = kUnknown;
  m.q = {aq.q1, aq.q2, aq.q3, aq.q4};
  m.rollspeed = aq.rollspeed;
  m.pitchspeed = aq.pitchspeed;
  m.yawspeed = aq.yawspeed;
  m.pose_covariance.fill(kUnknown);
  m.velocity_covariance.fill(kUnknown);
  putLowerRightBlock(s.attitude_covariance, m.pose_covariance);
  putLowerRightBlock(s.rate_covariance, m.velocity_covariance);
  m.reset_counter = static_cast<std::uint8_t>(s.reinitialisations & 0xFFu);
  m.quality = odometryQuality(s);
  return m;
}

std::int8_t odometryQuality(const AttitudeSample& s) {
  // 95 % point of chi-square with 3 degrees of freedom: a consistent filter's NIS lies
  // below it in 95 % of frames (DESIGN.md "Honest sigma").
  constexpr double kNis95 = 7.8147;
  if ((s.flags & kFlagFilterInitialised) == 0) return 0;
  if (!s.has_measurement) return 1;  // coasting on the model: the worst quality
  double q = 100.0;
  if (s.nis_valid && s.nis > kNis95) q *= kNis95 / s.nis;
  if (s.tags_used < 2) q *= 0.5;  // one tag: its pose has a mirror ambiguity
  if (s.tracking_state == kTrackingSearching) q *= 0.8;
  return static_cast<std::int8_t>(std::clamp(std::lround(q), 1L, 100L));
}

bool mavlinkCrcExtra(std::uint32_t msgid, std::uint8_t& crc_extra) {
  switch (msgid) {
    case kMavlinkMsgHeartbeat:
      crc_extra = kMavlinkCrcExtraHeartbeat;
      return true;
    case kMavlinkMsgSystemTime:
      crc_extra = kMavlinkCrcExtraSystemTime;
      return true;
    case kMavlinkMsgAttitude:
      crc_extra = kMavlinkCrcExtraAttitude;
      return true;
    case kMavlinkMsgAttitudeQuaternion:
      crc_extra = kMavlinkCrcExtraAttitudeQuaternion;
      return true;
    case kMavlinkMsgTimesync:
      crc_extra = kMavlinkCrcExtraTimesync;
      return true;
    case kMavlinkMsgOdometry:
      crc_extra = kMavlinkCrcExtraOdometry;
      return true;
    default:
      return false;
  }
}

bool MavlinkParser::push(std::uint8_t byte) {
  if (have_ == 0) {
    if (byte != kMavlinkV2Stx && byte != kMavlinkV1Stx) return false;
    need_ = 0;
  }
  frame_[have_++] = byte;
  const bool v2 = frame_[0] == kMavlinkV2Stx;
  if (v2 && have_ == 3) {
    constexpr std::uint8_t kSigned = 0x01;  // MAVLINK_IFLAG_SIGNED
    need_ =
        kMavlinkHeaderSize + frame_[1] + kMavlinkChecksumSize + ((frame_[2] & kSigned) ? 13 : 0);
  } else if (!v2 && have_ == 2) {
    need_ = kMavlinkV1HeaderSize + frame_[1] + kMavlinkChecksumSize;
  }
  if (need_ == 0 || have_ < need_) return false;
  have_ = 0;
  return finishFrame();
}

bool MavlinkParser::finishFrame() {
  const std::uint8_t* f = frame_.data();
  const bool v2 = f[0] == kMavlinkV2Stx;
  const std::size_t header = v2 ? kMavlinkHeaderSize : kMavlinkV1HeaderSize;
  const std::size_t len = f[1];
  if (v2 && f[2] != 0) {  // signed or an incompatibility we do not know
    ++unknown_;
    return false;
  }
  const std::uint32_t msgid =
      v2 ? static_cast<std::uint32_t>(f[7] | (f[8] << 8) | (f[9] << 16)) : f[5];
  std::uint8_t extra = 0;
  if (!mavlinkCrcExtra(msgid, extra)) {
    ++unknown_;
    return false;
  }
  std::uint16_t crc = crcX25({f + 1, header - 1 + len});
  crc = crcX25({&extra, 1}, crc);
  if (loadLe<std::uint16_t>(f + header + len) != crc) {
    ++crc_errors_;
    return false;
  }
  message_.msgid = msgid;
  message_.sequence = v2 ? f[4] : f[2];
  message_.sysid = v2 ? f[5] : f[3];
  message_.compid = v2 ? f[6] : f[4];
  message_.length = len;
  std::fill(message_.payload.begin(), message_.payload.end(), std::uint8_t{0});
  std::copy(f + header, f + header + len, message_.payload.begin());
  return true;
}

MavlinkTimesync decodeMavlinkTimesync(const MavlinkMessage& m) {
  MavlinkTimesync t;
  t.tc1 = static_cast<std::int64_t>(loadLe<std::uint64_t>(m.payload.data()));
  t.ts1 = static_cast<std::int64_t>(loadLe<std::uint64_t>(m.payload.data() + 8));
  t.target_system = m.payload[16];
  t.target_component = m.payload[17];
  return t;
}

}  // namespace tagtruth::core
