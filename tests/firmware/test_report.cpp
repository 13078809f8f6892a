// tagtruth report: CSV reading (good and bad input) and the SVG figures it draws.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include "report/csv_log_reader.hpp"
#include "report/report_html.hpp"
#include "report/svg_plot.hpp"
#include "tagtruth_process.hpp"

namespace tagtruth::firmware {
namespace {

const char* kHeader =
    "frame,t_s,roll_deg,pitch_deg,yaw_deg,p_dps,q_dps,r_dps,sigma_roll_deg,sigma_pitch_deg,"
    "sigma_yaw_deg,meas_roll_deg,meas_pitch_deg,meas_yaw_deg,tags,outlier,roll_rate_dps,"
    "pitch_rate_dps,yaw_rate_dps,sigma_p_dps,sigma_q_dps,sigma_r_dps,reproj_rms_px,flags\n";

// A generated run: 200 frames at 10 Hz, yaw spinning through the +-180 wrap, every 4th
// frame without a measurement, every 17th measurement an outlier off by 25 deg.
struct Generated {
  std::string csv;
  int rows = 0, measured = 0, outliers = 0;
  double roll_min = 1e9, roll_max = -1e9;  // over filtered and measured roll
};

Generated generate() {
  Generated g;
  std::ostringstream o;
  o << kHeader;
  for (int i = 0; i < 200; ++i) {
    const double t = 100.0 + 0.1 * i;
    const double roll = 8.0 * std::sin(0.3 * i * 0.1);
    const double pitch = -3.0 + 0.01 * i;
    const double yaw = wrapDegrees(150.0 + 1.5 * i);
    const bool meas = i % 4 != 3;
    const bool outlier = meas && i % 17 == 5;
    const double mroll = roll + (outlier ? 25.0 : 0.4 * std::cos(i));
    o << i << ',' << t << ',' << roll << ',' << pitch << ',' << yaw << ",0.5,-0.25,15,"
      << 2.0 - 0.005 * i << ",1.5,1.0,";
    if (meas)
      o << mroll << ',' << pitch + 0.2 << ',' << wrapDegrees(yaw + 0.3) << ',';
    else
      o << ",,,";
    o << (meas ? 3 : 0) << ',' << (outlier ? 1 : 0) << ",1,2,3,4,5,6,";
    if (meas) o << 0.7;
    o << ",1\n";
    ++g.rows;
    g.measured += meas ? 1 : 0;
    g.outliers += outlier ? 1 : 0;
    g.roll_min = std::min({g.roll_min, roll, meas ? mroll : roll});
    g.roll_max = std::max({g.roll_max, roll, meas ? mroll : roll});
  }
  g.csv = o.str();
  return g;
}

// The <svg id="..."> element of a figure, as text.
std::string figure(const std::string& html, const std::string& id) {
  const std::size_t start =
      html.find("<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"plot\" id=\"" + id + "\"");
  if (start == std::string::npos) return {};
  const std::size_t end = html.find("</svg>", start);
  return html.substr(start, end - start);
}

int count(const std::string& text, const std::string& needle) {
  int n = 0;
  for (std::size_t p = text.find(needle); p != std::string::npos; p = text.find(needle, p + 1)) ++n;
  return n;
}

double attribute(const std::string& svg, const std::string& name) {
  // (std::regex is avoided: GCC 12 warns inside it under the sanitizers)
  const std::size_t p = svg.find(name + "=\"");
  if (p == std::string::npos) return NAN;
  return std::stod(svg.substr(p + name.size() + 2));
}

// The group <g class="cls" ...> ... </g> inside a figure.
std::string group(const std::string& svg, const std::string& cls) {
  const std::size_t start = svg.find("<g class=\"" + cls + "\"");
  if (start == std::string::npos) return {};
  return svg.substr(start, svg.find("</g>", start) - start);
}

TEST(FlightLog, ReadsGeneratedLog) {
  const Generated g = generate();
  FlightLog log;
  std::string error;
  ASSERT_TRUE(parseFlightLog(g.csv, "gen.csv", log, error)) << error;
  ASSERT_EQ(static_cast<int>(log.rows.size()), g.rows);
  EXPECT_TRUE(log.has_euler_rates && log.has_sigma_rates && log.has_reprojection && log.has_flags);
  EXPECT_FALSE(log.rows[3].has_measurement);
  EXPECT_TRUE(log.rows[5].has_measurement && log.rows[5].outlier);
  EXPECT_NEAR(log.rows[1].t_s, 100.1, 1e-12);
  EXPECT_EQ(log.rows[1].line, 3);
  EXPECT_DOUBLE_EQ(log.rows[0].euler_rates_dps[2], 3.0);
  EXPECT_DOUBLE_EQ(log.rows[0].sigma_rates_dps[0], 4.0);
}

TEST(FlightLog, ColumnsFoundByNameInAnyOrder) {
  const std::string csv =
      "outlier,tags,meas_yaw_deg,meas_pitch_deg,meas_roll_deg,sigma_yaw_deg,sigma_pitch_deg,"
      "sigma_roll_deg,r_dps,q_dps,p_dps,yaw_deg,pitch_deg,roll_deg,t_s,frame\r\n"
      "0,4,3,2,1,0.3,0.2,0.1,9,8,7,30,20,10,0.5,img_0001.pgm\r\n";
  FlightLog log;
  std::string error;
  ASSERT_TRUE(parseFlightLog(csv, "x.csv", log, error)) << error;
  ASSERT_EQ(log.rows.size(), 1u);
  const LogRow& r = log.rows[0];
  EXPECT_DOUBLE_EQ(r.attitude_deg[0], 10);
  EXPECT_DOUBLE_EQ(r.attitude_deg[2], 30);
  EXPECT_DOUBLE_EQ(r.measured_deg[0], 1);
  EXPECT_DOUBLE_EQ(r.body_rates_dps[0], 7);
  EXPECT_DOUBLE_EQ(r.sigma_deg[2], 0.3);
  EXPECT_EQ(r.tags, 4);
  EXPECT_FALSE(log.has_euler_rates);
  // A quoted frame name with a comma and a quote in it (RFC 4180) is one field.
  const std::string quoted = csv.substr(0, csv.find('\n') + 1) +
                             "0,4,3,2,1,0.3,0.2,0.1,9,8,7,30,20,10,0.5,\"img,\"\"1\"\".pgm\"\n";
  ASSERT_TRUE(parseFlightLog(quoted, "q.csv", log, error)) << error;
  EXPECT_DOUBLE_EQ(log.rows[0].t_s, 0.5);
}

TEST(FlightLog, BadInputNamesLineAndColumn) {
  const std::string header = generate().csv.substr(0, std::string(kHeader).size());
  const std::string good = "0,1.0,1,2,3,4,5,6,1,1,1,,,,0,0,1,2,3,4,5,6,,0\n";
  struct Case {
    std::string body, expect;
  } cases[] = {
      {good + "1,1.1,abc,2,3,4,5,6,1,1,1,,,,0,0,1,2,3,4,5,6,,0\n",
       "x.csv:3: column 'roll_deg': 'abc'"},
      {good + "1,1.1,1,2,3\n", "x.csv:3: expected 24 fields, found 5"},
      {good + "1,1.1,1,2,3,4,5,6,1,1,1,5,,,1,0,1,2,3,4,5,6,,0\n", "x.csv:3: meas_roll_deg"},
      {good + "1,1.1,1,2,3,4,5,6,1,1,1,,,,0,2,1,2,3,4,5,6,,0\n", "x.csv:3: column 'outlier'"},
      {good + "1,0.5,1,2,3,4,5,6,1,1,1,,,,0,0,1,2,3,4,5,6,,0\n", "x.csv:3: t_s goes backwards"},
      {good + "1,nan,1,2,3,4,5,6,1,1,1,,,,0,0,1,2,3,4,5,6,,0\n", "x.csv:3: column 't_s': 'nan'"},
  };
  for (const Case& c : cases) {
    FlightLog log;
    std::string error;
    EXPECT_FALSE(parseFlightLog(header + c.body, "x.csv", log, error)) << c.expect;
    EXPECT_NE(error.find(c.expect), std::string::npos) << "got: " << error;
  }
  FlightLog log;
  std::string error;
  EXPECT_FALSE(parseFlightLog("frame,t_s,roll_deg\n", "x.csv", log, error));
  EXPECT_NE(error.find("x.csv:1: header has no column 'pitch_deg'"), std::string::npos) << error;
  EXPECT_FALSE(parseFlightLog("", "x.csv", log, error));
  EXPECT_NE(error.find("empty file"), std::string::npos) << error;
  EXPECT_FALSE(readFlightLog("/nonexistent/dir/log.csv", log, error));
  EXPECT_NE(error.find("/nonexistent/dir/log.csv: cannot open"), std::string::npos) << error;
}

// Before the filter is initialised the loop leaves the filtered columns empty.
TEST(FlightLog, RowsBeforeTheFilterStartsHaveNoEstimate) {
  const std::string header = std::string(kHeader);
  const std::string csv = header + "0,1.0,,,,,,,,,,1,2,3,2,0,,,,,,,0.5,0\n" +
                          "1,1.1,1,2,3,4,5,6,1,1,1,1,2,3,2,0,1,2,3,4,5,6,0.5,1\n";
  FlightLog log;
  std::string error;
  ASSERT_TRUE(parseFlightLog(csv, "x.csv", log, error)) << error;
  ASSERT_EQ(log.rows.size(), 2u);
  EXPECT_FALSE(log.rows[0].has_estimate);
  EXPECT_TRUE(log.rows[0].has_measurement);
  EXPECT_TRUE(log.rows[1].has_estimate);
  const std::string html = renderReport(log, "x.csv");
  // The first measurement is drawn; the filtered line starts at the second row.
  EXPECT_EQ(count(group(figure(html, "attitude-roll"), "meas"), "<circle"), 2);
  EXPECT_EQ(count(group(figure(html, "residual-roll"), "meas"), "<circle"), 1);
  // Half-empty filtered columns are an error.
  EXPECT_FALSE(parseFlightLog(header + "0,1.0,1,,,,,,,,,,,,0,0,,,,,,,,0\n", "x.csv", log, error));
  EXPECT_NE(error.find("x.csv:2: the filtered columns"), std::string::npos) << error;
}

TEST(FlightLog, SmoothedColumnsAreReadAndPlotted) {
  const std::string header =
      "frame,t_s,roll_deg,pitch_deg,yaw_deg,p_dps,q_dps,r_dps,sigma_roll_deg,sigma_pitch_deg,"
      "sigma_yaw_deg,meas_roll_deg,meas_pitch_deg,meas_yaw_deg,tags,outlier,smoothed_roll_deg,"
      "smoothed_pitch_deg,smoothed_yaw_deg,smoothed_p_dps,smoothed_q_dps,smoothed_r_dps,"
      "smoothed_sigma_roll_deg,smoothed_sigma_pitch_deg,smoothed_sigma_yaw_deg,smoothed_outlier\n";
  const std::string csv =
      header +
      "a,1.0,1,2,3,0,0,1,0.1,0.1,0.1,1,2,3,4,0,1.5,2.5,3.5,0,0,2,0.05,0.06,0.07,0\n"
      "b,1.1,1,2,3,0,0,1,0.1,0.1,0.1,,,,0,0,,,,,,,,,,\n";
  FlightLog log;
  std::string error;
  ASSERT_TRUE(parseFlightLog(csv, "s.csv", log, error)) << error;
  ASSERT_TRUE(log.has_smoothed);
  ASSERT_EQ(log.rows.size(), 2u);
  EXPECT_TRUE(log.rows[0].has_smoothed_estimate);
  EXPECT_DOUBLE_EQ(log.rows[0].smoothed_deg[2], 3.5);
  EXPECT_DOUBLE_EQ(log.rows[0].smoothed_rates_dps[2], 2.0);
  EXPECT_DOUBLE_EQ(log.rows[0].smoothed_sigma_deg[1], 0.06);
  EXPECT_FALSE(log.rows[1].has_smoothed_estimate);
  const std::string html = renderReport(log, "s.csv");
  EXPECT_NE(html.find("smoothed attitude sigma"), std::string::npos);
  EXPECT_NE(html.find("smoothed body rates"), std::string::npos);
  // Half a smoothed row is an error that names the line.
  const std::string bad =
      header + "a,1.0,1,2,3,0,0,1,0.1,0.1,0.1,1,2,3,4,0,1.5,,3.5,0,0,2,0.05,0.06,0.07,0\n";
  EXPECT_FALSE(parseFlightLog(bad, "s.csv", log, error));
  EXPECT_NE(error.find("s.csv:2:"), std::string::npos) << error;
  // A forward-only log has no smoothed figures.
  ASSERT_TRUE(parseFlightLog(generate().csv, "g.csv", log, error)) << error;
  EXPECT_FALSE(log.has_smoothed);
  EXPECT_EQ(renderReport(log, "g.csv").find("smoothed attitude sigma"), std::string::npos);
}

TEST(Report, FiguresMatchTheLog) {
  const Generated g = generate();
  FlightLog log;
  std::string error;
  ASSERT_TRUE(parseFlightLog(g.csv, "gen.csv", log, error)) << error;
  const std::string html = renderReport(log, "gen.csv");

  for (const char* id : {"attitude-roll", "attitude-pitch", "attitude-yaw", "residual-roll",
                         "residual-pitch", "residual-yaw", "sigma", "body-rates", "euler-rates",
                         "sigma-rates", "quality", "reprojection"})
    EXPECT_FALSE(figure(html, id).empty()) << "missing figure " << id;

  for (const char* id : {"attitude-roll", "attitude-yaw", "residual-pitch"}) {
    const std::string svg = figure(html, id);
    // One cross per rejected measurement, one dot per accepted one.
    EXPECT_EQ(count(svg, "class=\"outlier\""), g.outliers) << id;
    EXPECT_EQ(count(group(svg, "meas"), "<circle"), g.measured - g.outliers) << id;
    // Shared time axis: exactly the log's time span.
    EXPECT_NEAR(attribute(svg, "data-x-min"), 100.0, 1e-6) << id;
    EXPECT_NEAR(attribute(svg, "data-x-max"), 119.9, 1e-6) << id;
  }
  // Roll axis holds every filtered and measured value, and is not padded beyond one step.
  const std::string roll = figure(html, "attitude-roll");
  const double y_min = attribute(roll, "data-y-min"), y_max = attribute(roll, "data-y-max");
  EXPECT_LE(y_min, g.roll_min);
  EXPECT_GE(y_max, g.roll_max);
  EXPECT_LT(y_max - y_min, 1.5 * (g.roll_max - g.roll_min));
  // Residuals of accepted roll measurements are within +-0.4 deg, and yaw residuals are
  // wrapped (0.3 deg, not 360): the residual-yaw axis is small although yaw wraps.
  const std::string ryaw = figure(html, "residual-yaw");
  EXPECT_GE(attribute(ryaw, "data-y-min"), -2.0);
  EXPECT_LE(attribute(ryaw, "data-y-max"), 2.0);
  // The yaw line is broken where it wraps from +180 to -180: several "M" moves.
  const std::string yaw_line = group(figure(html, "attitude-yaw"), "filtered");
  EXPECT_GE(count(yaw_line, "M"), 2);
  const std::string roll_line = group(roll, "filtered");
  EXPECT_EQ(count(roll_line, "M"), 1);
  // Summary numbers.
  EXPECT_NE(html.find("<td id=\"outliers\">" + std::to_string(g.outliers) + "</td>"),
            std::string::npos);
  EXPECT_NE(html.find("<td id=\"measured\">" + std::to_string(g.measured) + "</td>"),
            std::string::npos);
  // Self-contained: no scripts, no external resources.
  EXPECT_EQ(html.find("<script"), std::string::npos);
  EXPECT_EQ(html.find("http://"), html.find("http://www.w3.org/2000/svg"));
  EXPECT_EQ(html.find("https://"), std::string::npos);
}

TEST(Report, LongLogLineIsReducedButKeepsTheEnvelope) {
  std::vector<double> t, v;
  for (int i = 0; i < 100000; ++i) {
    t.push_back(i * 0.001);
    v.push_back(i == 54321 ? 60.0 : std::sin(i * 0.001));
  }
  SvgPlot plot("p", "p", "deg");
  plot.addLine("x", "filtered", "#000", t, v);
  const std::string svg = plot.render(0.0, 99.999);
  EXPECT_LT(svg.size(), 200000u);  // ~2 points per pixel column, not 100000 points
  EXPECT_DOUBLE_EQ(attribute(svg, "data-y-max"), 60.0);  // the spike still sets the range
  // and is drawn: some vertex sits at the top of the plot area (y = 26 px).
  EXPECT_NE(group(svg, "filtered").find(",26.0"), std::string::npos);
}

TEST(Report, EmptyLogGivesAPageSayingSo) {
  FlightLog log;
  std::string error;
  ASSERT_TRUE(parseFlightLog(kHeader, "e.csv", log, error)) << error;
  const std::string html = renderReport(log, "e.csv");
  EXPECT_NE(html.find("no rows"), std::string::npos);
  EXPECT_EQ(html.find("<svg"), std::string::npos);
}

TEST(Report, NiceAxis) {
  const NiceAxis a = niceAxis(-7.3, 12.1, 5);
  EXPECT_DOUBLE_EQ(a.step, 5.0);
  EXPECT_DOUBLE_EQ(a.lo, -10.0);
  EXPECT_DOUBLE_EQ(a.hi, 15.0);
  const NiceAxis b = niceAxis(0.0, 0.0, 5);
  EXPECT_LT(b.lo, 0.0);
  EXPECT_GT(b.hi, 0.0);
  EXPECT_DOUBLE_EQ(wrapDegrees(190.0), -170.0);
  EXPECT_DOUBLE_EQ(wrapDegrees(-180.0), 180.0);
  EXPECT_DOUBLE_EQ(wrapDegrees(-359.0), 1.0);
}

// The command: writes the page, and a bad log fails with the line in the message.
TEST(ReportCommand, WritesFileAndReportsBadLine) {
  char dir_template[] = "/tmp/tagtruth_report_XXXXXX";
  ASSERT_NE(mkdtemp(dir_template), nullptr);
  const std::string dir = dir_template;
  { std::ofstream(dir + "/log.csv") << generate().csv; }
  const std::string exe = tagtruth::testing::tagtruthCommand();
  const std::string ok_cmd = exe + " report " + dir + "/log.csv -o " + dir + "/r.html 2>&1";
  EXPECT_EQ(std::system(ok_cmd.c_str()), 0);
  std::ifstream page(dir + "/r.html");
  std::stringstream text;
  text << page.rdbuf();
  EXPECT_NE(text.str().find("id=\"attitude-roll\""), std::string::npos);

  {
    std::ofstream(dir + "/bad.csv") << kHeader << "0,1.0,1,2,3,4,5,6,1,1,1,,,,0,0,1,2,3,4,5,6,,0\n"
                                    << "1,1.1,1,2,3,4,5,6,1,1,1,,,,zero,0,1,2,3,4,5,6,,0\n";
  }
  const std::string bad_cmd =
      exe + " report " + dir + "/bad.csv -o " + dir + "/b.html 2>" + dir + "/err.txt";
  EXPECT_EQ(WEXITSTATUS(std::system(bad_cmd.c_str())), 1);
  std::ifstream err(dir + "/err.txt");
  std::stringstream err_text;
  err_text << err.rdbuf();
  EXPECT_NE(err_text.str().find("bad.csv:3: column 'tags': 'zero' is not a number"),
            std::string::npos)
      << err_text.str();
  EXPECT_NE(access((dir + "/b.html").c_str(), F_OK), 0);  // no page for a bad log
  std::system(("rm -rf " + dir).c_str());
}

}  // namespace
}  // namespace tagtruth::firmware

namespace tagtruth::firmware {
namespace {

// The run metadata beside a log (run_metadata.hpp) is shown as the report's "Run" table;
// a broken one is said to be broken and the figures still come.
TEST(Report, ShowsTheRunMetadataBesideTheLog) {
  const std::string dir = ::testing::TempDir();
  const std::string csv = dir + "/tagtruth_report_meta_" + std::to_string(::getpid()) + ".csv";
  FlightLog log;
  std::string error;
  ASSERT_TRUE(parseFlightLog(generate().csv, csv, log, error)) << error;
  EXPECT_EQ(renderReport(log, csv).find("<table class=\"metadata\">"), std::string::npos)
      << "no metadata file: no table";
  std::ofstream(csv + ".json")
      << R"({"state":"stopped","software":{"name":"tagtruth","version":"0.1.0"},)"
      << R"("start_utc":"2026-12-16T10:00:00.000000Z","counts":{"frames":200},)"
      << R"("clock":{"start":{"known":true,"synchronised":false,"estimated_error_s":16.0,)"
      << R"("max_error_s":16.0},"steps_seen":1},"configuration":{"toml":"[filter]\n"},)"
      << R"("pivot":{"state":"locked","given":false,"moves":0,"p_B_m":[0.5,0,0],)"
      << R"("p_C_m":[0,0,2],"covariance_m2":null},"smoothing":"second pass: held"})";
  std::string html = renderReport(log, csv);
  EXPECT_NE(html.find("<table class=\"metadata\">"), std::string::npos);
  EXPECT_NE(html.find("tagtruth 0.1.0"), std::string::npos);
  EXPECT_NE(html.find("NOT synchronised, estimated error 16.0 s"), std::string::npos) << html;
  EXPECT_NE(html.find("clock steps seen (not applied): 1"), std::string::npos);
  EXPECT_NE(html.find("locked (learnt), p_B [0.5,0,0] m, p_C [0,0,2] m, moves 0"),
            std::string::npos)
      << html;
  EXPECT_NE(html.find("second pass: held"), std::string::npos);
  std::ofstream(csv + ".json") << "{\"state\": \"runn";  // torn
  html = renderReport(log, csv);
  EXPECT_NE(html.find("not valid JSON: not shown"), std::string::npos);
  EXPECT_NE(html.find("id=\"attitude-roll\""), std::string::npos);
  std::remove((csv + ".json").c_str());
}

}  // namespace
}  // namespace tagtruth::firmware
