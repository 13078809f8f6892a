// A small time-series plot rendered as inline SVG, for the report page (the paper's
// Fig. 7-9 style: raw measurements as dots, filtered estimate as a line, outliers marked).
//
// The output is meant to be read by people and by tests: the <svg> element carries its
// axis ranges as data-x-min/data-x-max/data-y-min/data-y-max, and every series is a
// <g class="..."> whose markers (circle for dots, path class="outlier" for crosses) can be
// counted.
#pragma once

#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace tagtruth::firmware {

class SvgPlot {
 public:
  SvgPlot(std::string id, std::string title, std::string y_label);

  // A polyline; a jump larger than break_jump between neighbours starts a new segment
  // (yaw wrapping from +180 to -180 must not draw a vertical stroke across the plot);
  // a NaN value is a gap (no estimate there).
  // Long series are reduced to the min and max of each pixel column, so the drawn
  // envelope is the same as with every point.
  void addLine(const std::string& label, const std::string& css_class, const std::string& colour,
               const std::vector<double>& x, const std::vector<double>& y,
               double break_jump = std::numeric_limits<double>::infinity());
  // One dot per point.
  void addDots(const std::string& label, const std::string& css_class, const std::string& colour,
               const std::vector<double>& x, const std::vector<double>& y);
  // One cross per point (class="outlier" on each).
  void addCrosses(const std::string& label, const std::string& css_class, const std::string& colour,
                  const std::vector<double>& x, const std::vector<double>& y);

  // x range is shared by all figures of a report; y range is fitted to the data
  // (rounded out to tick steps).
  [[nodiscard]] std::string render(double x_min, double x_max) const;
  // The x axis's label; "time (s)" unless set.
  void setXLabel(std::string label) { x_label_ = std::move(label); }

  static constexpr int kWidth = 900;
  static constexpr int kHeight = 240;

 private:
  enum class Kind { kLine, kDots, kCrosses };
  struct Series {
    Kind kind;
    std::string label, css_class, colour;
    std::vector<double> x, y;
    double break_jump;
  };
  std::string id_, title_, y_label_;
  std::string x_label_ = "time (s)";
  std::vector<Series> series_;
};

// "Nice" axis: range [lo, hi] rounded out to multiples of a 1-2-5 step.
struct NiceAxis {
  double lo = 0.0, hi = 1.0, step = 0.2;
};
[[nodiscard]] NiceAxis niceAxis(double lo, double hi, int target_ticks = 6);

// Escapes &, <, >, " for XML text and attributes.
[[nodiscard]] std::string xmlEscape(const std::string& s);

}  // namespace tagtruth::firmware
