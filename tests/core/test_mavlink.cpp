#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <vector>

#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/wire/mavlink.hpp"

namespace tagtruth::core {
namespace {

using Frame = std::array<std::uint8_t, kMavlinkMaxFrame>;

TEST(MavlinkCrc, MatchesTheMcrf4xxCheckValue) {
  // CRC-16/MCRF4XX check value from the CRC catalogue ("123456789" -> 0x6F91).
  const char* s = "123456789";
  EXPECT_EQ(crcX25({reinterpret_cast<const std::uint8_t*>(s), 9}), 0x6F91);
}

// Recomputes the checksum of a frame from its fields, independently of the encoder.
bool checksumOk(const Frame& f, std::size_t n, std::uint8_t crc_extra) {
  std::vector<std::uint8_t> covered(f.begin() + 1, f.begin() + static_cast<long>(n) - 2);
  covered.push_back(crc_extra);
  const std::uint16_t crc = crcX25(covered);
  return f[n - 2] == (crc & 0xFF) && f[n - 1] == (crc >> 8);
}

float floatAt(const Frame& f, std::size_t payload_offset) {
  std::uint32_t u = 0;
  for (int i = 0; i < 4; ++i)
    u |= static_cast<std::uint32_t>(f[10 + payload_offset + i]) << (8 * i);
  return std::bit_cast<float>(u);
}

TEST(Mavlink, HeartbeatFrameHasTheV2HeaderAndPayloadOrder) {
  MavlinkEncoder enc(42, 197);
  Frame f{};
  MavlinkHeartbeat hb;
  hb.custom_mode = 0x01020304;
  const std::size_t n = enc.encode(hb, f);
  ASSERT_EQ(n, 10u + 9u + 2u);
  EXPECT_EQ(f[0], 0xFD);
  EXPECT_EQ(f[1], 9);   // payload length
  EXPECT_EQ(f[2], 0);   // incompat flags
  EXPECT_EQ(f[3], 0);   // compat flags
  EXPECT_EQ(f[4], 0);   // first sequence number
  EXPECT_EQ(f[5], 42);  // system id
  EXPECT_EQ(f[6], 197);
  EXPECT_EQ(f[7], 0);  // msgid 0, 24 bit LE
  EXPECT_EQ(f[8], 0);
  EXPECT_EQ(f[9], 0);
  // custom_mode (uint32) first, then type, autopilot, base_mode, system_status, version.
  EXPECT_EQ(f[10], 0x04);
  EXPECT_EQ(f[13], 0x01);
  EXPECT_EQ(f[14], kMavTypeOnboardController);
  EXPECT_EQ(f[15], kMavAutopilotInvalid);
  EXPECT_EQ(f[16], 0);
  EXPECT_EQ(f[17], kMavStateActive);
  EXPECT_EQ(f[18], 3);
  EXPECT_TRUE(checksumOk(f, n, 50));
  EXPECT_FALSE(checksumOk(f, n, 51));
}

TEST(Mavlink, AttitudeCarriesAnglesAndBodyRatesAndAdvancesTheSequence) {
  MavlinkEncoder enc(1, 197);
  AttitudeSample s;
  s.capture_time_ns = 5'123'456'789;
  s.attitude = {0.25, -0.5, 2.0};
  s.euler_rates = {9.0, 9.0, 9.0};  // must not be sent: ATTITUDE carries body rates
  s.body_rates = {0.125, -0.0625, 1.5};
  Frame f{};
  ASSERT_GT(enc.encode(MavlinkHeartbeat{}, f), 0u);
  const std::size_t n = enc.encode(mavlinkAttitudeFromSample(s), f);
  ASSERT_EQ(n, 10u + 28u + 2u);
  EXPECT_EQ(f[4], 1);  // second frame of this link
  EXPECT_EQ(f[7], 30);
  std::uint32_t t = 0;
  std::memcpy(&t, &f[10], 4);
  EXPECT_EQ(t, 5123u);  // time_boot_ms from the capture time
  EXPECT_EQ(floatAt(f, 4), 0.25f);
  EXPECT_EQ(floatAt(f, 8), -0.5f);
  EXPECT_EQ(floatAt(f, 12), 2.0f);
  EXPECT_EQ(floatAt(f, 16), 0.125f);
  EXPECT_EQ(floatAt(f, 20), -0.0625f);
  EXPECT_EQ(floatAt(f, 24), 1.5f);
  EXPECT_TRUE(checksumOk(f, n, 39));
  EXPECT_EQ(enc.nextSequence(), 2);
}

TEST(Mavlink, TrailingZeroBytesOfThePayloadAreTruncated) {
  MavlinkEncoder enc(1, 1);
  Frame f{};
  AttitudeSample s;  // identity attitude, zero rates (Eigen members start uninitialised)
  s.body_rates.setZero();
  s.capture_time_ns = 7'000'000;
  // ATTITUDE_QUATERNION: time 7, q = (1,0,0,0), zero rates, zero repr_offset_q: the
  // payload ends after q1 (bytes 4..7 = 1.0f = 00 00 80 3F).
  std::size_t n = enc.encode(mavlinkAttitudeQuaternionFromSample(s), f);
  EXPECT_EQ(f[1], 8);
  EXPECT_EQ(n, 10u + 8u + 2u);
  EXPECT_EQ(f[7], 31);
  EXPECT_EQ(floatAt(f, 4), 1.0f);
  EXPECT_TRUE(checksumOk(f, n, 246));
  // All-zero payload keeps one byte.
  AttitudeSample zero;
  zero.body_rates.setZero();
  n = enc.encode(mavlinkAttitudeFromSample(zero), f);
  EXPECT_EQ(f[1], 1);
  EXPECT_EQ(f[10], 0);
  EXPECT_TRUE(checksumOk(f, n, 39));
}

std::uint64_t u64At(const Frame& f, std::size_t payload_offset) {
  std::uint64_t u = 0;
  for (int i = 0; i < 8; ++i)
    u |= static_cast<std::uint64_t>(f[10 + payload_offset + i]) << (8 * i);
  return u;
}

AttitudeSample filteredSample() {
  AttitudeSample s;
  s.capture_time_ns = 123'456'789'000;
  s.mid_exposure_ns = 123'456'789'000 + 4'000'000;  // a 4 ms time offset
  s.attitude = {0.05, -0.03, 2.5};
  s.q_IB = quaternionFromEuler321(s.attitude);
  s.body_rates = {0.01, -0.02, 0.3};
  s.attitude_covariance << 4e-6, 1e-7, -2e-7, 1e-7, 5e-6, 3e-7, -2e-7, 3e-7, 9e-6;
  s.rate_covariance << 1e-4, 2e-6, 0, 2e-6, 2e-4, -1e-6, 0, -1e-6, 3e-4;
  s.flags = kFlagFilterInitialised | kFlagMeasurementUsed;
  s.has_measurement = true;
  s.tags_used = 6;
  s.nis = 2.0;
  s.nis_valid = true;
  s.tracking_state = kTrackingTracked;
  s.reinitialisations = 257;
  return s;
}

TEST(MavlinkOdometry, UpperTriangleIndexPutsTheDiagonalWhereCommonXmlSays) {
  // Row-major upper triangle of a 6x6: the diagonal at 0, 6, 11, 15, 18, 20.
  const int diag[6] = {0, 6, 11, 15, 18, 20};
  for (int i = 0; i < 6; ++i) EXPECT_EQ(mavlinkUpperTriangleIndex(i, i), diag[i]);
  EXPECT_EQ(mavlinkUpperTriangleIndex(3, 5), 17);
  EXPECT_EQ(mavlinkUpperTriangleIndex(5, 5) + 1, kMavlinkCovarianceSize);
}

TEST(MavlinkOdometry, CarriesTheQuaternionOfAttitudeQuaternionAndTheFilterCovariance) {
  const AttitudeSample s = filteredSample();
  const MavlinkOdometry m = mavlinkOdometryFromSample(s);
  const MavlinkAttitudeQuaternion aq = mavlinkAttitudeQuaternionFromSample(s);
  EXPECT_EQ(m.q[0], aq.q1);
  EXPECT_EQ(m.q[1], aq.q2);
  EXPECT_EQ(m.q[2], aq.q3);
  EXPECT_EQ(m.q[3], aq.q4);
  EXPECT_EQ(m.rollspeed, aq.rollspeed);
  EXPECT_EQ(m.yawspeed, aq.yawspeed);
  EXPECT_EQ(m.time_usec, 123'460'789u);  // mid-exposure, not the raw capture stamp
  EXPECT_TRUE(std::isnan(m.x) && std::isnan(m.y) && std::isnan(m.z));
  EXPECT_TRUE(std::isnan(m.vx) && std::isnan(m.vy) && std::isnan(m.vz));
  for (int r = 0; r < 6; ++r) {
    for (int c = r; c < 6; ++c) {
      const auto i = static_cast<std::size_t>(mavlinkUpperTriangleIndex(r, c));
      if (r < 3) {  // every entry that involves position or linear velocity is unknown
        EXPECT_TRUE(std::isnan(m.pose_covariance[i])) << r << "," << c;
        EXPECT_TRUE(std::isnan(m.velocity_covariance[i])) << r << "," << c;
      } else {
        EXPECT_EQ(m.pose_covariance[i], static_cast<float>(s.attitude_covariance(r - 3, c - 3)));
        EXPECT_EQ(m.velocity_covariance[i], static_cast<float>(s.rate_covariance(r - 3, c - 3)));
      }
    }
  }
  EXPECT_EQ(m.frame_id, kMavFrameLocalFrd);
  EXPECT_EQ(m.child_frame_id, kMavFrameBodyFrd);
  EXPECT_EQ(m.estimator_type, kMavEstimatorTypeVision);
  EXPECT_EQ(m.reset_counter, 1);  // 257 re-initialisations, modulo 256
  EXPECT_EQ(m.quality, 100);
}

TEST(MavlinkOdometry, FrameHasTheCommonXmlLayoutAndChecksum) {
  MavlinkEncoder enc(1, 197);
  Frame f{};
  const AttitudeSample s = filteredSample();
  const MavlinkOdometry m = mavlinkOdometryFromSample(s);
  const std::size_t n = enc.encode(m, f);
  ASSERT_EQ(f[1], 233);  // quality (the last extension) is not zero: nothing truncated
  EXPECT_EQ(n, 10u + 233u + 2u);
  EXPECT_EQ(f[7] | (f[8] << 8) | (f[9] << 16), 331);
  EXPECT_TRUE(checksumOk(f, n, 91));
  EXPECT_EQ(u64At(f, 0), m.time_usec);
  EXPECT_TRUE(std::isnan(floatAt(f, 8)));                          // x
  EXPECT_EQ(floatAt(f, 20), m.q[0]);                               // q[4] after x, y, z
  EXPECT_EQ(floatAt(f, 48), m.rollspeed);                          // after vx, vy, vz
  EXPECT_EQ(floatAt(f, 60 + 4 * 15), m.pose_covariance[15]);       // roll variance
  EXPECT_EQ(floatAt(f, 144 + 4 * 20), m.velocity_covariance[20]);  // r variance
  EXPECT_EQ(f[10 + 228], kMavFrameLocalFrd);
  EXPECT_EQ(f[10 + 229], kMavFrameBodyFrd);
  EXPECT_EQ(f[10 + 230], 1);  // reset_counter
  EXPECT_EQ(f[10 + 231], kMavEstimatorTypeVision);
  EXPECT_EQ(f[10 + 232], 100);
}

TEST(MavlinkOdometry, QualityFallsWithTheNisAndForOneTagSearchingOrNoMeasurement) {
  AttitudeSample s = filteredSample();
  EXPECT_EQ(odometryQuality(s), 100);
  s.nis = 7.8147 * 2;  // twice the 95 % point
  EXPECT_EQ(odometryQuality(s), 50);
  s.nis = 1e9;  // never below 1 while measured
  EXPECT_EQ(odometryQuality(s), 1);
  s = filteredSample();
  s.tags_used = 1;
  EXPECT_EQ(odometryQuality(s), 50);
  s.tracking_state = kTrackingSearching;
  EXPECT_EQ(odometryQuality(s), 40);
  s = filteredSample();
  s.has_measurement = false;
  EXPECT_EQ(odometryQuality(s), 1);
  s.flags = 0;
  EXPECT_EQ(odometryQuality(s), 0);
}

TEST(MavlinkTimesyncAndSystemTime, EncodeTheCommonXmlFields) {
  MavlinkEncoder enc(3, 197);
  Frame f{};
  MavlinkSystemTime st;
  st.time_unix_usec = 1'765'000'000'123'456ull;
  st.time_boot_ms = 0x12345678;
  std::size_t n = enc.encode(st, f);
  EXPECT_EQ(n, 10u + 12u + 2u);
  EXPECT_EQ(f[7], 2);
  EXPECT_TRUE(checksumOk(f, n, 137));
  EXPECT_EQ(u64At(f, 0), st.time_unix_usec);
  MavlinkTimesync ts;
  ts.tc1 = 5'000'000'000'123;
  ts.ts1 = -7;
  ts.target_system = 255;
  ts.target_component = 190;
  n = enc.encode(ts, f);
  EXPECT_EQ(n, 10u + 18u + 2u);
  EXPECT_EQ(f[7], 111);
  EXPECT_TRUE(checksumOk(f, n, 34));
  EXPECT_EQ(static_cast<std::int64_t>(u64At(f, 0)), ts.tc1);
  EXPECT_EQ(static_cast<std::int64_t>(u64At(f, 8)), ts.ts1);
  EXPECT_EQ(f[10 + 16], 255);
  EXPECT_EQ(f[10 + 17], 190);
}

TEST(MavlinkParser, ReturnsCheckedMessagesFromAStreamAndSkipsDamagedOrUnknownOnes) {
  MavlinkEncoder enc(9, 42);
  std::vector<std::uint8_t> stream = {0x00, 0x13, 0x77};  // junk before the first frame
  Frame f{};
  MavlinkTimesync request;
  request.ts1 = 0x0123456789ABCDEF;  // tc1 = 0: a request; the extensions truncate away
  std::size_t n = enc.encode(request, f);
  EXPECT_EQ(f[1], 16);
  std::vector<std::uint8_t> damaged(f.begin(), f.begin() + static_cast<long>(n));
  damaged[12] ^= 0x40;
  stream.insert(stream.end(), damaged.begin(), damaged.end());
  n = enc.encode(request, f);
  stream.insert(stream.end(), f.begin(), f.begin() + static_cast<long>(n));
  // A v1 frame of TIMESYNC, built by hand: FE len seq sys comp msgid payload crc.
  std::vector<std::uint8_t> v1 = {0xFE, 16, 5, 255, 190, 111};
  for (int i = 0; i < 8; ++i) v1.push_back(0);
  for (int i = 0; i < 8; ++i) v1.push_back(static_cast<std::uint8_t>(request.ts1 >> (8 * i)));
  std::uint8_t extra = kMavlinkCrcExtraTimesync;
  std::uint16_t crc = crcX25({v1.data() + 1, v1.size() - 1});
  crc = crcX25({&extra, 1}, crc);
  v1.push_back(static_cast<std::uint8_t>(crc));
  v1.push_back(static_cast<std::uint8_t>(crc >> 8));
  stream.insert(stream.end(), v1.begin(), v1.end());
  std::vector<std::uint8_t> unknown = {0xFD, 1, 0, 0, 0, 1, 1, 44, 0, 0, 7, 0, 0};  // MISSION_COUNT
  stream.insert(stream.end(), unknown.begin(), unknown.end());

  MavlinkParser parser;
  std::vector<MavlinkMessage> got;
  for (const std::uint8_t b : stream)
    if (parser.push(b)) got.push_back(parser.message());
  ASSERT_EQ(got.size(), 2u);  // the good v2 frame and the v1 frame
  const MavlinkMessage& v2m = got[got.size() - 2];
  EXPECT_EQ(v2m.msgid, kMavlinkMsgTimesync);
  EXPECT_EQ(v2m.sysid, 9);
  EXPECT_EQ(v2m.compid, 42);
  EXPECT_EQ(decodeMavlinkTimesync(v2m).ts1, request.ts1);
  EXPECT_EQ(decodeMavlinkTimesync(v2m).tc1, 0);
  EXPECT_EQ(decodeMavlinkTimesync(v2m).target_system, 0);  // truncated extension reads as 0
  const MavlinkMessage& v1m = got.back();
  EXPECT_EQ(v1m.sysid, 255);
  EXPECT_EQ(v1m.compid, 190);
  EXPECT_EQ(decodeMavlinkTimesync(v1m).ts1, request.ts1);
  EXPECT_EQ(parser.crcErrors(), 1u);
  EXPECT_EQ(parser.unknownMessages(), 1u);
}

TEST(Mavlink, SequenceWrapsAt256AndRefusesSmallBuffers) {
  MavlinkEncoder enc(1, 1);
  Frame f{};
  for (int i = 0; i < 256; ++i) ASSERT_GT(enc.encode(MavlinkHeartbeat{}, f), 0u);
  EXPECT_EQ(enc.nextSequence(), 0);
  std::array<std::uint8_t, 20> small{};
  EXPECT_EQ(enc.encode(MavlinkHeartbeat{}, small), 0u);
  EXPECT_EQ(enc.nextSequence(), 0);
}

}  // namespace
}  // namespace tagtruth::core
