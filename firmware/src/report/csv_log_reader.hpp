// Reader for the loop's CSV log (DESIGN.md "CSV log"), for `tagtruth report`.
//
// Columns are found by name in the header, so logs with extra columns (Euler rates,
// body-rate sigmas, reprojection error, flags) or in another order read the same.
// Every bad input is reported with its file line and column name.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace tagtruth::firmware {

// One row of the log. Angles in degrees, rates in degrees per second.
struct LogRow {
  int line = 0;  // line in the file, for messages
  double t_s = 0.0;
  // utc_s (Unix seconds of the same instant); logs before it, and rows of sources with
  // their own time base, leave it out (has_utc false).
  bool has_utc = false;
  double utc_s = 0.0;
  // The filtered columns are empty until the filter is initialised.
  bool has_estimate = false;
  double attitude_deg[3] = {0, 0, 0};  // filtered roll, pitch, yaw
  double body_rates_dps[3] = {0, 0, 0};
  double sigma_deg[3] = {0, 0, 0};
  bool has_measurement = false;
  double measured_deg[3] = {0, 0, 0};
  int tags = 0;
  bool outlier = false;
  // Optional columns (has_* says whether the log carries them).
  double euler_rates_dps[3] = {0, 0, 0};
  double sigma_rates_dps[3] = {0, 0, 0};
  double reprojection_rms_px = 0.0;
  std::uint32_t flags = 0;
  // `replay --smooth` logs: the smoothed attitude, rates and sigma (has_smoothed_estimate
  // false where its cells are empty).
  bool has_smoothed_estimate = false;
  double smoothed_deg[3] = {0, 0, 0};
  double smoothed_rates_dps[3] = {0, 0, 0};
  double smoothed_sigma_deg[3] = {0, 0, 0};
};

struct FlightLog {
  std::vector<LogRow> rows;
  bool has_euler_rates = false;
  bool has_sigma_rates = false;
  bool has_reprojection = false;
  bool has_flags = false;
  bool has_smoothed = false;  // the smoothed_* columns are present
  bool has_utc = false;       // the utc_s column is present (cells may still be empty)
};

// CSV helpers shared with the other readers (compare/estimate_log.cpp).
// Fields of one line; a quoted field (RFC 4180) is returned with its quotes.
[[nodiscard]] std::vector<std::string_view> splitCsvFields(std::string_view line);
// Without surrounding blanks (and a trailing carriage return).
[[nodiscard]] std::string_view trimCsvField(std::string_view s);
// A finite number filling the whole field; false for "", "abc", "nan", "inf", 1e999.
[[nodiscard]] bool parseCsvNumber(std::string_view field, double& value);
// Lines of a text (without their '\n').
[[nodiscard]] std::vector<std::string_view> splitLines(std::string_view text);

// Reads the whole log. Returns false and fills `error` ("LOG.csv:12: column 'roll_deg':
// 'abc' is not a number") on the first bad line; `log` is then incomplete.
[[nodiscard]] bool readFlightLog(const std::string& path, FlightLog& log, std::string& error);

// Same, from text already in memory (`name` is used in messages).
[[nodiscard]] bool parseFlightLog(const std::string& text, const std::string& name, FlightLog& log,
                                  std::string& error);

}  // namespace tagtruth::firmware
