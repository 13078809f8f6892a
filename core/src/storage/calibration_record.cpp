#include "tagtruth/core/storage/calibration_record.hpp"

#include <bit>
#include <cmath>
#include <cstring>

#include "tagtruth/core/wire/little_endian.hpp"

namespace tagtruth::core {

namespace {

constexpr std::uint16_t kFlagHasExtrinsics = 1u << 0;
constexpr std::uint16_t kFlagHasIntrinsics = 1u << 1;
constexpr std::uint16_t kFlagHasPivot = 1u << 2;
constexpr std::uint16_t kVersionWithoutPivot = 1;
// A pivot farther than this from the camera or the body origin is not one (metres).
constexpr double kMaxPivotDistanceM = 100.0;
// R_IC must be a rotation to this tolerance (the solver's output is exact to ~1e-15).
constexpr double kRotationTolerance = 1e-6;

// Little-endian writer into a caller's buffer; remembers overflow instead of failing
// at every call.
class Writer {
 public:
  explicit Writer(std::span<std::uint8_t> out) : out_(out) {}
  void u8(std::uint8_t v) { bytes(&v, 1); }
  void u16(std::uint16_t v) { uint(v); }
  void i32(std::int32_t v) { uint(static_cast<std::uint32_t>(v)); }
  void i64(std::int64_t v) { uint(static_cast<std::uint64_t>(v)); }
  void f64(double v) { uint(std::bit_cast<std::uint64_t>(v)); }
  void text(const RecordText& t) {
    const std::size_t n = t.length();
    u8(static_cast<std::uint8_t>(n));
    bytes(reinterpret_cast<const std::uint8_t*>(t.c_str()), n);
  }
  [[nodiscard]] bool overflow() const { return overflow_; }
  [[nodiscard]] std::size_t size() const { return pos_; }

 private:
  template <typename U>
  void uint(U v) {
    std::uint8_t b[sizeof(U)];
    storeLe(b, v);
    bytes(b, sizeof(U));
  }
  void bytes(const std::uint8_t* p, std::size_t n) {
    if (overflow_ || out_.size() - pos_ < n) {
      overflow_ = true;
      return;
    }
    std::memcpy(out_.data() + pos_, p, n);
    pos_ += n;
  }
  std::span<std::uint8_t> out_;
  std::size_t pos_ = 0;
  bool overflow_ = false;
};

class Reader {
 public:
  explicit Reader(std::span<const std::uint8_t> in) : in_(in) {}
  std::uint8_t u8() { return uint<std::uint8_t>(); }
  std::uint16_t u16() { return uint<std::uint16_t>(); }
  std::int32_t i32() { return static_cast<std::int32_t>(uint<std::uint32_t>()); }
  std::int64_t i64() { return static_cast<std::int64_t>(uint<std::uint64_t>()); }
  double f64() { return std::bit_cast<double>(uint<std::uint64_t>()); }
  void text(RecordText& t) {
    const std::size_t n = u8();
    t.chars.fill('\0');
    if (n >= kRecordTextCapacity) {
      bad_ = true;
      return;
    }
    if (truncated_ || in_.size() - pos_ < n) {
      truncated_ = true;
      return;
    }
    std::memcpy(t.chars.data(), in_.data() + pos_, n);
    pos_ += n;
  }
  [[nodiscard]] bool truncated() const { return truncated_; }
  [[nodiscard]] bool bad() const { return bad_; }

 private:
  template <typename U>
  U uint() {
    if (truncated_ || in_.size() - pos_ < sizeof(U)) {
      truncated_ = true;
      return 0;
    }
    const U v = loadLe<U>(in_.data() + pos_);
    pos_ += sizeof(U);
    return v;
  }
  std::span<const std::uint8_t> in_;
  std::size_t pos_ = 0;
  bool truncated_ = false;
  bool bad_ = false;
};

bool isRotation(const Mat3& R) {
  if (!R.allFinite()) return false;
  const Mat3 err = R * R.transpose() - Mat3::Identity();
  return err.cwiseAbs().maxCoeff() < kRotationTolerance &&
         std::abs(R.determinant() - 1.0) < kRotationTolerance;
}

// The covariance's upper triangle, row by row (21 numbers).
template <typename F>
void forUpperTriangle(F f) {
  for (int i = 0; i < 6; ++i)
    for (int j = i; j < 6; ++j) f(i, j);
}

bool validPivot(const RecordPivot& p) {
  if (!p.p_B.allFinite() || !p.p_C.allFinite() || !p.cov.allFinite()) return false;
  if (p.p_B.norm() > kMaxPivotDistanceM || p.p_C.norm() > kMaxPivotDistanceM) return false;
  const Eigen::LLT<PoseCovariance> llt(p.cov);
  return llt.info() == Eigen::Success;
}

}  // namespace

bool RecordText::assign(const char* text) {
  chars.fill('\0');
  if (text == nullptr) return true;
  const std::size_t n = std::strlen(text);
  const std::size_t kept = n < kRecordTextCapacity - 1 ? n : kRecordTextCapacity - 1;
  std::memcpy(chars.data(), text, kept);
  return kept == n;
}

std::size_t RecordText::length() const {
  std::size_t n = 0;
  while (n < kRecordTextCapacity - 1 && chars[n] != '\0') ++n;
  return n;
}

const char* recordCodecStatusName(RecordCodecStatus s) {
  switch (s) {
    case RecordCodecStatus::kOk:
      return "ok";
    case RecordCodecStatus::kBufferTooSmall:
      return "buffer too small";
    case RecordCodecStatus::kTruncated:
      return "payload truncated";
    case RecordCodecStatus::kUnsupportedVersion:
      return "unsupported payload version";
    case RecordCodecStatus::kBadValue:
      return "invalid value in payload";
  }
  return "unknown";
}

RecordCodecStatus encodeCalibrationRecord(const CalibrationRecord& r, std::span<std::uint8_t> out,
                                          std::size_t& written) {
  written = 0;
  if (r.placement_count > kMaxRecordPlacements) return RecordCodecStatus::kBadValue;
  if (r.has_pivot && !validPivot(r.pivot)) return RecordCodecStatus::kBadValue;
  Writer w(out);
  w.u16(r.has_pivot ? kCalibrationPayloadVersion : kVersionWithoutPivot);
  std::uint16_t flags = 0;
  if (r.has_extrinsics) flags |= kFlagHasExtrinsics;
  if (r.has_intrinsics) flags |= kFlagHasIntrinsics;
  if (r.has_pivot) flags |= kFlagHasPivot;
  w.u16(flags);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) w.f64(r.R_IC(i, j));
  w.i32(r.intrinsics.width);
  w.i32(r.intrinsics.height);
  w.f64(r.intrinsics.fx);
  w.f64(r.intrinsics.fy);
  w.f64(r.intrinsics.cx);
  w.f64(r.intrinsics.cy);
  for (double d : r.intrinsics.distortion) w.f64(d);
  w.f64(r.rms_deg);
  w.i64(r.time_unix_s);
  w.u8(static_cast<std::uint8_t>(r.placement_count));
  for (std::size_t i = 0; i < r.placement_count; ++i) {
    const RecordPlacement& p = r.placements[i];
    w.f64(p.plate_attitude_deg.roll);
    w.f64(p.plate_attitude_deg.pitch);
    w.f64(p.plate_attitude_deg.yaw);
    w.f64(p.residual_deg);
    w.f64(p.loo_residual_deg);
    w.u16(p.frames);
    w.u16(p.tags);
  }
  w.text(r.camera);
  w.text(r.tool_version);
  w.text(r.intrinsics_source);
  if (r.has_pivot) {
    for (int i = 0; i < 3; ++i) w.f64(r.pivot.p_B[i]);
    for (int i = 0; i < 3; ++i) w.f64(r.pivot.p_C[i]);
    forUpperTriangle([&](int i, int j) { w.f64(r.pivot.cov(i, j)); });
    w.i64(r.pivot.learnt_unix_s);
    w.u16(r.pivot.frames);
  }
  if (w.overflow()) return RecordCodecStatus::kBufferTooSmall;
  written = w.size();
  return RecordCodecStatus::kOk;
}

RecordCodecStatus decodeCalibrationRecord(std::span<const std::uint8_t> payload,
                                          CalibrationRecord& r) {
  Reader in(payload);
  const std::uint16_t version = in.u16();
  if (in.truncated()) return RecordCodecStatus::kTruncated;
  // A newer tool may add fields at the end of the layout only by bumping the version; we
  // refuse versions we do not know rather than guess.
  if (version < kVersionWithoutPivot || version > kCalibrationPayloadVersion)
    return RecordCodecStatus::kUnsupportedVersion;
  const std::uint16_t flags = in.u16();
  r.has_extrinsics = (flags & kFlagHasExtrinsics) != 0;
  r.has_intrinsics = (flags & kFlagHasIntrinsics) != 0;
  r.has_pivot = version >= 2 && (flags & kFlagHasPivot) != 0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r.R_IC(i, j) = in.f64();
  r.intrinsics.width = in.i32();
  r.intrinsics.height = in.i32();
  r.intrinsics.fx = in.f64();
  r.intrinsics.fy = in.f64();
  r.intrinsics.cx = in.f64();
  r.intrinsics.cy = in.f64();
  for (double& d : r.intrinsics.distortion) d = in.f64();
  r.rms_deg = in.f64();
  r.time_unix_s = in.i64();
  r.placement_count = in.u8();
  if (r.placement_count > kMaxRecordPlacements) return RecordCodecStatus::kBadValue;
  for (std::size_t i = 0; i < r.placement_count; ++i) {
    RecordPlacement& p = r.placements[i];
    p.plate_attitude_deg.roll = in.f64();
    p.plate_attitude_deg.pitch = in.f64();
    p.plate_attitude_deg.yaw = in.f64();
    p.residual_deg = in.f64();
    p.loo_residual_deg = in.f64();
    p.frames = in.u16();
    p.tags = in.u16();
  }
  in.text(r.camera);
  in.text(r.tool_version);
  in.text(r.intrinsics_source);
  r.pivot = RecordPivot{};
  if (r.has_pivot) {
    for (int i = 0; i < 3; ++i) r.pivot.p_B[i] = in.f64();
    for (int i = 0; i < 3; ++i) r.pivot.p_C[i] = in.f64();
    forUpperTriangle([&](int i, int j) { r.pivot.cov(i, j) = r.pivot.cov(j, i) = in.f64(); });
    r.pivot.learnt_unix_s = in.i64();
    r.pivot.frames = in.u16();
  }
  if (in.truncated()) return RecordCodecStatus::kTruncated;
  if (in.bad()) return RecordCodecStatus::kBadValue;

  if (r.has_extrinsics && !isRotation(r.R_IC)) return RecordCodecStatus::kBadValue;
  if (r.has_intrinsics) {
    const CameraIntrinsics& K = r.intrinsics;
    const bool finite =
        std::isfinite(K.fx) && std::isfinite(K.fy) && std::isfinite(K.cx) && std::isfinite(K.cy);
    if (!finite || K.fx <= 0.0 || K.fy <= 0.0 || K.width <= 0 || K.height <= 0)
      return RecordCodecStatus::kBadValue;
    for (double d : K.distortion)
      if (!std::isfinite(d)) return RecordCodecStatus::kBadValue;
  }
  if (!std::isfinite(r.rms_deg)) return RecordCodecStatus::kBadValue;
  if (r.has_pivot && !validPivot(r.pivot)) return RecordCodecStatus::kBadValue;
  return RecordCodecStatus::kOk;
}

}  // namespace tagtruth::core
