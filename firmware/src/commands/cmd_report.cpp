// `tagtruth report LOG.csv -o report.html`: plots of a CSV log (report/report_html.hpp).
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "app/args.hpp"
#include "report/csv_log_reader.hpp"
#include "report/report_html.hpp"

namespace tagtruth::firmware {

namespace {
void printReportUsage(std::FILE* out) {
  std::fprintf(out,
               "usage: tagtruth report LOG.csv [-o report.html]\n\n"
               "Writes a self-contained HTML page with SVG figures of a CSV log written by\n"
               "`tagtruth run` or `tagtruth replay`: filtered attitude with the raw tag\n"
               "measurements and rejected outliers, residuals, sigma and rates.\n"
               "Without -o the page goes to LOG.html beside the log.\n");
}
}  // namespace

int reportMain(int argc, char** argv) {
  std::string input, output;
  std::vector<std::string> inputs;
  ArgParser args("tagtruth report", "");
  args.help(printReportUsage)
      .option({"-o", "--output"}, output)
      .positionals(inputs, 1,
                   [](const std::vector<std::string>& have, const std::string& extra) {
                     return "one log at a time (got '" + have[0] + "' and '" + extra + "')";
                   })
      .missingValue([](const std::string& name) { return name + " needs a file name"; })
      .loneDashIsOption(true);
  int exit_code = 0;
  if (!args.parseOrExit(argc, argv, exit_code)) return exit_code;
  if (!inputs.empty()) input = inputs[0];
  if (input.empty()) {
    printReportUsage(stderr);
    return 2;
  }
  if (output.empty()) {
    const std::size_t dot = input.find_last_of('.');
    const std::size_t slash = input.find_last_of('/');
    output = (dot != std::string::npos && (slash == std::string::npos || dot > slash)
                  ? input.substr(0, dot)
                  : input) +
             ".html";
  }

  FlightLog log;
  std::string error;
  if (!readFlightLog(input, log, error)) {
    std::fprintf(stderr, "tagtruth report: %s\n", error.c_str());
    return 1;
  }
  const std::string html = renderReport(log, input);
  std::FILE* f = std::fopen(output.c_str(), "wb");
  if (f == nullptr) {
    std::fprintf(stderr, "tagtruth report: cannot write %s: %s\n", output.c_str(),
                 std::strerror(errno));
    return 1;
  }
  const bool ok = std::fwrite(html.data(), 1, html.size(), f) == html.size();
  const int saved = errno;
  if (std::fclose(f) != 0 || !ok) {
    std::fprintf(stderr, "tagtruth report: writing %s failed: %s\n", output.c_str(),
                 std::strerror(ok ? errno : saved));
    return 1;
  }
  std::printf("tagtruth report: %zu rows -> %s\n", log.rows.size(), output.c_str());
  return 0;
}

}  // namespace tagtruth::firmware
