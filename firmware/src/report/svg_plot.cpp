#include "report/svg_plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace tagtruth::firmware {
namespace {

constexpr int kLeft = 64, kRight = 150, kTop = 26, kBottom = 34;  // margins, px

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", v);
  return buf;
}

std::string tickLabel(double v, double step) {
  char buf[32];
  const int decimals = step >= 1.0 ? 0 : static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  std::snprintf(buf, sizeof buf, "%.*f", decimals, std::abs(v) < step * 1e-6 ? 0.0 : v);
  return buf;
}

}  // namespace

NiceAxis niceAxis(double lo, double hi, int target_ticks) {
  if (!std::isfinite(lo) || !std::isfinite(hi)) return {};
  if (hi < lo) std::swap(lo, hi);
  if (hi - lo < 1e-9) {
    const double pad = std::max(1.0, std::abs(lo) * 0.1);
    lo -= pad;
    hi += pad;
  }
  const double raw = (hi - lo) / std::max(1, target_ticks);
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  double step = magnitude;
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    step = m * magnitude;
    if (step >= raw) break;
  }
  return {std::floor(lo / step + 1e-9) * step, std::ceil(hi / step - 1e-9) * step, step};
}

std::string xmlEscape(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  for (char ch : s) {
    switch (ch) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += ch;
    }
  }
  return out;
}

SvgPlot::SvgPlot(std::string id, std::string title, std::string y_label)
    : id_(std::move(id)), title_(std::move(title)), y_label_(std::move(y_label)) {}

void SvgPlot::addLine(const std::string& label, const std::string& css_class,
                      const std::string& colour, const std::vector<double>& x,
                      const std::vector<double>& y, double break_jump) {
  series_.push_back({Kind::kLine, label, css_class, colour, x, y, break_jump});
}
void SvgPlot::addDots(const std::string& label, const std::string& css_class,
                      const std::string& colour, const std::vector<double>& x,
                      const std::vector<double>& y) {
  series_.push_back({Kind::kDots, label, css_class, colour, x, y, 0.0});
}
void SvgPlot::addCrosses(const std::string& label, const std::string& css_class,
                         const std::string& colour, const std::vector<double>& x,
                         const std::vector<double>& y) {
  series_.push_back({Kind::kCrosses, label, css_class, colour, x, y, 0.0});
}

std::string SvgPlot::render(double x_min, double x_max) const {
  double y_lo = std::numeric_limits<double>::infinity();
  double y_hi = -y_lo;
  for (const Series& s : series_)
    for (double v : s.y) {
      if (!std::isfinite(v)) continue;  // NaN marks a gap in a line
      y_lo = std::min(y_lo, v);
      y_hi = std::max(y_hi, v);
    }
  if (!std::isfinite(y_lo)) y_lo = -1.0, y_hi = 1.0;  // no data at all
  const NiceAxis ya = niceAxis(y_lo, y_hi, 5);
  const NiceAxis xa = niceAxis(x_min, x_max, 10);
  // The x axis spans exactly the data's time range; ticks fall inside it.
  const double x0 = x_min, x1 = x_max > x_min ? x_max : x_min + 1.0;
  const double pw = kWidth - kLeft - kRight, ph = kHeight - kTop - kBottom;
  auto px = [&](double v) { return kLeft + (v - x0) / (x1 - x0) * pw; };
  auto py = [&](double v) { return kTop + (ya.hi - v) / (ya.hi - ya.lo) * ph; };

  std::string o;
  o.reserve(4096);
  o += "<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"plot\" id=\"" + xmlEscape(id_) +
       "\" width=\"" + std::to_string(kWidth) + "\" height=\"" + std::to_string(kHeight) +
       "\" viewBox=\"0 0 " + std::to_string(kWidth) + " " + std::to_string(kHeight) +
       "\" data-x-min=\"" + std::to_string(x0) + "\" data-x-max=\"" + std::to_string(x1) +
       "\" data-y-min=\"" + std::to_string(ya.lo) + "\" data-y-max=\"" + std::to_string(ya.hi) +
       "\">\n";
  o += "<text x=\"" + std::to_string(kLeft) + "\" y=\"16\" font-size=\"14\" font-weight=\"bold\">" +
       xmlEscape(title_) + "</text>\n";
  // Grid and tick labels.
  o += "<g class=\"grid\" stroke=\"#ddd\" stroke-width=\"1\">\n";
  for (double v = ya.lo; v <= ya.hi + ya.step * 1e-6; v += ya.step)
    o += "<line x1=\"" + num(kLeft) + "\" x2=\"" + num(kLeft + pw) + "\" y1=\"" + num(py(v)) +
         "\" y2=\"" + num(py(v)) + "\"/>\n";
  for (double v = std::ceil(x0 / xa.step - 1e-9) * xa.step; v <= x1 + xa.step * 1e-6; v += xa.step)
    o += "<line y1=\"" + num(kTop) + "\" y2=\"" + num(kTop + ph) + "\" x1=\"" + num(px(v)) +
         "\" x2=\"" + num(px(v)) + "\"/>\n";
  o += "</g>\n<g class=\"ticks\" font-size=\"11\" fill=\"#333\">\n";
  for (double v = ya.lo; v <= ya.hi + ya.step * 1e-6; v += ya.step)
    o += "<text x=\"" + num(kLeft - 6) + "\" y=\"" + num(py(v) + 4) + "\" text-anchor=\"end\">" +
         tickLabel(v, ya.step) + "</text>\n";
  for (double v = std::ceil(x0 / xa.step - 1e-9) * xa.step; v <= x1 + xa.step * 1e-6; v += xa.step)
    o += "<text x=\"" + num(px(v)) + "\" y=\"" + num(kTop + ph + 15) +
         "\" text-anchor=\"middle\">" + tickLabel(v, xa.step) + "</text>\n";
  o += "</g>\n";
  o += "<text x=\"" + num(kLeft + pw / 2) + "\" y=\"" + num(kHeight - 4) +
       "\" font-size=\"11\" text-anchor=\"middle\">" + xmlEscape(x_label_) + "</text>\n";
  o += "<text transform=\"translate(14," + num(kTop + ph / 2) +
       ") rotate(-90)\" font-size=\"11\" text-anchor=\"middle\">" + xmlEscape(y_label_) +
       "</text>\n";
  o += "<rect x=\"" + num(kLeft) + "\" y=\"" + num(kTop) + "\" width=\"" + num(pw) +
       "\" height=\"" + num(ph) + "\" fill=\"none\" stroke=\"#888\"/>\n";

  int legend_row = 0;
  for (const Series& s : series_) {
    o += "<g class=\"" + xmlEscape(s.css_class) + "\" data-count=\"" + std::to_string(s.x.size()) +
         "\">\n";
    const std::size_t n = std::min(s.x.size(), s.y.size());
    if (s.kind == Kind::kLine) {
      // Split at jumps, then reduce each segment to min/max per pixel column.
      std::string d;
      std::size_t start = 0;
      while (start < n) {
        if (!std::isfinite(s.y[start])) {  // a gap: no estimate here
          ++start;
          continue;
        }
        std::size_t end = start + 1;
        while (end < n && std::isfinite(s.y[end]) &&
               std::abs(s.y[end] - s.y[end - 1]) <= s.break_jump)
          ++end;
        int column = -1;
        double lo = 0, hi = 0, first = 0, last = 0;
        bool pen_down = false;
        auto flush = [&]() {
          if (column < 0) return;
          const char* cmd = pen_down ? "L" : "M";
          d += cmd + num(column) + "," + num(py(first));
          pen_down = true;
          if (hi != lo)
            d += "L" + num(column) + "," + num(py(lo)) + "L" + num(column) + "," + num(py(hi));
          if (last != first) d += "L" + num(column) + "," + num(py(last));
        };
        for (std::size_t i = start; i < end; ++i) {
          const int c = static_cast<int>(std::lround(px(s.x[i])));
          if (c != column) {
            flush();
            column = c;
            lo = hi = first = last = s.y[i];
          } else {
            lo = std::min(lo, s.y[i]);
            hi = std::max(hi, s.y[i]);
            last = s.y[i];
          }
        }
        flush();
        start = end;
      }
      o += "<path fill=\"none\" stroke=\"" + s.colour + "\" stroke-width=\"1.5\" d=\"" + d +
           "\"/>\n";
    } else if (s.kind == Kind::kDots) {
      for (std::size_t i = 0; i < n; ++i)
        o += "<circle cx=\"" + num(px(s.x[i])) + "\" cy=\"" + num(py(s.y[i])) +
             "\" r=\"1.8\" fill=\"" + s.colour + "\"/>\n";
    } else {
      for (std::size_t i = 0; i < n; ++i) {
        const double cx = px(s.x[i]), cy = py(s.y[i]);
        o += "<path class=\"outlier\" stroke=\"" + s.colour + "\" stroke-width=\"1.5\" d=\"M" +
             num(cx - 3) + "," + num(cy - 3) + "l6,6m0,-6l-6,6\"/>\n";
      }
    }
    o += "</g>\n";
    // Legend entry.
    const double ly = kTop + 8 + 16.0 * legend_row++;
    const double lx = kLeft + pw + 12;
    if (s.kind == Kind::kLine)
      o += "<line x1=\"" + num(lx) + "\" x2=\"" + num(lx + 18) + "\" y1=\"" + num(ly) + "\" y2=\"" +
           num(ly) + "\" stroke=\"" + s.colour + "\" stroke-width=\"2\"/>\n";
    else if (s.kind == Kind::kDots)
      o += "<circle cx=\"" + num(lx + 9) + "\" cy=\"" + num(ly) + "\" r=\"3\" fill=\"" + s.colour +
           "\"/>\n";
    else
      o += "<path stroke=\"" + s.colour + "\" stroke-width=\"1.5\" d=\"M" + num(lx + 6) + "," +
           num(ly - 3) + "l6,6m0,-6l-6,6\"/>\n";
    o += "<text x=\"" + num(lx + 24) + "\" y=\"" + num(ly + 4) + "\" font-size=\"11\">" +
         xmlEscape(s.label) + "</text>\n";
  }
  o += "</svg>\n";
  return o;
}

}  // namespace tagtruth::firmware
