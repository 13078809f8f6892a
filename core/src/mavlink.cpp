#include "tagtruth/core/mavlink.hpp"

#include <bit>

#include "tagtruth/core/little_endian.hpp"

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
  void f32(float v) { u32(std::bit_cast<std::uint32_t>(v)); }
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
  f[kMavlinkHeaderSize + payload_len] = static_cast<std::uint8_t>(crc);
  f[kMavlinkHeaderSize + payload_len + 1] = static_cast<std::uint8_t>(crc >> 8);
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

}  // namespace tagtruth::core
