// The CSV log (DESIGN.md "Interfaces users see"; README.md): a header row, then
// one row per frame.
//
// Columns: the DESIGN.md set, with utc_s beside t_s
//   frame,t_s,utc_s,roll_deg,pitch_deg,yaw_deg,p_dps,q_dps,r_dps,sigma_roll_deg,
//   sigma_pitch_deg,sigma_yaw_deg,meas_roll_deg,meas_pitch_deg,meas_yaw_deg,tags,outlier
// then roll_rate_dps,pitch_rate_dps,yaw_rate_dps,sigma_p_dps,sigma_q_dps,sigma_r_dps,
// reproj_rms_px,flags,nis,meas_sigma_roll_deg,meas_sigma_pitch_deg,meas_sigma_yaw_deg,
// then the detector's: tags_tracked (tags found where the filter predicted them),
// full_search (1: a full-frame search ran), tracking (searching, tracked, lost), empty in
// rows written without them (replay --smooth's smoothed log).
// pivot_state,pivot_prior (pivot_state: 0 learning the air bearing's pivot, 1 locked, 2
// moved -- the camera moved or the testbed was bumped; pivot_prior: 1 when this frame's
// pose used the pivot prior).
// Filtered columns are empty until the filter is initialised; meas_*, reproj_rms_px and
// meas_sigma_* are empty when the frame gave no measurement; nis (the measurement's
// normalised innovation squared against the prediction) when there was no prediction.
//
// Rows are formatted with snprintf into a fixed line buffer and fwrite()n through a
// stdio buffer set up in open(): writing a row allocates nothing. Nothing recorded is lost
// to a kill: to a file, the buffer goes to the kernel once kFlushIntervalNs has passed since
// the last flush (checked at every row and by flushIfDue() when frames stop), so SIGKILL
// or a power cut of the process loses at most about the last second; to a pipe, a
// terminal or a socket, every row goes out as it is written (line buffering).
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "tagtruth/core/estimation/attitude_sample.hpp"

namespace tagtruth::firmware {

// The tracking detector's columns of one row (tracking/tag_tracker.hpp).
struct CsvDetectionColumns {
  int tags_tracked = 0;
  bool full_search = false;
  const char* tracking = "";  // trackingStateName()
};

// The smoothed columns of `replay --smooth` (and of the live fixed-lag smoother):
// smoothed_roll_deg .. smoothed_sigma_r_dps, smoothed_outlier, after the columns above.
struct SmoothedColumns {
  bool valid = false;
  core::Euler321 attitude;
  core::Vec3 body_rates = core::Vec3::Zero();
  core::Vec3 sigma_attitude = core::Vec3::Zero();
  core::Vec3 sigma_body_rates = core::Vec3::Zero();
  bool outlier = false;
};

class CsvLog {
 public:
  CsvLog() = default;
  ~CsvLog();
  CsvLog(const CsvLog&) = delete;
  CsvLog& operator=(const CsvLog&) = delete;

  // Creates (truncates) path and writes the header (with the smoothed columns when
  // smoothed). False with a message on failure.
  [[nodiscard]] bool open(const std::string& path, std::string& error, bool smoothed = false);
  // Writes to an already open stream (not closed by this object).
  void attach(std::FILE* stream);

  // frame: the image file name (replay), or nullptr to print sample.sequence. t_s: the
  // capture time in seconds; utc_s: the same instant in Unix seconds (NaN: unknown, the
  // cell is left empty; timebase/wall_clock_mapping.hpp).
  // smoothed: this row's smoothed columns (a log opened with smoothed = true; null leaves
  // them empty).
  // detection: the tracking columns; nullptr leaves them empty.
  void write(const char* frame, double t_s, double utc_s, const core::AttitudeSample& sample,
             const SmoothedColumns* smoothed = nullptr,
             const CsvDetectionColumns* detection = nullptr);
  void flush();
  // Flushes when kFlushIntervalNs has passed since the last flush (always to a pipe).
  void flushIfDue();
  void close();

  static constexpr std::int64_t kFlushIntervalNs = 500'000'000;

  [[nodiscard]] bool isOpen() const { return file_ != nullptr; }
  [[nodiscard]] std::uint64_t rows() const { return rows_; }
  // A write failed (disk full, ...) since open(); reported once on stderr.
  [[nodiscard]] bool writeFailed() const { return write_failed_; }

  static const char* header();
  static const char* smoothedHeader();  // header() with the smoothed columns

 private:
  void put(const char* data, std::size_t n);
  void setBuffering();

  std::FILE* file_ = nullptr;
  bool owned_ = false;
  std::string path_;
  std::vector<char> stdio_buffer_;
  char line_[1024] = {};
  std::uint64_t rows_ = 0;
  bool write_failed_ = false;
  bool smoothed_ = false;
  bool line_buffered_ = false;
  std::int64_t last_flush_ns_ = 0;  // CLOCK_MONOTONIC
};

}  // namespace tagtruth::firmware
