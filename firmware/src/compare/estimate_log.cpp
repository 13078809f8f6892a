#include "compare/estimate_log.hpp"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "report/csv_log_reader.hpp"

namespace tagtruth::firmware {

namespace {

std::vector<std::string> splitNames(const std::string& list) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= list.size()) {
    const std::size_t comma = list.find(',', start);
    const std::size_t end = comma == std::string::npos ? list.size() : comma;
    out.emplace_back(trimCsvField(std::string_view(list).substr(start, end - start)));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

std::string formatNumber(double v) {
  char text[64];
  std::snprintf(text, sizeof text, "%.9g", v);
  return text;
}

std::string formatTime(double t) {
  char text[64];
  std::snprintf(text, sizeof text, "%.6f", t);
  return text;
}

bool readText(const std::string& path, std::string& text, std::string& error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    error = path + ": cannot open: " + std::strerror(errno);
    return false;
  }
  std::ostringstream s;
  s << in.rdbuf();
  text = s.str();
  return true;
}

// One data row of a log: its time and the named columns' values, in their order.
struct TimedRow {
  double t_s = 0.0;
  int line = 0;
  double v[4] = {0, 0, 0, 0};
};

// The rows of a CSV with a header row: the time column and up to four value columns, by
// name. error: "NAME:LINE: ..." for a missing column, a cell that is not a finite number
// or a time that does not increase.
bool parseTimedRows(const std::string& text, const std::string& name,
                    const std::string& time_column, const std::vector<std::string>& columns,
                    std::vector<TimedRow>& rows, std::string& error) {
  rows.clear();
  const std::vector<std::string_view> lines = splitLines(text);
  if (lines.empty() || trimCsvField(lines[0]).empty()) {
    error = name + ":1: empty file (expected a header row naming the columns)";
    return false;
  }
  const std::vector<std::string_view> header = splitCsvFields(trimCsvField(lines[0]));
  auto find = [&](const std::string& column, int& index) {
    for (std::size_t i = 0; i < header.size(); ++i)
      if (trimCsvField(header[i]) == column) {
        index = static_cast<int>(i);
        return true;
      }
    std::string names;
    for (std::size_t i = 0; i < header.size(); ++i)
      names += (i ? ", " : "") + std::string(trimCsvField(header[i]));
    error = name + ":1: no column '" + column + "' in the header (it has: " + names + ")";
    return false;
  };
  int time_index = -1;
  if (!find(time_column, time_index)) return false;
  std::vector<int> value_index(columns.size(), -1);
  for (std::size_t k = 0; k < columns.size(); ++k)
    if (!find(columns[k], value_index[k])) return false;

  rows.reserve(lines.size());
  for (std::size_t n = 1; n < lines.size(); ++n) {
    const std::string_view line = trimCsvField(lines[n]);
    if (line.empty()) continue;
    const std::string where = name + ":" + std::to_string(n + 1) + ": ";
    const std::vector<std::string_view> f = splitCsvFields(line);
    if (f.size() != header.size()) {
      error = where + "expected " + std::to_string(header.size()) + " fields, found " +
              std::to_string(f.size());
      return false;
    }
    auto number = [&](int index, double& v) {
      if (parseCsvNumber(f[static_cast<std::size_t>(index)], v)) return true;
      error = where + "column '" +
              std::string(trimCsvField(header[static_cast<std::size_t>(index)])) + "': '" +
              std::string(trimCsvField(f[static_cast<std::size_t>(index)])) +
              "' is not a finite number";
      return false;
    };
    TimedRow r;
    r.line = static_cast<int>(n + 1);
    if (!number(time_index, r.t_s)) return false;
    for (std::size_t k = 0; k < value_index.size() && k < 4; ++k)
      if (!number(value_index[k], r.v[k])) return false;
    if (!rows.empty() && !(r.t_s > rows.back().t_s)) {
      error = where + "column '" + time_column + "': " + formatTime(r.t_s) +
              (r.t_s == rows.back().t_s ? " repeats" : " is before") + " the time of line " +
              std::to_string(rows.back().line) + " (" + formatTime(rows.back().t_s) +
              "): times must increase";
      return false;
    }
    rows.push_back(r);
  }
  if (rows.empty()) {
    error = name + ": no rows after the header";
    return false;
  }
  return true;
}

// The column names after a format's "KIND:" (spec's first colon at colon) for option: at
// least one name, none empty, expected of them (need says so in the error, e.g. "needs 3
// columns"). usage ends the error for a spec without names.
bool parseFormatColumns(const std::string& option, const std::string& spec, std::size_t colon,
                        std::size_t expected, const std::string& need, const std::string& usage,
                        std::vector<std::string>& columns, std::string& error) {
  if (colon == std::string::npos) {
    error = option + ": '" + spec + "' names no columns" + usage;
    return false;
  }
  columns = splitNames(spec.substr(colon + 1));
  for (const std::string& c : columns)
    if (c.empty()) {
      error = option + ": an empty column name in '" + spec + "'";
      return false;
    }
  if (columns.size() != expected) {
    error = option + ": " + need + ", got " + std::to_string(columns.size()) + " in '" + spec + "'";
    return false;
  }
  return true;
}

}  // namespace

bool parseAttitudeFormat(const std::string& spec, AttitudeFormat& format, std::string& error) {
  format = AttitudeFormat{};
  const std::size_t colon = spec.find(':');
  const std::string kind = spec.substr(0, colon);
  const std::string usage =
      " (expected q_wxyz:W,X,Y,Z, q_xyzw:X,Y,Z,W or eulerABC_deg|rad:C1,C2,C3, e.g. "
      "euler321_deg:roll,pitch,yaw)";
  std::size_t expected = 4;
  if (kind == "q_wxyz") {
    format.kind = AttitudeFormat::Kind::kQuaternionWxyz;
  } else if (kind == "q_xyzw") {
    format.kind = AttitudeFormat::Kind::kQuaternionXyzw;
  } else if (kind.size() == 12 && kind.compare(0, 5, "euler") == 0 &&
             (kind.compare(8, 4, "_deg") == 0 || kind.compare(8, 4, "_rad") == 0)) {
    format.kind = AttitudeFormat::Kind::kEuler;
    format.sequence = kind.substr(5, 3);
    format.degrees = kind.compare(8, 4, "_deg") == 0;
    expected = 3;
    if (!validEulerSequence(format.sequence)) {
      error = "--attitude: '" + format.sequence +
              "' is not an Euler axis sequence (three of 1, 2, 3, neighbours different)";
      return false;
    }
  } else {
    error = "--attitude: unknown format '" + kind + "'" + usage;
    return false;
  }
  return parseFormatColumns("--attitude", spec, colon, expected,
                            kind + " needs " + std::to_string(expected) + " columns", usage,
                            format.columns, error);
}

bool parseEstimateLog(const std::string& text, const std::string& name,
                      const std::string& time_column, const AttitudeFormat& format,
                      std::vector<EstimateSample>& samples, std::string& error) {
  samples.clear();
  std::vector<TimedRow> rows;
  if (!parseTimedRows(text, name, time_column, format.columns, rows, error)) return false;
  samples.reserve(rows.size());
  for (const TimedRow& r : rows) {
    EstimateSample s;
    s.line = r.line;
    s.t_s = r.t_s;
    const double* v = r.v;
    if (format.kind == AttitudeFormat::Kind::kEuler) {
      const double scale = format.degrees ? core::kRadPerDeg : 1.0;
      s.q_IB = core::Quat(
          rotationFromEulerSequence(format.sequence, core::Vec3(v[0], v[1], v[2]) * scale));
    } else {
      const bool wxyz = format.kind == AttitudeFormat::Kind::kQuaternionWxyz;
      s.q_IB = wxyz ? core::Quat(v[0], v[1], v[2], v[3]) : core::Quat(v[3], v[0], v[1], v[2]);
      const double norm = s.q_IB.norm();
      if (std::abs(norm - 1.0) > kQuaternionNormTolerance) {
        error = name + ":" + std::to_string(r.line) + ": the quaternion (" + formatNumber(v[0]) +
                ", " + formatNumber(v[1]) + ", " + formatNumber(v[2]) + ", " + formatNumber(v[3]) +
                ") has norm " + formatNumber(norm) + ", not 1 within " +
                formatNumber(kQuaternionNormTolerance);
        return false;
      }
      s.q_IB.normalize();
    }
    samples.push_back(s);
  }
  return true;
}

bool parseRateFormat(const std::string& spec, RateFormat& format, std::string& error) {
  format = RateFormat{};
  const std::size_t colon = spec.find(':');
  const std::string unit = spec.substr(0, colon);
  const std::string usage = " (expected dps:P,Q,R or radps:P,Q,R, e.g. dps:p_dps,q_dps,r_dps)";
  if (unit == "dps") {
    format.degrees = true;
  } else if (unit == "radps") {
    format.degrees = false;
  } else {
    error = "--rates: unknown unit '" + unit + "'" + usage;
    return false;
  }
  return parseFormatColumns("--rates", spec, colon, 3,
                            "needs 3 columns (p, q, r about the body's x, y, z)", usage,
                            format.columns, error);
}

bool parseRateLog(const std::string& text, const std::string& name, const std::string& time_column,
                  const RateFormat& format, std::vector<RateSample>& samples, std::string& error) {
  samples.clear();
  std::vector<TimedRow> rows;
  if (!parseTimedRows(text, name, time_column, format.columns, rows, error)) return false;
  const double scale = format.degrees ? core::kRadPerDeg : 1.0;
  samples.reserve(rows.size());
  for (const TimedRow& r : rows)
    samples.push_back({r.t_s, core::Vec3(r.v[0], r.v[1], r.v[2]) * scale, r.line});
  return true;
}

bool readRateLog(const std::string& path, const std::string& time_column, const RateFormat& format,
                 std::vector<RateSample>& samples, std::string& error) {
  std::string text;
  if (!readText(path, text, error)) return false;
  return parseRateLog(text, path, time_column, format, samples, error);
}

bool readEstimateLog(const std::string& path, const std::string& time_column,
                     const AttitudeFormat& format, std::vector<EstimateSample>& samples,
                     std::string& error) {
  std::string text;
  if (!readText(path, text, error)) return false;
  return parseEstimateLog(text, path, time_column, format, samples, error);
}

bool readTruthLog(const std::string& path, TruthTime time, TruthLog& truth, std::string& error) {
  truth = TruthLog{};
  FlightLog log;
  if (!readFlightLog(path, log, error)) return false;
  if (time == TruthTime::kUtc && !log.has_utc) {
    error = path +
            ":1: the log has no utc_s column (written before it existed?); compare on "
            "the loop clock with --truth-time t_s and --time-offset or --estimate-offset";
    return false;
  }
  truth.smoothed = log.has_smoothed;
  double last_t = -std::numeric_limits<double>::infinity();
  int last_line = 0;
  for (const LogRow& r : log.rows) {
    const bool has = truth.smoothed ? r.has_smoothed_estimate : r.has_estimate;
    if (!has) continue;
    if (time == TruthTime::kUtc && !r.has_utc) {
      error = path + ":" + std::to_string(r.line) +
              ": utc_s is empty (a source without UTC, e.g. a replay of frames recorded "
              "without it): use --truth-time t_s";
      return false;
    }
    TruthSample s;
    s.t_s = time == TruthTime::kUtc ? r.utc_s : r.t_s;
    if (s.t_s < last_t) {
      error = path + ":" + std::to_string(r.line) + ": " +
              (time == TruthTime::kUtc ? "utc_s" : "t_s") + " goes backwards (after line " +
              std::to_string(last_line) + ")";
      return false;
    }
    last_t = s.t_s;
    last_line = r.line;
    const double* deg = truth.smoothed ? r.smoothed_deg : r.attitude_deg;
    const double* sigma = truth.smoothed ? r.smoothed_sigma_deg : r.sigma_deg;
    s.q_IB = core::quaternionFromEuler321(
        core::Euler321{core::deg2rad(deg[0]), core::deg2rad(deg[1]), core::deg2rad(deg[2])});
    s.sigma_rad = core::Vec3(sigma[0], sigma[1], sigma[2]) * core::kRadPerDeg;
    truth.samples.push_back(s);
  }
  if (truth.samples.size() < 2) {
    error = path + ": fewer than two rows with a " +
            std::string(truth.smoothed ? "smoothed" : "filtered") + " attitude";
    return false;
  }
  return true;
}

}  // namespace tagtruth::firmware
