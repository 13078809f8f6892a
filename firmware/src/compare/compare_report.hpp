// What `tagtruth compare` writes (docs/reports-and-compare.md "Comparing an attitude log with the
// truth"): one JSON document of the figures, a CSV of per-sample errors and a self-contained HTML
// page (inline SVG from report/svg_plot.hpp, no scripts, no external resources).
#pragma once

#include <string>

#include "compare/attitude_compare.hpp"

namespace tagtruth::firmware {

// Names printed into the outputs.
struct CompareSources {
  std::string truth_path, estimate_path;
  std::string truth_time;  // "utc_s" or "t_s"
  bool truth_smoothed = false;
  std::string attitude_spec, time_column;
};

// Fields (degrees and seconds): samples, flagged, flagged_outside, flagged_gap,
// bias_deg, bias_axis [x,y,z], bias_body_deg [x,y,z], noise_rms_deg, noise_rms_axis_deg,
// error_rms_deg, error_p95_deg, error_max_deg, error_axis_deg {x,y,z: {rms,p95,max}},
// offset_s, offset_estimated, offset_sigma_s (null unless estimated), gap_threshold_s,
// truth_interval_s, truth_sigma_rms_deg, truth_sigma_axis_rms_deg, truth, estimate,
// truth_time, truth_columns ("smoothed" or "filtered").
[[nodiscard]] std::string compareJson(const CompareResult& result, const CompareSources& sources);

// line,t_s,truth_t_s,flag,error_deg,error_x_deg,error_y_deg,error_z_deg,noise_x_deg,
// noise_y_deg,noise_z_deg,truth_sigma_roll_deg,truth_sigma_pitch_deg,truth_sigma_yaw_deg;
// flagged rows leave the numbers empty.
[[nodiscard]] std::string compareErrorsCsv(const CompareResult& result);

// Figures by the id of their <svg>: error-angle (with the truth's 1-sigma and 2-sigma),
// error-axes (x, y, z), error-histogram, offset-scan and offset-scan-fine (when the offset
// was estimated).
[[nodiscard]] std::string renderCompareReport(const CompareResult& result,
                                              const CompareSources& sources);

}  // namespace tagtruth::firmware
