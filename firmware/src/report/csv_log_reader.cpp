#include "report/csv_log_reader.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string_view>

namespace tagtruth::firmware {
namespace {

// Column indices into a row, -1 when absent.
struct Columns {
  int t_s = -1;
  int utc_s = -1;
  int attitude[3] = {-1, -1, -1};
  int rates[3] = {-1, -1, -1};
  int sigma[3] = {-1, -1, -1};
  int meas[3] = {-1, -1, -1};
  int tags = -1;
  int outlier = -1;
  int euler_rates[3] = {-1, -1, -1};
  int sigma_rates[3] = {-1, -1, -1};
  int reprojection = -1;
  int flags = -1;
};

// Fields of one line. A quoted field (RFC 4180: the CSV log quotes a frame file name
// holding a comma or a quote) is returned with its quotes; unquote() removes them.
}  // namespace

std::vector<std::string_view> splitCsvFields(std::string_view line) {
  std::vector<std::string_view> fields;
  std::size_t start = 0;
  bool quoted = false;
  for (std::size_t i = 0; i <= line.size(); ++i) {
    if (i < line.size() && line[i] == '"') quoted = !quoted;  // "" inside toggles twice
    if (i == line.size() || (line[i] == ',' && !quoted)) {
      fields.push_back(line.substr(start, i - start));
      start = i + 1;
    }
  }
  return fields;
}

std::string_view trimCsvField(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  return s;
}

bool parseCsvNumber(std::string_view field, double& value) {
  const std::string s(trimCsvField(field));
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  value = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && errno != ERANGE && std::isfinite(value);
}

std::vector<std::string_view> splitLines(std::string_view rest) {
  std::vector<std::string_view> lines;
  while (!rest.empty()) {
    const std::size_t nl = rest.find('\n');
    lines.push_back(nl == std::string_view::npos ? rest : rest.substr(0, nl));
    if (nl == std::string_view::npos) break;
    rest.remove_prefix(nl + 1);
  }
  return lines;
}

namespace {
std::string_view trim(std::string_view s) {
  return trimCsvField(s);
}
std::vector<std::string_view> splitFields(std::string_view line) {
  return splitCsvFields(line);
}
bool parseNumber(std::string_view field, double& value) {
  return parseCsvNumber(field, value);
}
}  // namespace

bool parseFlightLog(const std::string& text, const std::string& name, FlightLog& log,
                    std::string& error) {
  log = FlightLog{};
  const std::vector<std::string_view> lines = splitLines(text);
  if (lines.empty() || trim(lines[0]).empty()) {
    error = name + ":1: empty file (expected a header row starting with 'frame,t_s,...')";
    return false;
  }

  const std::vector<std::string_view> header = splitFields(trim(lines[0]));
  Columns c;
  auto find = [&](const char* column) {
    for (std::size_t i = 0; i < header.size(); ++i)
      if (trim(header[i]) == column) return static_cast<int>(i);
    return -1;
  };
  const char* kAxes[3] = {"roll", "pitch", "yaw"};
  const char* kRates[3] = {"p", "q", "r"};
  c.t_s = find("t_s");
  c.utc_s = find("utc_s");
  log.has_utc = c.utc_s >= 0;
  c.tags = find("tags");
  c.outlier = find("outlier");
  c.reprojection = find("reproj_rms_px");
  c.flags = find("flags");
  int smoothed[3] = {-1, -1, -1}, smoothed_rates[3] = {-1, -1, -1},
      smoothed_sigma[3] = {-1, -1, -1};
  for (int i = 0; i < 3; ++i) {
    const std::string axis = kAxes[i];
    const std::string rate = kRates[i];
    c.attitude[i] = find((axis + "_deg").c_str());
    c.sigma[i] = find(("sigma_" + axis + "_deg").c_str());
    c.meas[i] = find(("meas_" + axis + "_deg").c_str());
    c.rates[i] = find((rate + "_dps").c_str());
    c.euler_rates[i] = find((axis + "_rate_dps").c_str());
    c.sigma_rates[i] = find(("sigma_" + rate + "_dps").c_str());
    smoothed[i] = find(("smoothed_" + axis + "_deg").c_str());
    smoothed_rates[i] = find(("smoothed_" + rate + "_dps").c_str());
    smoothed_sigma[i] = find(("smoothed_sigma_" + axis + "_deg").c_str());
  }
  // The columns DESIGN.md promises in every log; the rest are optional.
  const std::pair<const char*, int> required[] = {{"t_s", c.t_s},
                                                  {"roll_deg", c.attitude[0]},
                                                  {"pitch_deg", c.attitude[1]},
                                                  {"yaw_deg", c.attitude[2]},
                                                  {"p_dps", c.rates[0]},
                                                  {"q_dps", c.rates[1]},
                                                  {"r_dps", c.rates[2]},
                                                  {"sigma_roll_deg", c.sigma[0]},
                                                  {"sigma_pitch_deg", c.sigma[1]},
                                                  {"sigma_yaw_deg", c.sigma[2]},
                                                  {"meas_roll_deg", c.meas[0]},
                                                  {"meas_pitch_deg", c.meas[1]},
                                                  {"meas_yaw_deg", c.meas[2]},
                                                  {"tags", c.tags},
                                                  {"outlier", c.outlier}};
  for (const auto& [column, index] : required) {
    if (index < 0) {
      error = name + ":1: header has no column '" + column + "'";
      return false;
    }
  }
  log.has_euler_rates = c.euler_rates[0] >= 0 && c.euler_rates[1] >= 0 && c.euler_rates[2] >= 0;
  log.has_sigma_rates = c.sigma_rates[0] >= 0 && c.sigma_rates[1] >= 0 && c.sigma_rates[2] >= 0;
  log.has_reprojection = c.reprojection >= 0;
  log.has_flags = c.flags >= 0;
  log.has_smoothed = true;
  for (int i = 0; i < 3; ++i)
    log.has_smoothed =
        log.has_smoothed && smoothed[i] >= 0 && smoothed_rates[i] >= 0 && smoothed_sigma[i] >= 0;

  log.rows.reserve(lines.size());
  for (std::size_t n = 1; n < lines.size(); ++n) {
    const std::string_view line = trim(lines[n]);
    const int line_no = static_cast<int>(n + 1);
    if (line.empty()) continue;  // blank lines (a trailing newline) carry nothing
    const std::vector<std::string_view> f = splitFields(line);
    const std::string where = name + ":" + std::to_string(line_no) + ": ";
    if (f.size() != header.size()) {
      error = where + "expected " + std::to_string(header.size()) + " fields, found " +
              std::to_string(f.size());
      return false;
    }
    auto number = [&](int index, double& value) {
      if (parseNumber(f[index], value)) return true;
      error = where + "column '" + std::string(trim(header[index])) + "': '" +
              std::string(trim(f[index])) + "' is not a number";
      return false;
    };
    LogRow row;
    row.line = line_no;
    if (!number(c.t_s, row.t_s)) return false;
    row.has_utc = log.has_utc && !trim(f[c.utc_s]).empty();
    if (row.has_utc && !number(c.utc_s, row.utc_s)) return false;
    // Filtered columns: all empty (filter not yet initialised) or all numbers.
    int filtered_cells = 0, empty_filtered = 0;
    for (int i = 0; i < 3; ++i)
      for (int index :
           {c.attitude[i], c.rates[i], c.sigma[i], log.has_euler_rates ? c.euler_rates[i] : -1,
            log.has_sigma_rates ? c.sigma_rates[i] : -1})
        if (index >= 0) {
          ++filtered_cells;
          empty_filtered += trim(f[index]).empty() ? 1 : 0;
        }
    if (empty_filtered != 0 && empty_filtered != filtered_cells) {
      error = where +
              "the filtered columns (roll_deg ... sigma_yaw_deg) must be all empty "
              "(filter not initialised) or all numbers";
      return false;
    }
    row.has_estimate = empty_filtered == 0;
    for (int i = 0; row.has_estimate && i < 3; ++i) {
      if (!number(c.attitude[i], row.attitude_deg[i]) ||
          !number(c.rates[i], row.body_rates_dps[i]) || !number(c.sigma[i], row.sigma_deg[i]))
        return false;
      if (log.has_euler_rates && !number(c.euler_rates[i], row.euler_rates_dps[i])) return false;
      if (log.has_sigma_rates && !number(c.sigma_rates[i], row.sigma_rates_dps[i])) return false;
    }
    // A frame without a measurement leaves all three meas_* cells empty.
    int empty_meas = 0;
    for (int i = 0; i < 3; ++i) empty_meas += trim(f[c.meas[i]]).empty() ? 1 : 0;
    if (empty_meas != 0 && empty_meas != 3) {
      error = where +
              "meas_roll_deg, meas_pitch_deg and meas_yaw_deg must be all empty or "
              "all numbers";
      return false;
    }
    row.has_measurement = empty_meas == 0;
    if (row.has_measurement)
      for (int i = 0; i < 3; ++i)
        if (!number(c.meas[i], row.measured_deg[i])) return false;
    double value = 0.0;
    if (!number(c.tags, value)) return false;
    row.tags = static_cast<int>(value);
    if (!number(c.outlier, value)) return false;
    if (value != 0.0 && value != 1.0) {
      error = where + "column 'outlier': expected 0 or 1, found '" +
              std::string(trim(f[c.outlier])) + "'";
      return false;
    }
    row.outlier = value == 1.0;
    if (log.has_reprojection) {
      // Empty when the frame had no measurement.
      if (!trim(f[c.reprojection]).empty() && !number(c.reprojection, row.reprojection_rms_px))
        return false;
    }
    if (log.has_flags) {
      if (!number(c.flags, value)) return false;
      row.flags = static_cast<std::uint32_t>(value);
    }
    if (log.has_smoothed) {
      int empty = 0;
      for (int i = 0; i < 3; ++i)
        for (int index : {smoothed[i], smoothed_rates[i], smoothed_sigma[i]})
          empty += trim(f[static_cast<std::size_t>(index)]).empty() ? 1 : 0;
      if (empty != 0 && empty != 9) {
        error = where + "the smoothed columns must be all empty or all numbers";
        return false;
      }
      row.has_smoothed_estimate = empty == 0;
      for (int i = 0; row.has_smoothed_estimate && i < 3; ++i)
        if (!number(smoothed[i], row.smoothed_deg[i]) ||
            !number(smoothed_rates[i], row.smoothed_rates_dps[i]) ||
            !number(smoothed_sigma[i], row.smoothed_sigma_deg[i]))
          return false;
    }
    if (!log.rows.empty() && row.t_s < log.rows.back().t_s) {
      error = where + "t_s goes backwards (" + std::string(trim(f[c.t_s])) + " after line " +
              std::to_string(log.rows.back().line) + ")";
      return false;
    }
    log.rows.push_back(row);
  }
  return true;
}

bool readFlightLog(const std::string& path, FlightLog& log, std::string& error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    error = path + ": cannot open: " + std::strerror(errno);
    return false;
  }
  std::ostringstream text;
  text << in.rdbuf();
  return parseFlightLog(text.str(), path, log, error);
}

}  // namespace tagtruth::firmware
