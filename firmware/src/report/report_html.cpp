#include "report/report_html.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "report/run_metadata_view.hpp"
#include "report/svg_plot.hpp"

namespace tagtruth::firmware {
namespace {

constexpr const char* kAxisNames[3] = {"roll", "pitch", "yaw"};
constexpr const char* kRateNames[3] = {"p", "q", "r"};
constexpr const char* kColours[3] = {"#1f77b4", "#2ca02c", "#9467bd"};
constexpr const char* kMeasColour = "#ff7f0e";
constexpr const char* kOutlierColour = "#d62728";
// Drawing more dots than this makes the page slow without showing more.
constexpr std::size_t kMaxDots = 20000;
// A line value where the filter had no estimate (before initialisation): a gap.
constexpr double kGap = std::numeric_limits<double>::quiet_NaN();

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

double rms(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0.0;
  for (double x : v) s += x * x;
  return std::sqrt(s / static_cast<double>(v.size()));
}

}  // namespace

double wrapDegrees(double deg) {
  double w = std::fmod(deg + 180.0, 360.0);
  if (w < 0) w += 360.0;
  w -= 180.0;
  return w == -180.0 ? 180.0 : w;
}

std::string renderReport(const FlightLog& log, const std::string& source_name) {
  const std::vector<LogRow>& rows = log.rows;
  std::size_t measured = 0, outliers = 0;
  for (const LogRow& r : rows) {
    measured += r.has_measurement ? 1 : 0;
    outliers += r.has_measurement && r.outlier ? 1 : 0;
  }
  const std::size_t accepted = measured - outliers;
  const std::size_t dot_stride = accepted > kMaxDots ? (accepted + kMaxDots - 1) / kMaxDots : 1;

  std::string html;
  html +=
      "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>tagtruth "
      "report: " +
      xmlEscape(source_name) +
      "</title>\n<style>\n"
      "body{font-family:sans-serif;margin:1.5em;color:#222}"
      "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}"
      "th{background:#f3f3f3}svg.plot{display:block;margin:0.6em 0;background:#fff}"
      "h2{margin-top:1.4em}td.meta{text-align:left}\n</style></head><body>\n";
  html += "<h1>tagtruth report</h1>\n<p>Log: <code>" + xmlEscape(source_name) + "</code></p>\n";
  // The run metadata beside the log (LOG.csv.json), when there is one.
  html += runMetadataHtml(source_name + ".json");

  if (rows.empty()) {
    html += "<p class=\"empty\">The log has no rows: nothing to plot.</p>\n</body></html>\n";
    return html;
  }
  const double t0 = rows.front().t_s, t1 = rows.back().t_s;

  // Summary: residual RMS of accepted measurements and the final sigma (the paper quotes
  // converged sigma, Sec. V).
  std::vector<double> residuals[3];
  for (const LogRow& r : rows)
    if (r.has_measurement && r.has_estimate && !r.outlier)
      for (int a = 0; a < 3; ++a)
        residuals[a].push_back(wrapDegrees(r.measured_deg[a] - r.attitude_deg[a]));
  const LogRow& last = rows.back();
  html += "<h2>Summary</h2>\n<table class=\"summary\">\n";
  html += "<tr><th>rows</th><td id=\"rows\">" + std::to_string(rows.size()) + "</td></tr>\n";
  html += "<tr><th>duration (s)</th><td>" + fmt("%.3f", t1 - t0) + "</td></tr>\n";
  html += "<tr><th>frames with a measurement</th><td id=\"measured\">" + std::to_string(measured) +
          "</td></tr>\n";
  html += "<tr><th>outliers rejected</th><td id=\"outliers\">" + std::to_string(outliers) +
          "</td></tr>\n";
  html +=
      "<tr><th></th><th>roll</th><th>pitch</th><th>yaw</th></tr>\n<tr><th>final &sigma; "
      "(&deg;)</th>";
  for (int a = 0; a < 3; ++a) html += "<td>" + fmt("%.3f", last.sigma_deg[a]) + "</td>";
  html += "</tr>\n<tr><th>RMS residual, accepted (&deg;)</th>";
  for (int a = 0; a < 3; ++a) html += "<td>" + fmt("%.3f", rms(residuals[a])) + "</td>";
  html += "</tr>\n</table>\n";

  html +=
      "<h2>Attitude</h2>\n<p>Filtered attitude (line), tag measurements accepted by the gate "
      "(dots) and rejected as outliers (crosses), as in the paper's Fig. 7.";
  if (dot_stride > 1)
    html += " Accepted measurements are thinned to every " + std::to_string(dot_stride) + "th.";
  html += "</p>\n";
  for (int a = 0; a < 3; ++a) {
    std::vector<double> t, filtered, mt, mv, ot, ov;
    std::size_t k = 0;
    for (const LogRow& r : rows) {
      t.push_back(r.t_s);
      filtered.push_back(r.has_estimate ? r.attitude_deg[a] : kGap);
      if (!r.has_measurement) continue;
      if (r.outlier) {
        ot.push_back(r.t_s);
        ov.push_back(r.measured_deg[a]);
      } else if (k++ % dot_stride == 0) {
        mt.push_back(r.t_s);
        mv.push_back(r.measured_deg[a]);
      }
    }
    SvgPlot plot(std::string("attitude-") + kAxisNames[a], kAxisNames[a],
                 std::string(kAxisNames[a]) + " (deg)");
    plot.addDots("measured", "meas", kMeasColour, mt, mv);
    plot.addCrosses("outlier", "outliers", kOutlierColour, ot, ov);
    // Yaw wraps at +-180: a jump of more than 180 deg between frames is a wrap, not motion.
    plot.addLine("filtered", "filtered", kColours[a], t, filtered, a == 2 ? 180.0 : 1e300);
    if (log.has_smoothed) {
      std::vector<double> smoothed;
      for (const LogRow& r : rows)
        smoothed.push_back(r.has_smoothed_estimate ? r.smoothed_deg[a] : kGap);
      plot.addLine("smoothed", "smoothed", "#222", t, smoothed, a == 2 ? 180.0 : 1e300);
    }
    html += plot.render(t0, t1);
  }

  html +=
      "<h2>Residuals</h2>\n<p>Measurement minus filtered attitude (yaw wrapped to "
      "(&minus;180&deg;, 180&deg;]).</p>\n";
  for (int a = 0; a < 3; ++a) {
    std::vector<double> mt, mv, ot, ov;
    for (const LogRow& r : rows) {
      if (!r.has_measurement || !r.has_estimate) continue;
      const double res = wrapDegrees(r.measured_deg[a] - r.attitude_deg[a]);
      (r.outlier ? ot : mt).push_back(r.t_s);
      (r.outlier ? ov : mv).push_back(res);
    }
    SvgPlot plot(std::string("residual-") + kAxisNames[a], std::string(kAxisNames[a]) + " residual",
                 "deg");
    plot.addDots("accepted", "meas", kMeasColour, mt, mv);
    plot.addCrosses("outlier", "outliers", kOutlierColour, ot, ov);
    html += plot.render(t0, t1);
  }

  auto threeLines = [&](const char* id, const char* title, const char* unit,
                        const char* const names[3], auto value) {
    SvgPlot plot(id, title, unit);
    for (int a = 0; a < 3; ++a) {
      std::vector<double> t, v;
      for (const LogRow& r : rows) {
        t.push_back(r.t_s);
        v.push_back(r.has_estimate ? value(r, a) : kGap);
      }
      plot.addLine(names[a], std::string("line-") + names[a], kColours[a], t, v);
    }
    return plot.render(t0, t1);
  };

  html += "<h2>Uncertainty</h2>\n<p>Filter 1-&sigma; of the attitude (the paper's Fig. 9).</p>\n";
  html += threeLines("sigma", "attitude sigma", "deg", kAxisNames,
                     [](const LogRow& r, int a) { return r.sigma_deg[a]; });
  if (log.has_smoothed) {
    html += "<p>Smoothed 1-&sigma; of the attitude (<code>replay --smooth</code>).</p>\n";
    html += threeLines("sigma-smoothed", "smoothed attitude sigma", "deg", kAxisNames,
                       [](const LogRow& r, int a) {
                         return r.has_smoothed_estimate ? r.smoothed_sigma_deg[a] : kGap;
                       });
  }
  if (log.has_sigma_rates)
    html += threeLines("sigma-rates", "body-rate sigma", "deg/s", kRateNames,
                       [](const LogRow& r, int a) { return r.sigma_rates_dps[a]; });

  html += "<h2>Rates</h2>\n<p>Estimated body rates (the paper's Fig. 8).</p>\n";
  html += threeLines("body-rates", "body rates", "deg/s", kRateNames,
                     [](const LogRow& r, int a) { return r.body_rates_dps[a]; });
  if (log.has_smoothed)
    html += threeLines("body-rates-smoothed", "smoothed body rates", "deg/s", kRateNames,
                       [](const LogRow& r, int a) {
                         return r.has_smoothed_estimate ? r.smoothed_rates_dps[a] : kGap;
                       });
  if (log.has_euler_rates)
    html += threeLines("euler-rates", "Euler-angle rates", "deg/s", kAxisNames,
                       [](const LogRow& r, int a) { return r.euler_rates_dps[a]; });

  {
    SvgPlot plot("quality", "tags used per frame", "tags");
    std::vector<double> t, v;
    for (const LogRow& r : rows) {
      t.push_back(r.t_s);
      v.push_back(r.tags);
    }
    plot.addLine("tags", "line-tags", "#555", t, v);
    html += "<h2>Measurement quality</h2>\n" + plot.render(t0, t1);
    if (log.has_reprojection) {
      SvgPlot rp("reprojection", "reprojection RMS", "px");
      std::vector<double> rt, rv;
      for (const LogRow& r : rows)
        if (r.has_measurement) {
          rt.push_back(r.t_s);
          rv.push_back(r.reprojection_rms_px);
        }
      rp.addDots("reprojection RMS", "meas", "#555", rt, rv);
      html += rp.render(t0, t1);
    }
  }
  html += "</body></html>\n";
  return html;
}

}  // namespace tagtruth::firmware
