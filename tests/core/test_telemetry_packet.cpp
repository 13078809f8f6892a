#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

#include "tagtruth/core/wire/crc32.hpp"
#include "tagtruth/core/wire/telemetry_packet.hpp"

namespace tagtruth::core {
namespace {

using Bytes = std::vector<std::uint8_t>;

AttitudeSample makeSample() {
  AttitudeSample s;
  s.sequence = 0x0102030405060708ull;
  s.capture_time_ns = 1'234'567'891'234;
  s.send_time_ns = 1'234'569'000'999;
  s.attitude = {0.1, -0.2, 3.0};
  s.euler_rates = {0.01, 0.02, -0.03};
  s.body_rates = {-0.4, 0.5, 0.6};
  s.sigma_attitude = {1e-3, 2e-3, 3e-3};
  s.sigma_body_rates = {4e-3, 5e-3, 6e-3};
  s.q_IB = quaternionFromEuler321(s.attitude);
  s.flags = kFlagFilterInitialised | kFlagMeasurementUsed | kFlagCalibrated;
  s.tags_used = 3;
  return s;
}

Bytes encodeSample(const AttitudeSample& s, std::uint32_t seq, std::int64_t wall_offset_ns) {
  Bytes b(kTelemetryPacketSize);
  EXPECT_EQ(encodeTelemetry(telemetryFromSample(s, seq, wall_offset_ns), b), kTelemetryPacketSize);
  return b;
}

template <typename T>
T readLe(const Bytes& b, std::size_t off) {
  T v{};
  std::memcpy(&v, b.data() + off, sizeof(T));  // the test host is little-endian
  return v;
}

TEST(TelemetryPacket, LayoutMatchesTheDocumentedOffsets) {
  static_assert(std::endian::native == std::endian::little, "offset test reads host order");
  const AttitudeSample s = makeSample();
  const Bytes b = encodeSample(s, 77, 1'700'000'000'000'000'123);
  ASSERT_EQ(b.size(), 208u);
  EXPECT_EQ(b[0], 'T');
  EXPECT_EQ(b[1], 'G');
  EXPECT_EQ(b[2], 'T');
  EXPECT_EQ(b[3], 'R');
  EXPECT_EQ(readLe<std::uint16_t>(b, 4), 1);
  EXPECT_EQ(readLe<std::uint16_t>(b, 6), 208);
  EXPECT_EQ(readLe<std::uint32_t>(b, 8), 77u);
  EXPECT_EQ(readLe<std::uint32_t>(b, 12), s.flags);
  EXPECT_EQ(readLe<std::uint64_t>(b, 16), s.sequence);
  EXPECT_EQ(readLe<std::int64_t>(b, 24), 1'234'567'891);  // us, truncated
  EXPECT_EQ(readLe<std::int64_t>(b, 32), 1'234'569'000);
  EXPECT_EQ(readLe<std::int64_t>(b, 40), 1'700'000'000'000'000);
  EXPECT_EQ(readLe<double>(b, 48), 0.1);
  EXPECT_EQ(readLe<double>(b, 56), -0.2);
  EXPECT_EQ(readLe<double>(b, 64), 3.0);
  EXPECT_EQ(readLe<double>(b, 72), 0.01);
  EXPECT_EQ(readLe<double>(b, 88), -0.03);
  EXPECT_EQ(readLe<double>(b, 96), -0.4);
  EXPECT_EQ(readLe<double>(b, 112), 0.6);
  EXPECT_EQ(readLe<double>(b, 120), 1e-3);
  EXPECT_EQ(readLe<double>(b, 136), 3e-3);
  EXPECT_EQ(readLe<double>(b, 144), 4e-3);
  EXPECT_EQ(readLe<double>(b, 160), 6e-3);
  EXPECT_EQ(readLe<double>(b, 168), s.q_IB.w());
  EXPECT_EQ(readLe<double>(b, 176), s.q_IB.x());
  EXPECT_EQ(readLe<double>(b, 184), s.q_IB.y());
  EXPECT_EQ(readLe<double>(b, 192), s.q_IB.z());
  EXPECT_EQ(readLe<std::uint16_t>(b, 200), 3);
  EXPECT_EQ(readLe<std::uint16_t>(b, 202), 0);
  EXPECT_EQ(readLe<std::uint32_t>(b, 204), crc32({b.data(), 204}));
}

TEST(TelemetryPacket, DecodeRoundTripsEveryField) {
  const AttitudeSample s = makeSample();
  const Bytes b = encodeSample(s, 0xFFFFFFF0u, -5'000);
  TelemetryPacket p;
  ASSERT_EQ(decodeTelemetry(b, p), TelemetryDecodeStatus::kOk);
  EXPECT_EQ(p.sequence, 0xFFFFFFF0u);
  EXPECT_EQ(p.frame, s.sequence);
  EXPECT_EQ(p.flags, s.flags);
  EXPECT_EQ(p.capture_time_us, s.capture_time_ns / 1000);
  EXPECT_EQ(p.send_time_us, s.send_time_ns / 1000);
  EXPECT_EQ(p.wall_offset_us, -5);
  EXPECT_EQ(p.attitude, (std::array<double, 3>{0.1, -0.2, 3.0}));
  EXPECT_EQ(p.euler_rates, (std::array<double, 3>{0.01, 0.02, -0.03}));
  EXPECT_EQ(p.body_rates, (std::array<double, 3>{-0.4, 0.5, 0.6}));
  EXPECT_EQ(p.sigma_attitude, (std::array<double, 3>{1e-3, 2e-3, 3e-3}));
  EXPECT_EQ(p.sigma_body_rates, (std::array<double, 3>{4e-3, 5e-3, 6e-3}));
  EXPECT_EQ(p.q_IB[0], s.q_IB.w());
  EXPECT_EQ(p.q_IB[3], s.q_IB.z());
  EXPECT_EQ(p.tags_used, 3);
}

Bytes encodeV2(const AttitudeSample& s, std::uint32_t seq) {
  Bytes b(kTelemetryV2PacketSize);
  EXPECT_EQ(encodeTelemetry(telemetryFromSample(s, seq, 0, kTelemetryVersion2), b),
            kTelemetryV2PacketSize);
  return b;
}

AttitudeSample makeV2Sample() {
  AttitudeSample s = makeSample();
  s.mid_exposure_ns = s.capture_time_ns + 2'500'000;
  s.acquired_time_ns = s.send_time_ns - 812'000;
  s.attitude_covariance << 1e-6, 2e-7, 3e-7, 2e-7, 4e-6, 5e-7, 3e-7, 5e-7, 9e-6;
  s.nis = 2.75;
  s.nis_valid = true;
  s.tracking_state = kTrackingLost;
  s.pivot_state = 1;
  s.reinitialisations = 3;
  s.flags |= kFlagReinitialised | kFlagPivotMoved;
  return s;
}

TEST(TelemetryPacketV2, KeepsEveryVersion1FieldAtItsOffsetAndAppendsTheDocumentedOnes) {
  const AttitudeSample s = makeV2Sample();
  const Bytes v1 = encodeSample(s, 9, 0);
  const Bytes v2 = encodeV2(s, 9);
  EXPECT_EQ(readLe<std::uint16_t>(v2, 4), 2);
  EXPECT_EQ(readLe<std::uint16_t>(v2, 6), 280);
  // Bytes 8..201 are the same fields with the same values (the header differs only in
  // version and length).
  EXPECT_TRUE(std::equal(v1.begin() + 8, v1.begin() + 202, v2.begin() + 8));
  EXPECT_EQ(v2[202], kTrackingLost);
  EXPECT_EQ(v2[203], 1);
  EXPECT_EQ(readLe<std::int64_t>(v2, 204), s.mid_exposure_ns / 1000);
  EXPECT_EQ(readLe<double>(v2, 212), 1e-6);       // rr
  EXPECT_EQ(readLe<double>(v2, 212 + 8), 2e-7);   // rp
  EXPECT_EQ(readLe<double>(v2, 212 + 16), 3e-7);  // ry
  EXPECT_EQ(readLe<double>(v2, 212 + 24), 4e-6);  // pp
  EXPECT_EQ(readLe<double>(v2, 212 + 32), 5e-7);  // py
  EXPECT_EQ(readLe<double>(v2, 212 + 40), 9e-6);  // yy
  EXPECT_EQ(readLe<double>(v2, 260), 2.75);
  EXPECT_EQ(readLe<std::uint32_t>(v2, 268), 812u);
  EXPECT_EQ(readLe<std::uint32_t>(v2, 272), 3u);
  EXPECT_EQ(readLe<std::uint32_t>(v2, 276), crc32({v2.data(), 276}));
  EXPECT_EQ(readLe<std::uint32_t>(v2, 12) & kFlagReinitialised, kFlagReinitialised);
}

TEST(TelemetryPacketV2, DecodesBothVersionsAndMarksTheMissingNis) {
  AttitudeSample s = makeV2Sample();
  TelemetryPacket p;
  ASSERT_EQ(decodeTelemetry(encodeV2(s, 4), p), TelemetryDecodeStatus::kOk);
  EXPECT_EQ(p.version, 2);
  EXPECT_EQ(p.sequence, 4u);
  EXPECT_EQ(p.attitude_covariance[5], 9e-6);
  EXPECT_EQ(p.nis, 2.75);
  EXPECT_EQ(p.loop_latency_us, 812u);
  EXPECT_EQ(p.tracking_state, kTrackingLost);
  EXPECT_EQ(p.mid_exposure_us, s.mid_exposure_ns / 1000);
  s.nis_valid = false;
  ASSERT_EQ(decodeTelemetry(encodeV2(s, 5), p), TelemetryDecodeStatus::kOk);
  EXPECT_TRUE(std::isnan(p.nis));
  ASSERT_EQ(decodeTelemetry(encodeSample(s, 6, 0), p), TelemetryDecodeStatus::kOk);
  EXPECT_EQ(p.version, 1);
  EXPECT_EQ(p.mid_exposure_us, 0);  // not in version 1
  Bytes b = encodeV2(s, 7);
  b[270] ^= 0x01;
  EXPECT_EQ(decodeTelemetry(b, p), TelemetryDecodeStatus::kBadCrc);
  b = encodeV2(s, 7);
  b.resize(208);  // a version-2 packet cut to the length of version 1
  EXPECT_EQ(decodeTelemetry(b, p), TelemetryDecodeStatus::kBadLength);
  std::array<std::uint8_t, kTelemetryV2PacketSize - 1> small{};
  EXPECT_EQ(encodeTelemetry(telemetryFromSample(s, 0, 0, kTelemetryVersion2), small), 0u);
}

TEST(TelemetryPacket, EncodeRefusesASmallBuffer) {
  std::array<std::uint8_t, kTelemetryPacketSize - 1> small{};
  EXPECT_EQ(encodeTelemetry(TelemetryPacket{}, small), 0u);
}

TEST(TelemetryPacket, RejectsEachKindOfBadInputWithItsReason) {
  const Bytes good = encodeSample(makeSample(), 1, 0);
  TelemetryPacket p;
  Bytes b = good;
  b[0] ^= 0x20;
  EXPECT_EQ(decodeTelemetry(b, p), TelemetryDecodeStatus::kBadMagic);
  b = good;
  b[4] = 3;  // a version this decoder does not know
  EXPECT_EQ(decodeTelemetry(b, p), TelemetryDecodeStatus::kBadVersion);
  b = good;
  b[4] = 2;  // a version-1 body labelled version 2: too short for it
  EXPECT_EQ(decodeTelemetry(b, p), TelemetryDecodeStatus::kBadLength);
  b = good;
  b.resize(100);  // truncated
  EXPECT_EQ(decodeTelemetry(b, p), TelemetryDecodeStatus::kBadLength);
  b = good;
  b.push_back(0);  // trailing byte
  EXPECT_EQ(decodeTelemetry(b, p), TelemetryDecodeStatus::kBadLength);
  b = good;
  b[6] = 200;  // length field lies
  EXPECT_EQ(decodeTelemetry(b, p), TelemetryDecodeStatus::kBadLength);
  b = good;
  b[50] ^= 0x01;  // one bit of roll
  EXPECT_EQ(decodeTelemetry(b, p), TelemetryDecodeStatus::kBadCrc);
  EXPECT_EQ(decodeTelemetry(std::span<const std::uint8_t>{}, p), TelemetryDecodeStatus::kBadLength);
  EXPECT_EQ(decodeTelemetry(std::span<const std::uint8_t>(good.data(), 5), p),
            TelemetryDecodeStatus::kBadLength);
}

// Fuzz-style: one million random and mutated inputs, fixed seed. Every input that is
// not byte-for-byte a packet we encoded must be rejected, with a reason, and the
// decoder must never read outside the input (the sanitizer build checks that).
TEST(TelemetryPacket, FuzzRejectsRandomAndMutatedInputs) {
  std::mt19937_64 rng(20261212);
  constexpr int kInputs = 1'000'000;
  std::array<std::uint64_t, kTelemetryDecodeStatusCount> counts{};
  std::uint64_t accepted_originals = 0;
  std::uint64_t accepted_mutants = 0;
  AttitudeSample s = makeSample();
  Bytes good;
  Bytes input;
  input.reserve(600);
  TelemetryPacket p;
  for (int i = 0; i < kInputs; ++i) {
    if (i % 64 == 0) {  // a fresh valid packet now and then
      s.sequence = rng();
      s.attitude.roll = std::ldexp(static_cast<double>(rng() % 1000), -9);
      good = encodeSample(s, static_cast<std::uint32_t>(i), static_cast<std::int64_t>(rng() >> 2));
    }
    const unsigned mode = static_cast<unsigned>(rng() % 8);
    input = good;
    if (mode == 0) {  // garbage of any length
      input.resize(rng() % 520);
      for (auto& x : input) x = static_cast<std::uint8_t>(rng());
    } else if (mode == 1) {  // flip 1..8 random bits
      const int flips = 1 + static_cast<int>(rng() % 8);
      for (int k = 0; k < flips; ++k) {
        const std::size_t bit = rng() % (input.size() * 8);
        input[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
      }
    } else if (mode == 2) {  // truncate
      input.resize(rng() % input.size());
    } else if (mode == 3) {  // extend with junk
      const std::size_t extra = 1 + rng() % 64;
      for (std::size_t k = 0; k < extra; ++k) input.push_back(static_cast<std::uint8_t>(rng()));
    } else if (mode == 4) {  // overwrite a random byte range
      const std::size_t at = rng() % input.size();
      const std::size_t n = 1 + rng() % (input.size() - at);
      for (std::size_t k = 0; k < n; ++k) input[at + k] = static_cast<std::uint8_t>(rng());
    } else if (mode == 5) {  // another version, with a correct CRC (a real future packet)
      input[4] = static_cast<std::uint8_t>(3 + rng() % 250);
      const std::uint32_t c = crc32({input.data(), kTelemetryCrcOffset});
      std::memcpy(input.data() + kTelemetryCrcOffset, &c, 4);
    } else if (mode == 6) {  // the header of a packet, then garbage
      for (std::size_t k = 8; k < input.size(); ++k) input[k] = static_cast<std::uint8_t>(rng());
    }
    // mode 7: the valid packet unchanged
    const TelemetryDecodeStatus st = decodeTelemetry(input, p);
    ++counts[static_cast<std::size_t>(st)];
    if (st == TelemetryDecodeStatus::kOk) {
      if (input == good) {
        ++accepted_originals;
      } else {
        ++accepted_mutants;
      }
    }
  }
  std::printf(
      "decoder fuzz over %d inputs: ok %llu (all unmodified packets: %llu), "
      "bad length %llu, bad magic %llu, bad version %llu, bad CRC %llu, "
      "accepted mutants %llu\n",
      kInputs, static_cast<unsigned long long>(counts[0]),
      static_cast<unsigned long long>(accepted_originals),
      static_cast<unsigned long long>(counts[1]), static_cast<unsigned long long>(counts[2]),
      static_cast<unsigned long long>(counts[3]), static_cast<unsigned long long>(counts[4]),
      static_cast<unsigned long long>(accepted_mutants));
  EXPECT_EQ(accepted_mutants, 0u);
  EXPECT_EQ(counts[0], accepted_originals);
  // Every rejection reason is exercised, and unmodified packets (1 in 8) all pass.
  for (int k = 1; k < kTelemetryDecodeStatusCount; ++k) EXPECT_GT(counts[k], 1000u) << k;
  EXPECT_GT(accepted_originals, static_cast<std::uint64_t>(kInputs / 8 * 0.95));
}

}  // namespace
}  // namespace tagtruth::core
