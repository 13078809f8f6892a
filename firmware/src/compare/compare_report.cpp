#include "compare/compare_report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <vector>

#include "logging/json_text.hpp"
#include "report/svg_plot.hpp"

namespace tagtruth::firmware {

namespace {

constexpr const char* kAxisNames[3] = {"x", "y", "z"};
constexpr const char* kColours[3] = {"#1f77b4", "#2ca02c", "#9467bd"};
constexpr const char* kSigmaColour = "#ff7f0e";
constexpr int kHistogramBins = 40;

nlohmann::json degrees3(const core::Vec3& v) {
  return nlohmann::json::array({core::rad2deg(v[0]), core::rad2deg(v[1]), core::rad2deg(v[2])});
}

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

std::string row(const std::string& name, const std::string& value) {
  return "<tr><th>" + name + "</th><td>" + value + "</td></tr>\n";
}

}  // namespace

std::string compareJson(const CompareResult& r, const CompareSources& src) {
  nlohmann::json j;
  j["truth"] = src.truth_path;
  j["estimate"] = src.estimate_path;
  j["truth_time"] = src.truth_time;
  j["truth_columns"] = src.truth_smoothed ? "smoothed" : "filtered";
  j["samples"] = r.compared;
  j["flagged"] = r.outside + r.gap;
  j["flagged_outside"] = r.outside;
  j["flagged_gap"] = r.gap;
  j["bias_deg"] = core::rad2deg(r.bias_angle);
  j["bias_axis"] = {r.bias_axis[0], r.bias_axis[1], r.bias_axis[2]};
  j["bias_body_deg"] = degrees3(r.bias_rad);
  j["noise_rms_deg"] = core::rad2deg(r.noise_rms);
  j["noise_rms_axis_deg"] = degrees3(r.noise_rms_axis);
  j["error_rms_deg"] = core::rad2deg(r.angle.rms);
  j["error_p95_deg"] = core::rad2deg(r.angle.p95);
  j["error_max_deg"] = core::rad2deg(r.angle.max);
  for (int a = 0; a < 3; ++a)
    j["error_axis_deg"][kAxisNames[a]] = {{"rms", core::rad2deg(r.axis[a].rms)},
                                          {"p95", core::rad2deg(r.axis[a].p95)},
                                          {"max", core::rad2deg(r.axis[a].max)}};
  j["offset_s"] = r.offset_s;
  j["offset_estimated"] = r.offset_estimated;
  if (r.offset_estimated && std::isfinite(r.offset_sigma_s)) {
    j["offset_sigma_s"] = r.offset_sigma_s;
  } else {
    j["offset_sigma_s"] = nullptr;
  }
  j["gap_threshold_s"] = r.gap_threshold_s;
  j["truth_interval_s"] = r.truth_interval_s;
  j["truth_sigma_rms_deg"] = core::rad2deg(r.truth_sigma_rms);
  j["truth_sigma_axis_rms_deg"] = degrees3(r.truth_sigma_rms_axis);
  return jsonText(j, 2) + "\n";
}

std::string compareErrorsCsv(const CompareResult& r) {
  std::string out =
      "line,t_s,truth_t_s,flag,error_deg,error_x_deg,error_y_deg,error_z_deg,noise_x_deg,"
      "noise_y_deg,noise_z_deg,truth_sigma_roll_deg,truth_sigma_pitch_deg,truth_sigma_yaw_deg\n";
  char line[512];
  for (const SampleError& s : r.samples) {
    int n = std::snprintf(line, sizeof line, "%d,%.6f,%.6f,%s", s.line, s.t_s, s.truth_t_s,
                          sampleFlagName(s.flag));
    if (s.flag == SampleFlag::kCompared) {
      const core::Vec3 e = s.error_rad * core::kDegPerRad;
      const core::Vec3 w = s.noise_rad * core::kDegPerRad;
      const core::Vec3 g = s.truth_sigma_rad * core::kDegPerRad;
      std::snprintf(line + n, sizeof line - static_cast<std::size_t>(n),
                    ",%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f\n", e.norm(), e[0], e[1],
                    e[2], w[0], w[1], w[2], g[0], g[1], g[2]);
    } else {
      std::snprintf(line + n, sizeof line - static_cast<std::size_t>(n), ",,,,,,,,,,\n");
    }
    out += line;
  }
  return out;
}

std::string renderCompareReport(const CompareResult& r, const CompareSources& src) {
  std::string html;
  html +=
      "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>tagtruth "
      "compare: " +
      xmlEscape(src.estimate_path) +
      "</title>\n<style>\n"
      "body{font-family:sans-serif;margin:1.5em;color:#222}"
      "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}"
      "th{background:#f3f3f3}svg.plot{display:block;margin:0.6em 0;background:#fff}"
      "h2{margin-top:1.4em}\n</style></head><body>\n";
  html += "<h1>tagtruth compare</h1>\n<p>Estimate <code>" + xmlEscape(src.estimate_path) +
          "</code> (time column <code>" + xmlEscape(src.time_column) + "</code>, attitude <code>" +
          xmlEscape(src.attitude_spec) + "</code>) against the truth <code>" +
          xmlEscape(src.truth_path) + "</code> (" + (src.truth_smoothed ? "smoothed" : "filtered") +
          " columns, on its <code>" + xmlEscape(src.truth_time) + "</code> clock).</p>\n";
  html += "<h2>Summary</h2>\n<table class=\"summary\">\n";
  html += row("samples compared", std::to_string(r.compared));
  html += row("flagged: outside the truth", std::to_string(r.outside));
  html += row("flagged: across a truth gap (&gt; " + fmt("%.3f", r.gap_threshold_s) + " s)",
              std::to_string(r.gap));
  html +=
      row("clock offset (s)",
          fmt("%.6f", r.offset_s) +
              (r.offset_estimated ? " &plusmn; " + fmt("%.6f", r.offset_sigma_s) + " (estimated)"
                                  : " (given)"));
  html += row("bias: angle (&deg;)", fmt("%.4f", core::rad2deg(r.bias_angle)));
  html += row("bias: body axis", fmt("[%.4f, ", r.bias_axis[0]) + fmt("%.4f, ", r.bias_axis[1]) +
                                     fmt("%.4f]", r.bias_axis[2]));
  html += row("noise RMS, bias removed (&deg;)", fmt("%.4f", core::rad2deg(r.noise_rms)));
  html += row("truth's own 1-&sigma;, RMS over the samples (&deg;)",
              fmt("%.4f", core::rad2deg(r.truth_sigma_rms)));
  html +=
      "</table>\n<table class=\"axes\">\n<tr><th>error (&deg;)</th><th>angle</th><th>x</th>"
      "<th>y</th><th>z</th></tr>\n";
  auto statRow = [&](const char* name, auto get) {
    html += std::string("<tr><th>") + name + "</th><td>" +
            fmt("%.4f", core::rad2deg(get(r.angle))) + "</td>";
    for (int a = 0; a < 3; ++a)
      html += "<td>" + fmt("%.4f", core::rad2deg(get(r.axis[a]))) + "</td>";
    html += "</tr>\n";
  };
  statRow("RMS", [](const ErrorStats& s) { return s.rms; });
  statRow("95th percentile", [](const ErrorStats& s) { return s.p95; });
  statRow("max", [](const ErrorStats& s) { return s.max; });
  html += "<tr><th>bias</th><td>" + fmt("%.4f", core::rad2deg(r.bias_angle)) + "</td>";
  for (int a = 0; a < 3; ++a) html += "<td>" + fmt("%.4f", core::rad2deg(r.bias_rad[a])) + "</td>";
  html += "</tr>\n<tr><th>noise RMS</th><td>" + fmt("%.4f", core::rad2deg(r.noise_rms)) + "</td>";
  for (int a = 0; a < 3; ++a)
    html += "<td>" + fmt("%.4f", core::rad2deg(r.noise_rms_axis[a])) + "</td>";
  html += "</tr>\n<tr><th>truth &sigma; RMS (roll, pitch, yaw)</th><td>" +
          fmt("%.4f", core::rad2deg(r.truth_sigma_rms)) + "</td>";
  for (int a = 0; a < 3; ++a)
    html += "<td>" + fmt("%.4f", core::rad2deg(r.truth_sigma_rms_axis[a])) + "</td>";
  html += "</tr>\n</table>\n";

  std::vector<double> t, angle, sigma1, sigma2, axis[3];
  const double nan = std::numeric_limits<double>::quiet_NaN();
  // Times from the first sample on (absolute UTC seconds make unreadable ticks).
  const double origin = r.samples.empty() ? 0.0 : r.samples.front().truth_t_s;
  for (const SampleError& s : r.samples) {
    const bool ok = s.flag == SampleFlag::kCompared;
    t.push_back(s.truth_t_s - origin);
    angle.push_back(ok ? core::rad2deg(s.error_rad.norm()) : nan);
    sigma1.push_back(ok ? core::rad2deg(s.truth_sigma_rad.norm()) : nan);
    sigma2.push_back(ok ? 2.0 * core::rad2deg(s.truth_sigma_rad.norm()) : nan);
    for (int a = 0; a < 3; ++a) axis[a].push_back(ok ? core::rad2deg(s.error_rad[a]) : nan);
  }
  if (t.empty()) return html + "</body></html>\n";
  const double t0 = t.front(), t1 = std::max(t.back(), t.front() + 1e-9);
  html +=
      "<h2>Error over time</h2>\n<p>Error angle |log(R<sub>truth</sub><sup>T</sup> "
      "R<sub>estimate</sub>)| against the truth's time (seconds after " +
      fmt("%.6f", origin) + " on its " + xmlEscape(src.truth_time) +
      " clock), beside the truth's own 1-&sigma; and 2-&sigma; (root sum of squares of its "
      "three angles). Flagged samples are gaps.</p>\n";
  const std::string time_label = "time since the first sample (s)";
  SvgPlot ap("error-angle", "error angle", "deg");
  ap.setXLabel(time_label);
  ap.addLine("error", "error", "#222", t, angle);
  ap.addLine("truth 1-sigma", "sigma1", kSigmaColour, t, sigma1);
  ap.addLine("truth 2-sigma", "sigma2", "#d62728", t, sigma2);
  html += ap.render(t0, t1);
  SvgPlot xp("error-axes", "error about the body axes", "deg");
  xp.setXLabel(time_label);
  for (int a = 0; a < 3; ++a)
    xp.addLine(kAxisNames[a], std::string("line-") + kAxisNames[a], kColours[a], t, axis[a]);
  html += xp.render(t0, t1);

  // Histogram of the error angle as a step line (counts per bin).
  double top = 0.0;
  for (const double v : angle)
    if (std::isfinite(v)) top = std::max(top, v);
  if (top > 0.0) {
    const double w = top / kHistogramBins;
    std::vector<double> counts(kHistogramBins, 0.0), hx, hy;
    for (const double v : angle)
      if (std::isfinite(v))
        counts[static_cast<std::size_t>(std::min(kHistogramBins - 1, static_cast<int>(v / w)))] +=
            1.0;
    for (int b = 0; b < kHistogramBins; ++b) {
      hx.push_back(b * w);
      hy.push_back(counts[static_cast<std::size_t>(b)]);
      hx.push_back((b + 1) * w);
      hy.push_back(counts[static_cast<std::size_t>(b)]);
    }
    html += "<h2>Histogram</h2>\n<p>Samples per bin of the error angle.</p>\n";
    SvgPlot hp("error-histogram", "error angle histogram", "samples");
    hp.setXLabel("error angle (deg)");
    hp.addLine("samples", "histogram", "#1f77b4", hx, hy);
    html += hp.render(0.0, top);
  }
  if (r.offset_estimated && !r.scan_offset_s.empty()) {
    auto rmsDeg = [&](const std::vector<double>& cost) {
      std::vector<double> v;
      for (const double c : cost) v.push_back(std::isfinite(c) ? core::rad2deg(std::sqrt(c)) : nan);
      return v;
    };
    html +=
        "<h2>Clock offset</h2>\n<p>RMS error with the bias removed, against the offset added "
        "to the estimate's times; the estimate is the minimum of the fine scan's parabola.</p>\n";
    const std::vector<double>& x = r.scan_offset_s;
    SvgPlot op("offset-scan", "spread against offset (coarse scan)", "deg");
    op.setXLabel("offset (s)");
    op.addLine("spread", "scan", "#222", x, rmsDeg(r.scan_cost));
    html += op.render(x.front(), std::max(x.back(), x.front() + 1e-9));
    if (r.fine_offset_s.size() >= 2) {
      std::vector<double> fx;
      for (const double v : r.fine_offset_s) fx.push_back((v - r.offset_s) * 1e3);
      SvgPlot fp("offset-scan-fine", "near the minimum (fine scan, every sample)", "deg");
      fp.setXLabel("offset minus " + fmt("%.6f", r.offset_s) + " s (ms)");
      fp.addLine("spread", "scan", "#222", fx, rmsDeg(r.fine_cost));
      html += fp.render(fx.front(), fx.back());
    }
  }
  html += "</body></html>\n";
  return html;
}

}  // namespace tagtruth::firmware
