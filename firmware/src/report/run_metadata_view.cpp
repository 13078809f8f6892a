#include "report/run_metadata_view.hpp"

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "logging/json_text.hpp"
#include "report/svg_plot.hpp"

namespace tagtruth::firmware {

namespace {

using Json = nlohmann::json;

// A value as text: strings as they are, null as "—", the rest as compact JSON.
std::string text(const Json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_null()) return "\u2014";
  return jsonText(v);
}

std::string row(const std::string& name, const Json& v) {
  return "<tr><th>" + xmlEscape(name) + "</th><td class=\"meta\">" + xmlEscape(text(v)) +
         "</td></tr>\n";
}

const Json& at(const Json& j, const char* key) {
  static const Json kNull;
  return j.is_object() && j.contains(key) ? j.at(key) : kNull;
}

std::string syncText(const Json& s) {
  if (!s.is_object()) return "\u2014";
  if (!at(s, "known").is_boolean() || !at(s, "known").get<bool>()) return "unknown";
  return std::string(at(s, "synchronised").get<bool>() ? "synchronised" : "NOT synchronised") +
         ", estimated error " + text(at(s, "estimated_error_s")) + " s, max error " +
         text(at(s, "max_error_s")) + " s";
}

}  // namespace

std::string runMetadataHtml(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "";
  std::ostringstream s;
  s << in.rdbuf();
  const Json j = Json::parse(s.str(), nullptr, false);
  std::string html = "<h2>Run</h2>\n<p>From <code>" + xmlEscape(path) + "</code>.</p>\n";
  if (j.is_discarded() || !j.is_object())
    return html + "<p class=\"meta-error\">not valid JSON: not shown</p>\n";
  html += "<table class=\"metadata\">\n";
  html += row("state", at(j, "state"));
  html += row("software",
              text(at(at(j, "software"), "name")) + " " + text(at(at(j, "software"), "version")));
  html += row("command", at(j, "command"));
  html += row("start (UTC)", at(j, "start_utc"));
  html += row("stop (UTC)", at(j, "stop_utc"));
  const Json& counts = at(j, "counts");
  html += row("frames / measured / outliers / dropped / skipped",
              text(at(counts, "frames")) + " / " + text(at(counts, "measured")) + " / " +
                  text(at(counts, "outliers")) + " / " + text(at(counts, "dropped")) + " / " +
                  text(at(counts, "skipped")));
  html += row("camera", text(at(at(j, "camera"), "source")) + ": " +
                            text(at(at(j, "camera"), "description")));
  const Json& K = at(j, "intrinsics");
  html += row("intrinsics", text(at(K, "width")) + "x" + text(at(K, "height")) + " fx " +
                                text(at(K, "fx")) + " fy " + text(at(K, "fy")) + " cx " +
                                text(at(K, "cx")) + " cy " + text(at(K, "cy")) + " (" +
                                text(at(K, "source")) + ")");
  html += row("tags", std::to_string(at(j, "tags").is_array() ? at(j, "tags").size() : 0) + " (" +
                          text(at(j, "tag_family")) + ")");
  const Json& cal = at(j, "calibration");
  html += row("calibration", at(cal, "origin"));
  html +=
      row("calibration record", "store " + text(at(cal, "store")) + ", sequence " +
                                    text(at(cal, "sequence")) + ", " + text(at(cal, "time_utc")) +
                                    ", RMS residual " + text(at(cal, "rms_deg")) + " deg");
  html += row("R_IC", at(cal, "R_IC"));
  const Json& pivot = at(j, "pivot");
  const Json& given = at(pivot, "given");
  html +=
      row("pivot", text(at(pivot, "state")) +
                       (given.is_boolean() ? (given.get<bool>() ? " (given)" : " (learnt)") : "") +
                       ", p_B " + text(at(pivot, "p_B_m")) + " m, p_C " + text(at(pivot, "p_C_m")) +
                       " m, moves " + text(at(pivot, "moves")));
  html += row("smoothing", at(j, "smoothing"));
  const Json& clock = at(j, "clock");
  html += row("clock at start", syncText(at(clock, "start")));
  html += row("clock at stop", syncText(at(clock, "stop")));
  html += row("UTC", text(at(clock, "utc_source")) +
                         "; clock steps seen (not applied): " + text(at(clock, "steps_seen")));
  html += "</table>\n<details><summary>configuration as parsed</summary><pre>" +
          xmlEscape(text(at(at(j, "configuration"), "toml"))) + "</pre></details>\n";
  return html;
}

}  // namespace tagtruth::firmware
