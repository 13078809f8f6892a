// Reading the two logs of `tagtruth compare` (docs/reports-and-compare.md "Comparing an attitude
// log with the truth"): the estimate (THEIRS.csv, any CSV with a header row, its columns named on
// the command line) and the truth (tagtruth's own CSV log, report/csv_log_reader.hpp); and the
// rate log of `tagtruth replay --estimate-time-offset` (a CSV of the same kind).
//
// Every bad input names the file and the line: an unknown column, a cell that is not a
// finite number, a quaternion whose norm is not 1 within kQuaternionNormTolerance, a time
// that repeats or goes backwards.
#pragma once

#include <string>
#include <vector>

#include "compare/attitude_compare.hpp"
#include "compare/time_offset.hpp"

namespace tagtruth::firmware {

// --attitude FORMAT:COLUMNS. FORMAT: q_wxyz, q_xyzw (a quaternion q_IB, body to inertial,
// scalar first or last), or eulerABC_deg / eulerABC_rad (ABC an axis sequence such as 321,
// 123, 313: R_IB = R_A(c3)·R_B(c2)·R_C(c1) for columns c1, c2, c3 -- euler321 takes
// roll, pitch, yaw as tagtruth's own log).
struct AttitudeFormat {
  enum class Kind { kQuaternionWxyz, kQuaternionXyzw, kEuler };
  Kind kind = Kind::kQuaternionWxyz;
  std::string sequence;  // kEuler: "321", ...
  bool degrees = true;   // kEuler
  std::vector<std::string> columns;
};

inline constexpr double kQuaternionNormTolerance = 1e-3;

// False with a message for an unknown format or the wrong number of columns.
[[nodiscard]] bool parseAttitudeFormat(const std::string& spec, AttitudeFormat& format,
                                       std::string& error);

// The estimate's samples from a CSV with a header row. error: "FILE:LINE: ...".
[[nodiscard]] bool readEstimateLog(const std::string& path, const std::string& time_column,
                                   const AttitudeFormat& format,
                                   std::vector<EstimateSample>& samples, std::string& error);
[[nodiscard]] bool parseEstimateLog(const std::string& text, const std::string& name,
                                    const std::string& time_column, const AttitudeFormat& format,
                                    std::vector<EstimateSample>& samples, std::string& error);

// --rates UNIT:P,Q,R (replay --estimate-time-offset): body rates about B's x, y, z, in
// deg/s (dps) or rad/s (radps).
struct RateFormat {
  bool degrees = true;
  std::vector<std::string> columns;
};

// False with a message for an unknown unit or not three columns.
[[nodiscard]] bool parseRateFormat(const std::string& spec, RateFormat& format, std::string& error);

// A rate log from a CSV with a header row, rates in rad/s. error: "FILE:LINE: ...", as for
// the estimate log.
[[nodiscard]] bool readRateLog(const std::string& path, const std::string& time_column,
                               const RateFormat& format, std::vector<RateSample>& samples,
                               std::string& error);
[[nodiscard]] bool parseRateLog(const std::string& text, const std::string& name,
                                const std::string& time_column, const RateFormat& format,
                                std::vector<RateSample>& samples, std::string& error);

enum class TruthTime { kUtc, kLoop };  // --truth-time utc_s | t_s

struct TruthLog {
  std::vector<TruthSample> samples;
  bool smoothed = false;  // from the smoothed_* columns (replay --smooth)
};

// The truth from a tagtruth CSV log: the smoothed columns when the log has them, else the
// filtered ones; rows without an estimate are left out. utc_s: a log without the column,
// or rows without a value, are an error naming the line.
[[nodiscard]] bool readTruthLog(const std::string& path, TruthTime time, TruthLog& truth,
                                std::string& error);

}  // namespace tagtruth::firmware
