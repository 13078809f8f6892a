// `tagtruth report`: a self-contained HTML page (inline SVG, no scripts, no external
// resources) with figures in the style of the paper's Fig. 7-9.
#pragma once

#include <string>

#include "report/csv_log_reader.hpp"

namespace tagtruth::firmware {

// Figures, by the id of their <svg>:
//   attitude-roll|pitch|yaw  filtered line, accepted measurements (dots), rejected (crosses)
//   residual-roll|pitch|yaw  measurement - filtered (yaw wrapped to (-180, 180])
//   sigma                    1-sigma of roll, pitch, yaw
//   body-rates               p, q, r
//   euler-rates, sigma-rates, quality   when the log carries those columns
[[nodiscard]] std::string renderReport(const FlightLog& log, const std::string& source_name);

// Residual measured - filtered in degrees, wrapped to (-180, 180] (DESIGN.md: yaw residuals
// are wrapped).
[[nodiscard]] double wrapDegrees(double deg);

}  // namespace tagtruth::firmware
