// `tagtruth run` as a test engineer starts it: the built binary on the simulated testbed,
// with --record (then replayed to the same CSV), the live page and control socket from
// [liveview], a port that is already taken, systemd's notify socket, [realtime], and
// clean SIGINT shutdown with the per-stage latency report.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tagtruth_process.hpp"

namespace {

namespace fs = std::filesystem;

using Child = tagtruth::testing::TagtruthProcess;

class RunCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("tagtruth_run_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  void write(const std::string& name, const std::string& text) const {
    std::ofstream(dir_ / name) << text;
  }
  fs::path dir_;
};

std::vector<std::vector<std::string>> readCsv(const std::string& file) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

// Minimal HTTP/1.1 request on loopback; returns the whole response.
std::string http(int port, const std::string& request) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string response;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
    (void)!::write(fd, request.data(), request.size());
    char buf[4096];
    for (;;) {
      pollfd p{fd, POLLIN, 0};
      if (::poll(&p, 1, 10000) <= 0) break;
      const ssize_t n = ::read(fd, buf, sizeof buf);
      if (n <= 0) break;
      response.append(buf, static_cast<std::size_t>(n));
    }
  }
  ::close(fd);
  return response;
}

TEST_F(RunCli, RecordThenReplayGivesTheSameFilteredAttitude) {
  Child run(
      {"run", "--no-live", "--frames", "60", "--record", path("rec"), "--csv", path("live.csv")});
  ASSERT_EQ(run.wait(), 0) << run.output();
  EXPECT_NE(run.output().find("recording raw frames into " + path("rec")), std::string::npos);
  EXPECT_NE(run.output().find("record: 60 frames in " + path("rec") + ", 0 dropped"),
            std::string::npos)
      << run.output();
  EXPECT_TRUE(fs::is_regular_file(path("rec/timestamps.csv")));
  EXPECT_TRUE(fs::is_regular_file(path("rec/config.toml")));

  Child replay({"replay", path("rec"), "--csv", path("replay.csv")});
  ASSERT_EQ(replay.wait(), 0) << replay.output();

  const auto live = readCsv(path("live.csv"));
  const auto again = readCsv(path("replay.csv"));
  ASSERT_EQ(live.size(), 61u);
  ASSERT_EQ(again.size(), live.size());
  const std::vector<std::string>& header = live[0];
  ASSERT_EQ(again[0], header);
  std::map<std::string, std::size_t> col;
  for (std::size_t i = 0; i < header.size(); ++i) col[header[i]] = i;
  int compared = 0;
  // utc_s: the recording's timestamps.csv carries it, so the replay gives each frame the
  // same Unix time as the live run.
  for (const char* name : {"t_s", "utc_s", "roll_deg", "pitch_deg", "yaw_deg", "p_dps", "q_dps",
                           "r_dps", "sigma_roll_deg", "meas_yaw_deg"}) {
    if (col.count(name) == 0) continue;
    ++compared;
    const std::size_t c = col[name];
    for (std::size_t r = 1; r < live.size(); ++r) {
      if (live[r][c].empty() && again[r][c].empty()) continue;
      if (std::string(name) == "utc_s") {
        EXPECT_FALSE(live[r][c].empty()) << "row " << r;
      }
      EXPECT_NEAR(std::atof(live[r][c].c_str()), std::atof(again[r][c].c_str()), 1e-6)
          << name << " row " << r;
    }
  }
  EXPECT_EQ(compared, 10) << "CSV columns changed? header has " << header.size();
}

// The pivot kept in the calibration store (calibration/stored_pivot.hpp), as a facility
// uses it: calibrate, a first run learns the pivot and keeps it, the next run holds it
// from its first frame and records, and the recording replays to the same attitude.
TEST_F(RunCli, TheCalibrationStoreKeepsThePivotForTheNextStartAndItsReplay) {
  write("sim.toml",
        "[camera]\nsource = \"sim\"\n[calibration]\nstore = \"" + path("cal.img") + "\"\n");
  Child calibrate(
      {"calibrate", "--config", path("sim.toml"), "--yes", "--frames-per-placement", "3"});
  ASSERT_EQ(calibrate.wait(), 0) << calibrate.output();

  Child first({"run", "--config", path("sim.toml"), "--no-live", "--frames", "120"});
  ASSERT_EQ(first.wait(), 0) << first.output();
  EXPECT_EQ(first.output().find("pivot: from the calibration store"), std::string::npos);
  EXPECT_NE(first.output().find("pivot: kept in the calibration store"), std::string::npos)
      << first.output();
  Child shown({"calib", "show", "--config", path("sim.toml")});
  ASSERT_EQ(shown.wait(), 0);
  EXPECT_NE(shown.output().find("pivot: p_B ["), std::string::npos) << shown.output();

  Child second({"run", "--config", path("sim.toml"), "--no-live", "--frames", "60", "--record",
                path("rec"), "--csv", path("live.csv")});
  ASSERT_EQ(second.wait(), 0) << second.output();
  EXPECT_NE(second.output().find("pivot: from the calibration store"), std::string::npos)
      << second.output();
  const auto live = readCsv(path("live.csv"));
  ASSERT_EQ(live.size(), 61u);
  std::map<std::string, std::size_t> col;
  for (std::size_t i = 0; i < live[0].size(); ++i) col[live[0][i]] = i;
  ASSERT_EQ(col.count("flags"), 1u);
  // Held from the first frame: every measured frame's pose used the pivot prior (32).
  int measured = 0;
  for (std::size_t r = 1; r < live.size(); ++r) {
    const int flags = std::atoi(live[r][col["flags"]].c_str());
    if ((flags & 2) == 0) continue;
    ++measured;
    EXPECT_NE(flags & 32, 0) << "row " << r;
  }
  EXPECT_GT(measured, 50);
  std::ifstream meta(path("live.csv.json"));
  const std::string json((std::istreambuf_iterator<char>(meta)), std::istreambuf_iterator<char>());
  EXPECT_NE(json.find("\"origin\": \"store\""), std::string::npos) << json;

  // The recording carries the pivot the run started with: its replay gives the same.
  Child replay({"replay", path("rec"), "--csv", path("replay.csv")});
  ASSERT_EQ(replay.wait(), 0) << replay.output();
  const auto again = readCsv(path("replay.csv"));
  ASSERT_EQ(again.size(), live.size());
  for (const char* name : {"roll_deg", "pitch_deg", "yaw_deg", "sigma_pitch_deg", "flags"})
    for (std::size_t r = 1; r < live.size(); ++r)
      EXPECT_NEAR(std::atof(live[r][col[name]].c_str()), std::atof(again[r][col[name]].c_str()),
                  1e-6)
          << name << " row " << r;

  Child forget({"calib", "forget-pivot", "--config", path("sim.toml")});
  ASSERT_EQ(forget.wait(), 0) << forget.output();
  Child third({"run", "--config", path("sim.toml"), "--no-live", "--frames", "5"});
  ASSERT_EQ(third.wait(), 0) << third.output();
  EXPECT_EQ(third.output().find("pivot: from the calibration store"), std::string::npos)
      << third.output();
}

TEST_F(RunCli, LivePageAndControlSocketComeFromTheConfig) {
  write("run.toml",
        "[liveview]\nbind = \"127.0.0.1\"\nport = 0\ntoken = \"test-token-123\"\n"
        "capture_dir = \"" +
            path("captures") + "\"\ncontrol_socket = \"" + path("ctl.sock") + "\"\n");
  Child run({"run", "--config", path("run.toml")});
  const int port = std::atoi(run.lineAfter("live view: http://127.0.0.1:", 60000).c_str());
  ASSERT_GT(port, 0) << run.output();

  const std::string page = http(port, "GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_NE(page.find("200 OK"), std::string::npos) << page.substr(0, 200);
  // Read-outs come from the running loop: wait until a few frames have gone through.
  ASSERT_TRUE(run.waitFor(" rpy ", 30000)) << run.output();
  const std::string forbidden = http(port,
                                     "POST /api/photo HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n"
                                     "X-Tagtruth-Token: wrong-token\r\nConnection: close\r\n\r\n");
  EXPECT_NE(forbidden.find(" 403 "), std::string::npos) << forbidden.substr(0, 200);

  // The control socket takes the same actions, without a token (file permissions guard it).
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::strncpy(a.sun_path, path("ctl.sock").c_str(), sizeof(a.sun_path) - 1);
  ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0) << std::strerror(errno);
  const std::string cmd = "photo\n";
  ASSERT_EQ(::write(fd, cmd.data(), cmd.size()), static_cast<ssize_t>(cmd.size()));
  std::string reply;
  char buf[512];
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 15000) <= 0) break;
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n <= 0) break;
    reply.append(buf, static_cast<std::size_t>(n));
    if (reply.find('\n') != std::string::npos) break;
  }
  ::close(fd);
  EXPECT_NE(reply.find("photo_"), std::string::npos) << reply;
  int photos = 0;
  if (fs::is_directory(path("captures")))
    for (const auto& e : fs::directory_iterator(path("captures")))
      photos += e.path().extension() == ".jpg" && fs::file_size(e.path()) > 1000 ? 1 : 0;
  EXPECT_EQ(photos, 1);

  run.signal(SIGINT);
  EXPECT_EQ(run.wait(), 0) << run.output();
  EXPECT_NE(run.output().find("stopped: "), std::string::npos) << run.output();
  for (const char* stage : {"capture", "detect", "pose", "filter", "send"})
    EXPECT_NE(run.output().find(stage), std::string::npos) << "latency line for " << stage;
}

TEST_F(RunCli, ATakenPortLeavesTheLoopRunningWithoutThePage) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  ASSERT_EQ(::listen(fd, 1), 0);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  const int port = ntohs(a.sin_port);

  Child run({"run", "--frames", "20", "--live", "127.0.0.1:" + std::to_string(port), "--csv",
             path("log.csv")});
  EXPECT_EQ(run.wait(), 0) << run.output();
  ::close(fd);
  EXPECT_NE(run.output().find("live view not started"), std::string::npos) << run.output();
  EXPECT_NE(run.output().find("done: 20 frames"), std::string::npos) << run.output();
  EXPECT_EQ(readCsv(path("log.csv")).size(), 21u);
}

TEST_F(RunCli, BadLiveAndRecordArgumentsAreClearErrors) {
  for (const char* spec : {"localhost", "127.0.0.1:99999", "::1:8080", "[::1]8080"}) {
    Child run({"run", "--live", spec, "--frames", "1"});
    EXPECT_EQ(run.wait(), 2) << spec << ": " << run.output();
    EXPECT_NE(run.output().find("--live: expected PORT, ADDR:PORT or [ADDR]:PORT"),
              std::string::npos)
        << run.output();
  }
  Child both({"run", "--live", "8081", "--no-live"});
  EXPECT_EQ(both.wait(), 2) << both.output();

  // A recording folder that already holds a recording is refused, not overwritten.
  fs::create_directories(path("rec"));
  write("rec/timestamps.csv", "frame,t_s\n");
  Child again({"run", "--no-live", "--frames", "5", "--record", path("rec")});
  EXPECT_EQ(again.wait(), 1) << again.output();
  EXPECT_NE(again.output().find("tagtruth run: --record: "), std::string::npos) << again.output();
}

TEST_F(RunCli, SystemdHearsReadyWatchdogAndStopping) {
  const std::string sock = path("notify.sock");
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::strncpy(a.sun_path, sock.c_str(), sizeof(a.sun_path) - 1);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0) << std::strerror(errno);

  // Read as systemd does, while the process runs (the datagram queue is short).
  std::vector<std::string> messages;
  std::atomic<bool> done{false};
  std::thread reader([&] {
    char buf[512];
    while (!done.load()) {
      pollfd p{fd, POLLIN, 0};
      if (::poll(&p, 1, 50) <= 0) continue;
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n > 0) messages.emplace_back(buf, static_cast<std::size_t>(n));
    }
  });
  Child run({"run", "--no-live", "--frames", "45"},
            {"NOTIFY_SOCKET=" + sock, "WATCHDOG_USEC=200000"});
  EXPECT_EQ(run.wait(), 0) << run.output();
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  done.store(true);
  reader.join();
  ::close(fd);
  ASSERT_GE(messages.size(), 3u);
  EXPECT_EQ(messages.front(), "READY=1");
  EXPECT_EQ(messages.back(), "STOPPING=1");
  int pings = 0;
  for (const std::string& m : messages) pings += m == "WATCHDOG=1" ? 1 : 0;
  // 45 frames at 30 fps is 1.5 s; a ping at most every 0.1 s: several, never zero.
  EXPECT_GE(pings, 3);
}

TEST_F(RunCli, RealtimeOptionsAreReportedAndNeverFatal) {
  write("rt.toml", "[realtime]\ncpu = 0\nfifo_priority = 1\nlock_memory = true\n");
  Child run({"run", "--no-live", "--config", path("rt.toml"), "--frames", "15"});
  EXPECT_EQ(run.wait(), 0) << run.output();
  // Applied or refused (no CAP_SYS_NICE / RLIMIT_MEMLOCK in a container): either way one
  // line per option, and the loop runs.
  EXPECT_NE(run.output().find("realtime: pinned to CPU 0"), std::string::npos) << run.output();
  EXPECT_NE(run.output().find("realtime: "), std::string::npos);
  const bool fifo = run.output().find("realtime: SCHED_FIFO priority 1") != std::string::npos;
  const bool fifo_refused = run.output().find("SCHED_FIFO") != std::string::npos;
  EXPECT_TRUE(fifo || fifo_refused) << run.output();
  EXPECT_NE(run.output().find("done: 15 frames"), std::string::npos) << run.output();
}

}  // namespace
