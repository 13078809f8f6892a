// tagtruth run: its options; the run itself (the real-time loop with the live page, raw
// recording, real-time scheduling and the systemd notifications) is app/run_session.
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "app/args.hpp"
#include "app/commands.hpp"
#include "app/run_session.hpp"
#include "config/config.hpp"

namespace tagtruth::firmware {

namespace {

void printRunHelp(std::FILE* out) {
  std::fprintf(out,
               "usage: tagtruth run [--config FILE] [--frames N] [--csv OUT] [--camera-frame]\n"
               "                    [--record DIR] [--live [ADDR:]PORT | --no-live]\n\n"
               "The real-time loop: frames from [camera] source, tag detection, body pose,\n"
               "inertial attitude, EKF, outputs. Without --config it runs the built-in\n"
               "simulated testbed in real time at 30 fps. Prints a read-out of attitude,\n"
               "body rates and sigma twice a second and per-stage latency every 10 s and at\n"
               "exit; Ctrl-C (SIGINT), SIGTERM, SIGHUP or SIGPIPE (stdout closed) stops cleanly\n"
               "and flushes the CSV log and any recording (a second Ctrl-C kills). CSV rows\n"
               "reach the kernel at least twice a second, row by row when OUT is a pipe.\n\n"
               "  --config FILE    TOML configuration (docs/configuration.md)\n"
               "  --frames N       stop after N processed frames\n"
               "  --csv OUT        write the CSV log (one row per frame) to OUT, and the run\n"
               "                   metadata to OUT.json (docs/csv-log.md)\n"
               "  --camera-frame   without a calibration, report attitude in the camera frame\n"
               "                   (otherwise run refuses to start without one)\n"
               "  --record DIR     record the raw frames into DIR in the replay format (images,\n"
               "                   timestamps.csv, config.toml); replay with tagtruth replay DIR\n"
               "  --live [ADDR:]PORT  serve the live page there (default [liveview] bind and\n"
               "                   port: 0.0.0.0:8080); [::1]:PORT for IPv6\n"
               "  --no-live        no live page\n");
}

bool parseCount(const char* text, std::uint64_t& out) {
  char* end = nullptr;
  errno = 0;
  const unsigned long long v = std::strtoull(text, &end, 10);
  // ERANGE: a count past 64 bits is an error, not "forever" (strtoull's ULLONG_MAX).
  if (end == text || *end != '\0' || text[0] == '-' || errno == ERANGE) return false;
  out = v;
  return true;
}

// "PORT", "ADDR:PORT" or "[ADDR]:PORT" (IPv6).
bool parseListen(const std::string& text, std::string& address, int& port) {
  std::string host, port_text = text;
  if (!text.empty() && text.front() == '[') {
    const std::size_t close = text.find("]:");
    if (close == std::string::npos) return false;
    host = text.substr(1, close - 1);
    port_text = text.substr(close + 2);
  } else if (const std::size_t colon = text.rfind(':'); colon != std::string::npos) {
    host = text.substr(0, colon);
    port_text = text.substr(colon + 1);
    if (host.find(':') != std::string::npos) return false;  // bare IPv6: needs brackets
  }
  std::uint64_t p = 0;
  if (!parseCount(port_text.c_str(), p) || p > 65535) return false;
  if (!host.empty()) address = host;
  port = static_cast<int>(p);
  return true;
}

}  // namespace

int cmdRun(int argc, char** argv) {
  std::string config_path, csv_path, record_dir, live_spec;
  std::uint64_t frames = 0;
  bool camera_frame = false, no_live = false;
  ArgParser args("tagtruth run", " (try tagtruth run --help)");
  args.help(printRunHelp)
      .option({"--config"}, config_path)
      .option({"--csv"}, csv_path)
      .option({"--record"}, record_dir)
      .option({"--live"}, live_spec)
      .flag({"--no-live"}, no_live)
      .option({"--frames"},
              [&](const std::string&, const std::string& v) -> std::string {
                if (!parseCount(v.c_str(), frames) || frames == 0)
                  return "--frames: expected a positive integer, got '" + v + "'";
                return "";
              })
      .flag({"--camera-frame"}, camera_frame);
  int exit_code = kExitOk;
  if (!args.parseOrExit(argc, argv, exit_code)) return exit_code;
  if (no_live && !live_spec.empty()) {
    std::fprintf(stderr, "tagtruth run: --live and --no-live contradict each other\n");
    return kExitBadConfig;
  }

  Config config = defaultConfig();
  std::string error;
  if (!config_path.empty() && !loadConfig(config_path, config, error)) {
    std::fprintf(stderr, "tagtruth run: %s\n", error.c_str());
    return kExitBadConfig;
  }
  if (no_live) config.liveview.enabled = false;
  if (!live_spec.empty()) {
    if (!parseListen(live_spec, config.liveview.bind_address, config.liveview.port)) {
      std::fprintf(stderr,
                   "tagtruth run: --live: expected PORT, ADDR:PORT or [ADDR]:PORT, got '%s'\n",
                   live_spec.c_str());
      return kExitBadConfig;
    }
    config.liveview.enabled = true;
  }
  RunSessionOptions session;
  session.config_path = config_path;
  session.csv_path = csv_path;
  session.record_dir = record_dir;
  session.frames = frames;
  session.camera_frame = camera_frame;
  return runSession(config, session);
}

}  // namespace tagtruth::firmware
