// `tagtruth compare TRUTH.csv THEIRS.csv ...`: a testbed's attitude log against the truth
// (compare/attitude_compare.hpp for the maths, compare/estimate_log.hpp for the inputs).
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "app/args.hpp"
#include "compare/attitude_compare.hpp"
#include "compare/compare_report.hpp"
#include "compare/estimate_log.hpp"
#include "config/config.hpp"

namespace tagtruth::firmware {

namespace {

void printCompareUsage(std::FILE* out) {
  std::fprintf(
      out,
      "usage: tagtruth compare TRUTH.csv THEIRS.csv --time-column NAME --attitude FORMAT:COLUMNS\n"
      "                        [--truth-time utc_s|t_s] [--time-offset S | --estimate-offset]\n"
      "                        [-o OUT.html] [--errors OUT.csv] [--json]\n\n"
      "Compares a testbed's own attitude log (THEIRS.csv, a CSV with a header row) with\n"
      "tagtruth's truth log (its smoothed columns when present, else the filtered ones),\n"
      "interpolated at THEIRS's times (slerp). Samples outside the truth or across its gaps\n"
      "are flagged, not compared. Prints the error as a rotation angle and per body axis\n"
      "(RMS, 95th percentile, max), the bias (mean error rotation), the noise without it,\n"
      "and the truth's own sigma over the same samples.\n\n"
      "  --time-column NAME   THEIRS's time column, seconds (UTC, or see --time-offset)\n"
      "  --attitude FORMAT:COLUMNS  q_wxyz:W,X,Y,Z or q_xyzw:X,Y,Z,W (q_IB, body to inertial),\n"
      "                       or eulerABC_deg|rad:C1,C2,C3 with R_IB = R_A(C3) R_B(C2) R_C(C1),\n"
      "                       e.g. euler321_deg:roll,pitch,yaw; sequences 121 .. 323\n"
      "  --truth-time utc_s|t_s  the truth's clock (default utc_s)\n"
      "  --time-offset S      truth time = THEIRS time + S (default 0)\n"
      "  --estimate-offset    find the offset from the motion (and its sigma); with\n"
      "                       --time-offset the scan is centred there (range +-2 s)\n"
      "  -o OUT.html          self-contained HTML report with plots\n"
      "  --errors OUT.csv     per-sample errors\n"
      "  --json               print one JSON document instead of the text summary\n");
}

bool parseSeconds(const char* text, double& out) {
  char* end = nullptr;
  errno = 0;
  out = std::strtod(text, &end);
  return end != text && *end == '\0' && errno != ERANGE && std::isfinite(out);
}

bool writeFile(const std::string& path, const std::string& text, std::string& error) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) {
    error = path + ": cannot create: " + std::strerror(errno);
    return false;
  }
  const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  const int saved = errno;
  if (std::fclose(f) != 0 || !ok) {
    error = path + ": writing failed: " + std::strerror(ok ? errno : saved);
    return false;
  }
  return true;
}

void printSummary(const CompareResult& r, const CompareSources& src) {
  std::printf(
      "compare: %zu samples of %s against %s (%s, %s); %zu flagged (%zu outside, %zu in gaps)\n",
      r.compared, src.estimate_path.c_str(), src.truth_path.c_str(),
      src.truth_smoothed ? "smoothed" : "filtered", src.truth_time.c_str(), r.outside + r.gap,
      r.outside, r.gap);
  if (r.offset_estimated) {
    std::printf("offset: %.6f s +- %.6f s (estimated)\n", r.offset_s, r.offset_sigma_s);
  } else {
    std::printf("offset: %.6f s (given)\n", r.offset_s);
  }
  std::printf("error: RMS %.4f deg, p95 %.4f deg, max %.4f deg\n", core::rad2deg(r.angle.rms),
              core::rad2deg(r.angle.p95), core::rad2deg(r.angle.max));
  const char* names[3] = {"x", "y", "z"};
  for (int a = 0; a < 3; ++a)
    std::printf("  about body %s: RMS %.4f, p95 %.4f, max %.4f, bias %+.4f, noise RMS %.4f deg\n",
                names[a], core::rad2deg(r.axis[a].rms), core::rad2deg(r.axis[a].p95),
                core::rad2deg(r.axis[a].max), core::rad2deg(r.bias_rad[a]),
                core::rad2deg(r.noise_rms_axis[a]));
  std::printf("bias: %.4f deg about [%.4f, %.4f, %.4f]; noise RMS (bias removed) %.4f deg\n",
              core::rad2deg(r.bias_angle), r.bias_axis[0], r.bias_axis[1], r.bias_axis[2],
              core::rad2deg(r.noise_rms));
  std::printf("truth sigma over the same samples: RMS %.4f deg\n",
              core::rad2deg(r.truth_sigma_rms));
}

}  // namespace

int cmdCompare(int argc, char** argv) {
  std::string truth_path, estimate_path, time_column, attitude_spec, html_path, errors_path;
  std::string truth_time = "utc_s";
  CompareOptions options;
  bool json = false;
  std::vector<std::string> logs;
  ArgParser args("tagtruth compare", " (try tagtruth compare --help)");
  args.help(printCompareUsage)
      .option({"--time-column"}, time_column)
      .option({"--attitude"}, attitude_spec)
      .option({"--truth-time"},
              [&](const std::string&, const std::string& v) -> std::string {
                truth_time = v;
                if (truth_time != "utc_s" && truth_time != "t_s")
                  return "--truth-time: expected utc_s or t_s, got '" + v + "'";
                return "";
              })
      .option({"--time-offset"},
              [&](const std::string&, const std::string& v) -> std::string {
                if (!parseSeconds(v.c_str(), options.offset_s))
                  return "--time-offset: '" + v + "' is not a number of seconds";
                return "";
              })
      .flag({"--estimate-offset"}, options.estimate_offset)
      .option({"-o", "--output"}, html_path)
      .option({"--errors"}, errors_path)
      .flag({"--json"}, json)
      .positionals(logs, 2,
                   [](const std::vector<std::string>&, const std::string& extra) {
                     return "two logs only (TRUTH.csv THEIRS.csv), got '" + extra + "' too";
                   })
      .loneDashIsOption(true);
  int exit_code = kExitOk;
  if (!args.parseOrExit(argc, argv, exit_code)) return exit_code;
  if (logs.size() > 0) truth_path = logs[0];
  if (logs.size() > 1) estimate_path = logs[1];
  if (truth_path.empty() || estimate_path.empty() || time_column.empty() || attitude_spec.empty()) {
    std::fprintf(stderr,
                 "tagtruth compare: needs TRUTH.csv, THEIRS.csv, --time-column and --attitude\n");
    printCompareUsage(stderr);
    return kExitBadConfig;
  }

  // A log that cannot be read at all is a runtime failure (exit 1, as a missing folder is
  // for replay); everything wrong inside one is bad input (exit 2).
  for (const std::string& file : {truth_path, estimate_path}) {
    if (std::FILE* f = std::fopen(file.c_str(), "rb")) {
      std::fclose(f);
    } else {
      std::fprintf(stderr, "tagtruth compare: %s: cannot open: %s\n", file.c_str(),
                   std::strerror(errno));
      return kExitFailure;
    }
  }
  std::string error;
  AttitudeFormat format;
  if (!parseAttitudeFormat(attitude_spec, format, error)) {
    std::fprintf(stderr, "tagtruth compare: %s\n", error.c_str());
    return kExitBadConfig;
  }
  TruthLog truth;
  if (!readTruthLog(truth_path, truth_time == "utc_s" ? TruthTime::kUtc : TruthTime::kLoop, truth,
                    error)) {
    std::fprintf(stderr, "tagtruth compare: %s\n", error.c_str());
    return kExitBadConfig;
  }
  std::vector<EstimateSample> estimate;
  if (!readEstimateLog(estimate_path, time_column, format, estimate, error)) {
    std::fprintf(stderr, "tagtruth compare: %s\n", error.c_str());
    return kExitBadConfig;
  }
  CompareResult result;
  if (!compareAttitude(truth.samples, estimate, options, result, error)) {
    std::fprintf(stderr, "tagtruth compare: %s against %s: %s\n", estimate_path.c_str(),
                 truth_path.c_str(), error.c_str());
    return kExitBadConfig;
  }
  CompareSources sources;
  sources.truth_path = truth_path;
  sources.estimate_path = estimate_path;
  sources.truth_time = truth_time;
  sources.truth_smoothed = truth.smoothed;
  sources.attitude_spec = attitude_spec;
  sources.time_column = time_column;
  if (!html_path.empty() && !writeFile(html_path, renderCompareReport(result, sources), error)) {
    std::fprintf(stderr, "tagtruth compare: %s\n", error.c_str());
    return kExitFailure;
  }
  if (!errors_path.empty() && !writeFile(errors_path, compareErrorsCsv(result), error)) {
    std::fprintf(stderr, "tagtruth compare: %s\n", error.c_str());
    return kExitFailure;
  }
  if (json) {
    std::fputs(compareJson(result, sources).c_str(), stdout);
  } else {
    printSummary(result, sources);
  }
  return kExitOk;
}

}  // namespace tagtruth::firmware
