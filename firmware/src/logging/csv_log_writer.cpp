#include "logging/csv_log_writer.hpp"

#include <sys/stat.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/posix/monotonic_ns.hpp"

namespace tagtruth::firmware {

namespace {

constexpr std::size_t kStdioBufferBytes = 64 * 1024;

// Appends to line at pos (bounded by cap); returns the new position.
std::size_t append(char* line, std::size_t pos, std::size_t cap, const char* fmt, double v) {
  if (pos >= cap) return pos;
  const int n = std::snprintf(line + pos, cap - pos, fmt, v);
  if (n < 0) return pos;
  return pos + static_cast<std::size_t>(n) < cap ? pos + static_cast<std::size_t>(n) : cap - 1;
}

std::size_t appendText(char* line, std::size_t pos, std::size_t cap, const char* text) {
  while (*text != '\0' && pos + 1 < cap) line[pos++] = *text++;
  line[pos] = '\0';
  return pos;
}

std::size_t appendUint(char* line, std::size_t pos, std::size_t cap, unsigned long long v) {
  char digits[24];
  char* d = digits + sizeof(digits) - 1;
  *d = '\0';
  do {
    *--d = static_cast<char>('0' + v % 10);
    v /= 10;
  } while (v != 0);
  return appendText(line, pos, cap, d);
}

// A CSV field: quoted (with doubled quotes) only when it contains , " or a line break.
std::size_t appendField(char* line, std::size_t pos, std::size_t cap, const char* text) {
  if (std::strpbrk(text, ",\"\r\n") == nullptr) return appendText(line, pos, cap, text);
  if (pos + 1 < cap) line[pos++] = '"';
  for (const char* c = text; *c != '\0' && pos + 2 < cap; ++c) {
    if (*c == '"') line[pos++] = '"';
    line[pos++] = *c;
  }
  if (pos + 1 < cap) line[pos++] = '"';
  line[pos] = '\0';
  return pos;
}

}  // namespace

namespace {
#define TAGTRUTH_CSV_COLUMNS                                                      \
  "frame,t_s,utc_s,roll_deg,pitch_deg,yaw_deg,p_dps,q_dps,r_dps,sigma_roll_deg,"  \
  "sigma_pitch_deg,sigma_yaw_deg,meas_roll_deg,meas_pitch_deg,meas_yaw_deg,tags," \
  "outlier,roll_rate_dps,pitch_rate_dps,yaw_rate_dps,sigma_p_dps,sigma_q_dps,"    \
  "sigma_r_dps,reproj_rms_px,flags,nis,meas_sigma_roll_deg,meas_sigma_pitch_deg," \
  "meas_sigma_yaw_deg,tags_tracked,full_search,tracking,pivot_state,pivot_prior"
constexpr const char* kHeader = TAGTRUTH_CSV_COLUMNS "\n";
constexpr const char* kSmoothedHeader = TAGTRUTH_CSV_COLUMNS
    ",smoothed_roll_deg,smoothed_pitch_deg,smoothed_yaw_deg,smoothed_p_dps,smoothed_q_dps,"
    "smoothed_r_dps,smoothed_sigma_roll_deg,smoothed_sigma_pitch_deg,smoothed_sigma_yaw_deg,"
    "smoothed_sigma_p_dps,smoothed_sigma_q_dps,smoothed_sigma_r_dps,smoothed_outlier\n";
#undef TAGTRUTH_CSV_COLUMNS
}  // namespace

const char* CsvLog::smoothedHeader() {
  return kSmoothedHeader;
}

const char* CsvLog::header() {
  return kHeader;
}

CsvLog::~CsvLog() {
  close();
}

bool CsvLog::open(const std::string& path, std::string& error, bool smoothed) {
  close();
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) {
    error = path + ": cannot create the CSV log: " + std::strerror(errno);
    return false;
  }
  path_ = path;
  owned_ = true;
  file_ = f;
  smoothed_ = smoothed;
  setBuffering();
  const char* h = smoothed ? smoothedHeader() : header();
  put(h, std::strlen(h));
  return true;
}

void CsvLog::attach(std::FILE* stream) {
  close();
  smoothed_ = false;
  file_ = stream;
  owned_ = false;
  path_ = "(stream)";
  setBuffering();
  put(header(), std::strlen(header()));
}

// A reader at the other end of a pipe (`| head`, a logger) sees each row as it is
// written (one write per row, as line buffering would); a file gets the 64 KiB buffer
// and the timed flush.
void CsvLog::setBuffering() {
  struct stat st {};
  line_buffered_ =
      ::fstat(::fileno(file_), &st) == 0 && !S_ISREG(st.st_mode) && !S_ISBLK(st.st_mode);
  if (owned_) {
    stdio_buffer_.assign(kStdioBufferBytes, '\0');
    std::setvbuf(file_, stdio_buffer_.data(), _IOFBF, stdio_buffer_.size());
  }
  last_flush_ns_ = posix::monotonicNs();
}

void CsvLog::put(const char* data, std::size_t n) {
  if (file_ == nullptr) return;
  if (std::fwrite(data, 1, n, file_) != n && !write_failed_) {
    write_failed_ = true;
    std::fprintf(stderr, "tagtruth: writing the CSV log %s failed: %s\n", path_.c_str(),
                 std::strerror(errno));
  }
}

void CsvLog::write(const char* frame, double t_s, double utc_s, const core::AttitudeSample& s,
                   const SmoothedColumns* smoothed, const CsvDetectionColumns* detection) {
  if (file_ == nullptr) return;
  constexpr std::size_t cap = sizeof(line_);
  char* l = line_;
  std::size_t p = 0;
  if (frame != nullptr) {
    p = appendField(l, p, cap, frame);
  } else {
    p = appendUint(l, p, cap, s.sequence);
  }
  p = append(l, p, cap, ",%.6f", t_s);
  p = std::isfinite(utc_s) ? append(l, p, cap, ",%.6f", utc_s) : appendText(l, p, cap, ",");
  const bool filtered = (s.flags & core::kFlagFilterInitialised) != 0;
  auto deg3 = [&](const core::Vec3& v, bool valid, const char* fmt) {
    for (int i = 0; i < 3; ++i)
      p = valid ? append(l, p, cap, fmt, core::rad2deg(v[i])) : appendText(l, p, cap, ",");
  };
  deg3(s.attitude.asVector(), filtered, ",%.4f");
  deg3(s.body_rates, filtered, ",%.4f");
  deg3(s.sigma_attitude, filtered, ",%.4f");
  deg3(s.measured.asVector(), s.has_measurement, ",%.4f");
  p = appendText(l, p, cap, ",");
  p = appendUint(l, p, cap, s.tags_used);
  p = appendText(l, p, cap, (s.flags & core::kFlagOutlierRejected) != 0 ? ",1" : ",0");
  deg3(s.euler_rates, filtered, ",%.4f");
  deg3(s.sigma_body_rates, filtered, ",%.4f");
  p = s.has_measurement ? append(l, p, cap, ",%.3f", s.reprojection_rms_px)
                        : appendText(l, p, cap, ",");
  p = appendText(l, p, cap, ",");
  p = appendUint(l, p, cap, s.flags);
  p = s.nis_valid ? append(l, p, cap, ",%.4g", s.nis) : appendText(l, p, cap, ",");
  deg3(s.meas_sigma, s.has_measurement, ",%.5f");
  if (detection != nullptr) {
    p = appendText(l, p, cap, ",");
    p = appendUint(l, p, cap, static_cast<std::uint64_t>(std::max(0, detection->tags_tracked)));
    p = appendText(l, p, cap, detection->full_search ? ",1," : ",0,");
    p = appendText(l, p, cap, detection->tracking);
  } else {
    p = appendText(l, p, cap, ",,,");
  }
  p = appendText(l, p, cap, ",");
  p = appendUint(l, p, cap, s.pivot_state);
  p = appendText(l, p, cap, (s.flags & core::kFlagPivotPrior) != 0 ? ",1" : ",0");
  if (smoothed_) {
    const bool ok = smoothed != nullptr && smoothed->valid;
    const SmoothedColumns none;
    const SmoothedColumns& c = ok ? *smoothed : none;
    deg3(c.attitude.asVector(), ok, ",%.4f");
    deg3(c.body_rates, ok, ",%.4f");
    deg3(c.sigma_attitude, ok, ",%.5f");
    deg3(c.sigma_body_rates, ok, ",%.4f");
    p = appendText(l, p, cap, smoothed == nullptr ? "," : (smoothed->outlier ? ",1" : ",0"));
  }
  p = appendText(l, p, cap, "\n");
  put(l, p);
  ++rows_;
  flushIfDue();
}

void CsvLog::flushIfDue() {
  if (file_ == nullptr) return;
  if (!line_buffered_ && posix::monotonicNs() - last_flush_ns_ < kFlushIntervalNs) return;
  flush();
}

void CsvLog::flush() {
  if (file_ != nullptr) last_flush_ns_ = posix::monotonicNs();
  if (file_ != nullptr && std::fflush(file_) != 0 && !write_failed_) {
    write_failed_ = true;
    std::fprintf(stderr, "tagtruth: writing the CSV log %s failed: %s\n", path_.c_str(),
                 std::strerror(errno));
  }
}

void CsvLog::close() {
  if (file_ == nullptr) return;
  flush();
  if (owned_ && std::fclose(file_) != 0 && !write_failed_) {
    write_failed_ = true;
    std::fprintf(stderr, "tagtruth: closing the CSV log %s failed: %s\n", path_.c_str(),
                 std::strerror(errno));
  }
  file_ = nullptr;
}

}  // namespace tagtruth::firmware
