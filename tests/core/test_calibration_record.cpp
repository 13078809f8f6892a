#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "tagtruth/core/storage/calibration_record.hpp"
#include "tagtruth/core/wire/little_endian.hpp"

using namespace tagtruth::core;

namespace {
CalibrationRecord sampleRecord() {
  CalibrationRecord r;
  r.has_extrinsics = true;
  r.R_IC = rotationFromEuler321({deg2rad(-118.25), deg2rad(7.5), deg2rad(33.125)});
  r.has_intrinsics = true;
  r.intrinsics.width = 1920;
  r.intrinsics.height = 1080;
  r.intrinsics.fx = 1400.25;
  r.intrinsics.fy = 1399.75;
  r.intrinsics.cx = 959.5;
  r.intrinsics.cy = 539.25;
  r.intrinsics.distortion = {-0.11, 0.07, 0.001, -0.002, -0.01};
  r.rms_deg = 0.0421;
  r.time_unix_s = 1765580000;
  r.placement_count = 6;
  for (std::size_t i = 0; i < 6; ++i) {
    r.placements[i].plate_attitude_deg = {0.0, 0.0, 60.0 * static_cast<double>(i)};
    r.placements[i].residual_deg = 0.01 * static_cast<double>(i + 1);
    r.placements[i].loo_residual_deg = 0.015 * static_cast<double>(i + 1);
    r.placements[i].frames = static_cast<std::uint16_t>(30 + i);
    r.placements[i].tags = 4;
  }
  (void)r.camera.assign("v4l2:/dev/video0 (HD Pro Webcam C920)");
  (void)r.tool_version.assign("tagtruth 0.1.0");
  (void)r.intrinsics_source.assign("/home/lab/camera_info.yaml");
  return r;
}
}  // namespace

TEST(CalibrationRecord, RoundTripsEveryField) {
  const CalibrationRecord in = sampleRecord();
  std::vector<std::uint8_t> buf(kMaxCalibrationPayloadBytes);
  std::size_t n = 0;
  ASSERT_EQ(encodeCalibrationRecord(in, buf, n), RecordCodecStatus::kOk);
  EXPECT_LT(n, kMaxCalibrationPayloadBytes);
  CalibrationRecord out;
  ASSERT_EQ(decodeCalibrationRecord(std::span(buf).first(n), out), RecordCodecStatus::kOk);
  EXPECT_TRUE(out.has_extrinsics);
  EXPECT_TRUE(out.has_intrinsics);
  EXPECT_EQ(out.R_IC, in.R_IC);  // bit-exact
  EXPECT_EQ(out.intrinsics.width, 1920);
  EXPECT_EQ(out.intrinsics.height, 1080);
  EXPECT_EQ(out.intrinsics.fx, 1400.25);
  EXPECT_EQ(out.intrinsics.cy, 539.25);
  EXPECT_EQ(out.intrinsics.distortion, in.intrinsics.distortion);
  EXPECT_EQ(out.rms_deg, 0.0421);
  EXPECT_EQ(out.time_unix_s, 1765580000);
  ASSERT_EQ(out.placement_count, 6u);
  EXPECT_EQ(out.placements[5].plate_attitude_deg.yaw, 300.0);
  EXPECT_EQ(out.placements[2].residual_deg, 0.03);
  EXPECT_EQ(out.placements[2].loo_residual_deg, 0.045);
  EXPECT_EQ(out.placements[3].frames, 33);
  EXPECT_EQ(out.placements[3].tags, 4);
  EXPECT_STREQ(out.camera.c_str(), "v4l2:/dev/video0 (HD Pro Webcam C920)");
  EXPECT_STREQ(out.tool_version.c_str(), "tagtruth 0.1.0");
  EXPECT_STREQ(out.intrinsics_source.c_str(), "/home/lab/camera_info.yaml");
}

TEST(CalibrationRecord, LayoutIsLittleEndianAndVersioned) {
  std::vector<std::uint8_t> buf(kMaxCalibrationPayloadBytes);
  std::size_t n = 0;
  ASSERT_EQ(encodeCalibrationRecord(sampleRecord(), buf, n), RecordCodecStatus::kOk);
  EXPECT_EQ(buf[0], 1);  // payload version 1, little-endian
  EXPECT_EQ(buf[1], 0);
  EXPECT_EQ(buf[2], 3);  // has extrinsics | has intrinsics
  // A future version is refused, not misread.
  buf[0] = kCalibrationPayloadVersion + 1;
  CalibrationRecord out;
  EXPECT_EQ(decodeCalibrationRecord(std::span(buf).first(n), out),
            RecordCodecStatus::kUnsupportedVersion);
}

namespace {
RecordPivot samplePivot() {
  RecordPivot p;
  p.p_B = Vec3(0.0012, -0.0031, 0.1875);
  p.p_C = Vec3(-0.25, 0.125, 1.6);
  // A covariance with correlations, as a learnt pivot's is: loose along the yaw axis.
  Eigen::Matrix<double, 6, 6> A;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j) A(i, j) = 1e-4 * std::cos(1.0 + i * 0.7 + j * j * 0.3);
  p.cov = A * A.transpose() + 1e-9 * PoseCovariance::Identity();
  p.cov(2, 2) += 4e-4;
  p.learnt_unix_s = 1765590000;
  p.frames = 256;
  return p;
}
}  // namespace

TEST(CalibrationRecord, PivotRoundTripsAsVersion2) {
  CalibrationRecord in = sampleRecord();
  in.has_pivot = true;
  in.pivot = samplePivot();
  std::vector<std::uint8_t> buf(kMaxCalibrationPayloadBytes);
  std::size_t n = 0;
  ASSERT_EQ(encodeCalibrationRecord(in, buf, n), RecordCodecStatus::kOk);
  EXPECT_EQ(buf[0], 2);
  EXPECT_EQ(buf[2], 7);  // has extrinsics | has intrinsics | has pivot
  CalibrationRecord out;
  ASSERT_EQ(decodeCalibrationRecord(std::span(buf).first(n), out), RecordCodecStatus::kOk);
  ASSERT_TRUE(out.has_pivot);
  EXPECT_EQ(out.pivot.p_B, in.pivot.p_B);  // bit-exact
  EXPECT_EQ(out.pivot.p_C, in.pivot.p_C);
  EXPECT_EQ(out.pivot.cov, in.pivot.cov);  // both triangles
  EXPECT_EQ(out.pivot.learnt_unix_s, 1765590000);
  EXPECT_EQ(out.pivot.frames, 256);
  EXPECT_EQ(out.R_IC, in.R_IC);  // version 1's fields still there
  EXPECT_STREQ(out.intrinsics_source.c_str(), "/home/lab/camera_info.yaml");

  // Without the pivot the record stays version 1, which an older tool reads.
  in.has_pivot = false;
  std::size_t n1 = 0;
  ASSERT_EQ(encodeCalibrationRecord(in, buf, n1), RecordCodecStatus::kOk);
  EXPECT_EQ(buf[0], 1);
  EXPECT_EQ(n1 + 8 * 27 + 8 + 2, n);
  ASSERT_EQ(decodeCalibrationRecord(std::span(buf).first(n1), out), RecordCodecStatus::kOk);
  EXPECT_FALSE(out.has_pivot);
}

TEST(CalibrationRecord, FullestRecordFitsThePayloadBound) {
  CalibrationRecord r = sampleRecord();
  r.placement_count = kMaxRecordPlacements;
  const std::string longest(kRecordTextCapacity - 1, 'x');
  (void)r.camera.assign(longest.c_str());
  (void)r.tool_version.assign(longest.c_str());
  (void)r.intrinsics_source.assign(longest.c_str());
  r.has_pivot = true;
  r.pivot = samplePivot();
  std::vector<std::uint8_t> buf(kMaxCalibrationPayloadBytes);
  std::size_t n = 0;
  ASSERT_EQ(encodeCalibrationRecord(r, buf, n), RecordCodecStatus::kOk);
  EXPECT_EQ(n, 1391u);
}

TEST(CalibrationRecord, BadPivotsAreRejected) {
  std::vector<std::uint8_t> buf(kMaxCalibrationPayloadBytes);
  std::size_t n = 0;
  CalibrationRecord r = sampleRecord();
  r.has_pivot = true;
  r.pivot = samplePivot();
  r.pivot.cov(3, 3) = -1.0;  // not a covariance
  EXPECT_EQ(encodeCalibrationRecord(r, buf, n), RecordCodecStatus::kBadValue);
  r.pivot = samplePivot();
  r.pivot.p_C.x() = std::numeric_limits<double>::infinity();
  EXPECT_EQ(encodeCalibrationRecord(r, buf, n), RecordCodecStatus::kBadValue);
  // Damaged on the way: a valid record whose stored covariance no longer is one.
  r.pivot = samplePivot();
  ASSERT_EQ(encodeCalibrationRecord(r, buf, n), RecordCodecStatus::kOk);
  const std::size_t first_variance = n - 2 - 8 - 21 * 8;  // cov(0, 0)
  storeLe(buf.data() + first_variance, std::bit_cast<std::uint64_t>(-1e-6));
  CalibrationRecord out;
  EXPECT_EQ(decodeCalibrationRecord(std::span(buf).first(n), out), RecordCodecStatus::kBadValue);
  // Every truncation of the pivot block is caught too.
  ASSERT_EQ(encodeCalibrationRecord(r, buf, n), RecordCodecStatus::kOk);
  for (std::size_t len = n - 226; len < n; ++len)
    EXPECT_EQ(decodeCalibrationRecord(std::span(buf).first(len), out),
              RecordCodecStatus::kTruncated)
        << len;
}

TEST(CalibrationRecord, TruncatedPayloadsAreRejectedAtEveryLength) {
  std::vector<std::uint8_t> buf(kMaxCalibrationPayloadBytes);
  std::size_t n = 0;
  ASSERT_EQ(encodeCalibrationRecord(sampleRecord(), buf, n), RecordCodecStatus::kOk);
  for (std::size_t len = 0; len < n; ++len) {
    CalibrationRecord out;
    EXPECT_NE(decodeCalibrationRecord(std::span(buf).first(len), out), RecordCodecStatus::kOk)
        << len;
  }
}

TEST(CalibrationRecord, BadValuesAreRejected) {
  std::vector<std::uint8_t> buf(kMaxCalibrationPayloadBytes);
  std::size_t n = 0;
  CalibrationRecord r = sampleRecord();
  r.R_IC(0, 0) *= 1.01;  // not a rotation
  ASSERT_EQ(encodeCalibrationRecord(r, buf, n), RecordCodecStatus::kOk);
  CalibrationRecord out;
  EXPECT_EQ(decodeCalibrationRecord(std::span(buf).first(n), out), RecordCodecStatus::kBadValue);
  r = sampleRecord();
  r.intrinsics.fx = std::numeric_limits<double>::quiet_NaN();
  ASSERT_EQ(encodeCalibrationRecord(r, buf, n), RecordCodecStatus::kOk);
  EXPECT_EQ(decodeCalibrationRecord(std::span(buf).first(n), out), RecordCodecStatus::kBadValue);
  r = sampleRecord();
  r.placement_count = kMaxRecordPlacements + 1;
  EXPECT_EQ(encodeCalibrationRecord(r, buf, n), RecordCodecStatus::kBadValue);
  std::vector<std::uint8_t> tiny(16);
  EXPECT_EQ(encodeCalibrationRecord(sampleRecord(), tiny, n), RecordCodecStatus::kBufferTooSmall);
}

TEST(CalibrationRecord, IntrinsicsOnlyRecordSkipsTheRotationCheck) {
  CalibrationRecord r;
  r.has_intrinsics = true;
  r.R_IC = Mat3::Zero();  // meaningless without extrinsics
  std::vector<std::uint8_t> buf(kMaxCalibrationPayloadBytes);
  std::size_t n = 0;
  ASSERT_EQ(encodeCalibrationRecord(r, buf, n), RecordCodecStatus::kOk);
  CalibrationRecord out;
  ASSERT_EQ(decodeCalibrationRecord(std::span(buf).first(n), out), RecordCodecStatus::kOk);
  EXPECT_FALSE(out.has_extrinsics);
  EXPECT_TRUE(out.has_intrinsics);
}

TEST(RecordText, TruncatesLongTextSafely) {
  RecordText t;
  const std::string longer(200, 'x');
  EXPECT_FALSE(t.assign(longer.c_str()));
  EXPECT_EQ(t.length(), kRecordTextCapacity - 1);
  EXPECT_TRUE(t.assign("short"));
  EXPECT_STREQ(t.c_str(), "short");
}
