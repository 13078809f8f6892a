// The repository's clients and an independent MAVLink decoder against a real
// `tagtruth run` (simulated testbed) on loopback:
// - clients/python/tagtruth_client.py (python3) and clients/octave/tagtruth_receive.m
//   (Debian's octave with octave-sockets) each receive native packets of version 1 and
//   version 2 from two outputs of one run; every packet must decode, and its values
//   must equal the CSV log's row of the same frame.
// - node-mavlink (tests/node/decode_mavlink.cjs) decodes the run's MAVLink stream:
//   0 CRC errors, ODOMETRY's quaternion equal to ATTITUDE_QUATERNION's, its covariance
//   finite, positive and equal to the CSV's sigma, reset_counter stepping exactly where
//   the CSV flags a re-initialisation.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "stream_text.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/wire/crc32.hpp"
#include "tagtruth/core/wire/telemetry_packet.hpp"
#include "tagtruth_process.hpp"

extern char** environ;

namespace tagtruth {
namespace {

namespace fs = std::filesystem;
using Row = std::vector<std::string>;

fs::path tempDir(const std::string& name) {
  const fs::path dir =
      fs::temp_directory_path() / ("tagtruth_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

int freeUdpPort() {
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  ::inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

// Starts `/bin/sh -c command` with stdout and stderr to `log`.
pid_t spawnShell(const std::string& command, const fs::path& log) {
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  std::string c = command;
  char sh[] = "/bin/sh", dash_c[] = "-c";
  char* argv[] = {sh, dash_c, c.data(), nullptr};
  pid_t pid = -1;
  if (::posix_spawn(&pid, "/bin/sh", &fa, nullptr, argv, environ) != 0) pid = -1;
  posix_spawn_file_actions_destroy(&fa);
  return pid;
}

int waitExit(pid_t pid) {
  int status = 0;
  if (::waitpid(pid, &status, 0) != pid) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

bool waitForFile(const fs::path& p, int timeout_ms) {
  for (int waited = 0; waited < timeout_ms; waited += 50) {
    if (fs::exists(p)) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

using testing::slurp;
using testing::splitCsv;

// A CSV file: its header and rows.
struct Table {
  Row header;
  std::vector<Row> rows;
  [[nodiscard]] int col(const std::string& name) const {
    const auto it = std::find(header.begin(), header.end(), name);
    return it == header.end() ? -1 : static_cast<int>(it - header.begin());
  }
  [[nodiscard]] double num(const Row& r, const std::string& name) const {
    const int c = col(name);
    if (c < 0 || static_cast<std::size_t>(c) >= r.size() || r[static_cast<std::size_t>(c)].empty())
      return NAN;
    return std::stod(r[static_cast<std::size_t>(c)]);
  }
};

Table readCsv(const fs::path& p) {
  Table t;
  std::ifstream f(p);
  std::string line;
  if (std::getline(f, line)) t.header = splitCsv(line);
  while (std::getline(f, line)) t.rows.push_back(splitCsv(line));
  return t;
}

// `tagtruth run --frames N --no-live --csv` with the given config; returns its exit code.
int runTagtruth(const fs::path& dir, const std::string& config_text, int frames) {
  const fs::path config = dir / "run.toml";
  std::ofstream(config) << config_text;
  const std::string cmd = tagtruth::testing::tagtruthCommand() + " run --no-live --config " +
                          config.string() + " --frames " + std::to_string(frames) + " --csv " +
                          (dir / "run.csv").string();
  return waitExit(spawnShell(cmd, dir / "run.log"));
}

// Compares every packet a client wrote with the CSV row of its frame; returns the number
// of packets of each version (index 1, 2) that matched.
void compareWithCsv(const Table& packets, const Table& run, const std::string& who, int counts[3]) {
  std::map<long long, const Row*> by_frame;
  for (const Row& r : run.rows) by_frame[std::stoll(r[0])] = &r;
  const struct {
    const char* csv;
    const char* packet;
    bool degrees;
  } fields[] = {{"roll_deg", "roll_rad", true},
                {"pitch_deg", "pitch_rad", true},
                {"yaw_deg", "yaw_rad", true},
                {"p_dps", "p_rad_s", true},
                {"q_dps", "q_rad_s", true},
                {"r_dps", "r_rad_s", true},
                {"sigma_roll_deg", "sigma_roll_rad", true},
                {"sigma_pitch_deg", "sigma_pitch_rad", true},
                {"sigma_yaw_deg", "sigma_yaw_rad", true},
                {"tags", "tags_used", false},
                {"flags", "flags", false}};
  for (const Row& p : packets.rows) {
    const auto frame = static_cast<long long>(packets.num(p, "frame"));
    const auto it = by_frame.find(frame);
    ASSERT_NE(it, by_frame.end()) << who << ": packet for frame " << frame << " has no CSV row";
    const Row& r = *it->second;
    const int version = static_cast<int>(packets.num(p, "version"));
    ASSERT_TRUE(version == 1 || version == 2) << who;
    // Time: version 1 carries the camera's stamp, version 2 the estimate's time too (the
    // CSV's t_s: mid-exposure plus time_offset_s, 0 here).
    EXPECT_NEAR(packets.num(p, "capture_us") * 1e-6, run.num(r, "t_s"), 1.5e-6) << who;
    if (version == 2) {
      EXPECT_NEAR(packets.num(p, "mid_exposure_us") * 1e-6, run.num(r, "t_s"), 1.5e-6) << who;
    }
    for (const auto& f : fields) {
      const double csv = run.num(r, f.csv);
      if (std::isnan(csv)) continue;  // not logged before the filter is initialised
      const double v =
          f.degrees ? core::rad2deg(packets.num(p, f.packet)) : packets.num(p, f.packet);
      ASSERT_NEAR(v, csv, f.degrees ? 0.51e-4 : 0.0) << who << " " << f.csv << " frame " << frame;
    }
    if (version == 2 && !std::isnan(run.num(r, "sigma_roll_deg"))) {
      // The covariance's diagonal is the sigmas squared; NIS as logged.
      EXPECT_NEAR(core::rad2deg(std::sqrt(packets.num(p, "cov_rr"))), run.num(r, "sigma_roll_deg"),
                  0.51e-4);
      EXPECT_NEAR(core::rad2deg(std::sqrt(packets.num(p, "cov_yy"))), run.num(r, "sigma_yaw_deg"),
                  0.51e-4);
      const double nis = run.num(r, "nis");
      if (!std::isnan(nis)) {
        EXPECT_NEAR(packets.num(p, "nis"), nis, 1e-3 * std::max(1.0, nis)) << who;
      }
    }
    ++counts[version];
  }
}

TEST(ClientsE2e, PythonAndOctaveClientsDecodeVersion1And2FromARunWithTheCsvsValues) {
  const fs::path dir = tempDir("clients_e2e");
  const fs::path client_py =
      fs::path(TAGTRUTH_SOURCE_DIR) / "clients" / "python" / "tagtruth_client.py";
  const fs::path client_m = fs::path(TAGTRUTH_SOURCE_DIR) / "clients" / "octave";
  ASSERT_EQ(std::system("command -v octave >/dev/null 2>&1"), 0)
      << "octave is not installed: run scripts/setup.sh";
  constexpr int kFrames = 150;
  const int py_port = freeUdpPort(), oct_port = freeUdpPort();
  // Each client gets both versions on one port (two outputs): 2 N packets.
  const std::string count = std::to_string(2 * kFrames);
  const pid_t py =
      spawnShell("/usr/bin/python3 " + client_py.string() + " --port " + std::to_string(py_port) +
                     " --count " + count + " --timeout 30 --csv " + (dir / "py.csv").string() +
                     " --ready " + (dir / "py.ready").string(),
                 dir / "py.log");
  const pid_t oct = spawnShell(
      "octave --no-gui -q --no-window-system --eval \"addpath('" + client_m.string() +
          "'); [p, st] = tagtruth_receive(" + std::to_string(oct_port) + ", " + count + ", 30, '" +
          (dir / "oct.ready").string() + "'); tagtruth_write_csv(p, '" +
          (dir / "oct.csv").string() +
          "'); printf('octave: %d datagrams, %d accepted, %d bad length, %d bad magic, %d bad "
          "version, %d bad CRC\\n', st.datagrams, st.accepted, st.bad_length, st.bad_magic, "
          "st.bad_version, st.bad_CRC); exit(double(~(st.accepted == " +
          count + " && st.datagrams == st.accepted)));\"",
      dir / "oct.log");
  ASSERT_GT(py, 0);
  ASSERT_GT(oct, 0);
  ASSERT_TRUE(waitForFile(dir / "py.ready", 30000)) << slurp(dir / "py.log");
  ASSERT_TRUE(waitForFile(dir / "oct.ready", 60000)) << slurp(dir / "oct.log");

  std::ostringstream config;
  for (const int port : {py_port, oct_port}) {
    for (const int version : {1, 2}) {
      config << "[[outputs]]\nkind = \"udp\"\ndestination = \"127.0.0.1:" << port
             << "\"\npacket_version = " << version << "\n\n";
    }
  }
  ASSERT_EQ(runTagtruth(dir, config.str(), kFrames), 0) << slurp(dir / "run.log");
  const int py_exit = waitExit(py), oct_exit = waitExit(oct);
  const std::string py_log = slurp(dir / "py.log"), oct_log = slurp(dir / "oct.log");
  std::printf("%s%s", py_log.c_str(), oct_log.c_str());
  EXPECT_EQ(py_exit, 0) << py_log;
  EXPECT_EQ(oct_exit, 0) << oct_log;
  EXPECT_NE(py_log.find(count + " packets accepted, 0 rejected"), std::string::npos) << py_log;
  EXPECT_NE(oct_log.find(count + " datagrams, " + count +
                         " accepted, 0 bad length, 0 bad magic, 0 bad version, 0 bad CRC"),
            std::string::npos)
      << oct_log;

  const Table run = readCsv(dir / "run.csv");
  ASSERT_EQ(run.rows.size(), static_cast<std::size_t>(kFrames));
  int py_counts[3] = {}, oct_counts[3] = {};
  compareWithCsv(readCsv(dir / "py.csv"), run, "python", py_counts);
  compareWithCsv(readCsv(dir / "oct.csv"), run, "octave", oct_counts);
  std::printf("python client: %d v1 + %d v2 packets equal to the CSV; octave: %d v1 + %d v2\n",
              py_counts[1], py_counts[2], oct_counts[1], oct_counts[2]);
  EXPECT_EQ(py_counts[1], kFrames);
  EXPECT_EQ(py_counts[2], kFrames);
  EXPECT_EQ(oct_counts[1], kFrames);
  EXPECT_EQ(oct_counts[2], kFrames);
  fs::remove_all(dir);
}

// Both clients judge damaged datagrams as tagtruth's own decoder does (the reasons
// tagtruth listen counts), and decode both versions' fields exactly.
TEST(ClientsE2e, BothClientsRejectWhatTheDecoderRejectsWithTheSameReason) {
  ASSERT_EQ(std::system("command -v octave >/dev/null 2>&1"), 0) << "octave is not installed";
  const fs::path dir = tempDir("clients_decode");
  core::AttitudeSample s;
  s.sequence = 77;
  s.capture_time_ns = 5'000'000'123'000;
  s.mid_exposure_ns = s.capture_time_ns + 1'000;
  s.attitude = {0.25, -0.125, 3.0};
  s.q_IB = core::quaternionFromEuler321(s.attitude);
  s.sigma_attitude = {1e-3, 2e-3, 3e-3};
  s.attitude_covariance << 1e-6, 2e-8, 3e-8, 2e-8, 4e-6, 5e-8, 3e-8, 5e-8, 9e-6;
  s.nis = 1.5;
  s.nis_valid = true;
  s.flags = core::kFlagFilterInitialised | core::kFlagReinitialised;
  s.tags_used = 5;
  s.reinitialisations = 4;
  using Bytes = std::vector<std::uint8_t>;
  auto packet = [&](std::uint16_t version) {
    Bytes b(core::kTelemetryMaxPacketSize);
    b.resize(core::encodeTelemetry(core::telemetryFromSample(s, 9, 0, version), b));
    return b;
  };
  auto recrc = [](Bytes b) {
    const std::uint32_t c = core::crc32({b.data(), b.size() - 4});
    std::memcpy(b.data() + b.size() - 4, &c, 4);
    return b;
  };
  std::vector<Bytes> cases;
  cases.push_back(packet(1));
  cases.push_back(packet(2));
  Bytes b = packet(2);
  b[0] ^= 1;
  cases.push_back(b);  // bad magic
  b = packet(2);
  b[4] = 3;
  cases.push_back(recrc(b));  // bad version, with a correct CRC
  b = packet(2);
  b.resize(208);
  cases.push_back(b);  // bad length: a version-2 packet cut to version 1's length
  b = packet(1);
  b[4] = 2;
  cases.push_back(recrc(b));  // bad length: a version-1 body labelled version 2
  b = packet(2);
  b[230] ^= 4;
  cases.push_back(b);               // bad CRC (in the covariance)
  cases.push_back(Bytes(3, 0x54));  // bad length: shorter than a header
  std::string expected;
  for (std::size_t i = 0; i < cases.size(); ++i) {
    std::ofstream(dir / ("d" + std::to_string(i) + ".bin"), std::ios::binary)
        .write(reinterpret_cast<const char*>(cases[i].data()),
               static_cast<std::streamsize>(cases[i].size()));
    core::TelemetryPacket p;
    const core::TelemetryDecodeStatus st = core::decodeTelemetry(cases[i], p);
    expected += st == core::TelemetryDecodeStatus::kOk ? std::string("ok")
                                                       : core::telemetryDecodeStatusName(st);
    if (st == core::TelemetryDecodeStatus::kOk) {
      char fields[160];
      std::snprintf(fields, sizeof fields, " v%u frame %llu yaw %.17g nis %.17g cov_py %.17g",
                    p.version, static_cast<unsigned long long>(p.frame), p.attitude[2], p.nis,
                    p.version == 2 ? p.attitude_covariance[4] : 0.0);
      expected += fields;
    }
    expected += "\n";
  }
  const std::string n = std::to_string(cases.size());
  const fs::path py_script = dir / "decode.py";
  std::ofstream(py_script)
      << "import sys\nsys.path.insert(0, '" << TAGTRUTH_SOURCE_DIR
      << "/clients/python')\nimport tagtruth_client as c\n"
      << "for i in range(" << n << "):\n"
      << "    d = open('" << dir.string() << "/d%d.bin' % i, 'rb').read()\n"
      << "    try:\n        p = c.decode(d)\n"
      << "        print('ok v%d frame %d yaw %.17g nis %.17g cov_py %.17g' % (p['version'], "
         "p['frame'], p['yaw_rad'], p.get('nis', float('nan')), p.get('cov_py', 0.0)))\n"
      << "    except c.DecodeError as e:\n        print(e.reason)\n";
  const fs::path m_script = dir / "decode_m.m";
  std::ofstream(m_script)
      << "addpath('" << TAGTRUTH_SOURCE_DIR << "/clients/octave');\n"
      << "for i = 0:" << cases.size() - 1 << "\n"
      << "  f = fopen(sprintf('" << dir.string() << "/d%d.bin', i), 'r');\n"
      << "  d = fread(f, Inf, 'uint8=>uint8')'; fclose(f);\n"
      << "  [p, reason] = tagtruth_decode(d);\n"
      << "  if isempty(p)\n    printf('%s\\n', reason);\n  else\n"
      << "    cov = 0; if p.version == 2, cov = p.attitude_covariance(2, 3); end\n"
      << "    printf('ok v%d frame %d yaw %.17g nis %.17g cov_py %.17g\\n', p.version, "
         "p.frame, p.attitude_rad(3), p.nis, cov);\n  end\nend\n";
  ASSERT_EQ(waitExit(spawnShell(
                "/usr/bin/python3 " + py_script.string() + " > " + (dir / "py.out").string(),
                dir / "py.log")),
            0)
      << slurp(dir / "py.log");
  ASSERT_EQ(waitExit(spawnShell("octave --no-gui -q --no-window-system " + m_script.string() +
                                    " > " + (dir / "oct.out").string(),
                                dir / "oct.log")),
            0)
      << slurp(dir / "oct.log");
  // Octave prints NaN as "NaN", Python as "nan": compare case-blind.
  auto lower = [](std::string t) {
    for (char& ch : t) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    return t;
  };
  EXPECT_EQ(lower(slurp(dir / "py.out")), lower(expected));
  EXPECT_EQ(lower(slurp(dir / "oct.out")), lower(expected));
  std::printf("decoder, Python and Octave agree on %zu datagrams:\n%s", cases.size(),
              expected.c_str());
  fs::remove_all(dir);
}

// Receives datagrams into one byte file (node-mavlink reads a stream) until stopped.
class DatagramFile {
 public:
  explicit DatagramFile(int& port) {
    fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    const int big = 4 << 20;
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    ::inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
    ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t len = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
    port = ntohs(a.sin_port);
    thread_ = std::thread([this] {
      std::vector<std::uint8_t> buf(65536);
      while (!stop_) {
        pollfd p{fd_, POLLIN, 0};
        if (::poll(&p, 1, 50) <= 0) continue;
        const ssize_t n = ::recv(fd_, buf.data(), buf.size(), 0);
        if (n > 0) bytes.insert(bytes.end(), buf.begin(), buf.begin() + n);
      }
    });
  }
  ~DatagramFile() {
    stop();
    ::close(fd_);
  }
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  std::vector<std::uint8_t> bytes;

 private:
  int fd_ = -1;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// "key":value in a JSON line of decode_mavlink.cjs (numbers, null = NaN, "n" = 64-bit).
double jsonValue(const std::string& line, const std::string& key) {
  const std::string k = "\"" + key + "\":";
  const std::size_t at = line.find(k);
  if (at == std::string::npos) return -1e300;
  const char* p = line.c_str() + at + k.size();
  if (*p == '"') ++p;
  if (std::strncmp(p, "null", 4) == 0) return NAN;
  return std::strtod(p, nullptr);
}

TEST(ClientsE2e, NodeMavlinkDecodesOdometryFromARunMatchingAttitudeQuaternionAndTheCsv) {
  const fs::path node_dir = fs::path(TAGTRUTH_SOURCE_DIR) / "tests" / "node";
  ASSERT_EQ(std::system("command -v node >/dev/null 2>&1"), 0) << "node is not installed";
  ASSERT_TRUE(fs::exists(node_dir / "node_modules" / "node-mavlink" / "package.json"))
      << "run `npm ci --prefix tests/node`";
  const fs::path dir = tempDir("odometry_e2e");
  int port = 0;
  DatagramFile mavlink(port);
  // A tower limit inside the testbed's wobble and a short reinit_gap_s: the filter
  // re-initialises whenever the tilt stays beyond the limit for 0.2 s.
  constexpr int kFrames = 600;
  std::ostringstream config;
  config << "[camera]\nsource = \"sim\"\nwidth = 640\nheight = 360\nfps = 30\n\n"
         << "[filter]\ntower_limit_deg = 2.5\nreinit_gap_s = 0.2\n\n"
         << "[[outputs]]\nkind = \"udp\"\nformat = \"mavlink\"\ndestination = \"127.0.0.1:" << port
         << "\"\n";
  ASSERT_EQ(runTagtruth(dir, config.str(), kFrames), 0) << slurp(dir / "run.log");
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  mavlink.stop();
  const fs::path stream = dir / "mavlink.bin";
  std::ofstream(stream, std::ios::binary)
      .write(reinterpret_cast<const char*>(mavlink.bytes.data()),
             static_cast<std::streamsize>(mavlink.bytes.size()));
  const fs::path decoded = dir / "decoded.jsonl";
  ASSERT_EQ(waitExit(spawnShell("node " + (node_dir / "decode_mavlink.cjs").string() + " " +
                                    stream.string() + " > " + decoded.string(),
                                dir / "node.log")),
            0)
      << slurp(dir / "node.log");

  const Table run = readCsv(dir / "run.csv");
  ASSERT_EQ(run.rows.size(), static_cast<std::size_t>(kFrames));
  // Re-initialisations so far, by the CSV row's time (us): reset_counter must equal it.
  std::map<long long, const Row*> by_time;
  for (const Row& r : run.rows) by_time[std::llround(run.num(r, "t_s") * 1e6)] = &r;
  int reinit_rows = 0;
  std::map<const Row*, int> reinits_so_far;
  for (const Row& r : run.rows) {
    if ((static_cast<unsigned>(run.num(r, "flags")) & 128u) != 0) ++reinit_rows;
    reinits_so_far[&r] = reinit_rows;
  }
  ASSERT_GE(reinit_rows, 1) << "the run must re-initialise for this test to mean anything";

  std::ifstream in(decoded);
  std::string line, last_aq;
  int odometry = 0, quaternion_equal = 0, covariance_ok = 0, reset_ok = 0, initialised_rows = 0;
  double crc_errors = -1, packets = -1;
  std::map<int, int> reset_values;
  while (std::getline(in, line)) {
    if (line.find("\"summary\"") != std::string::npos) {
      crc_errors = jsonValue(line, "crc_errors");
      packets = jsonValue(line, "packets");
      continue;
    }
    const int msgid = static_cast<int>(jsonValue(line, "msgid"));
    if (msgid == 31) last_aq = line;
    if (msgid != 331) continue;
    ++odometry;
    // The ATTITUDE_QUATERNION of the same frame is the message just before.
    bool q_equal = !last_aq.empty();
    for (int i = 0; i < 4; ++i)
      q_equal = q_equal && jsonValue(line, "q_" + std::to_string(i)) ==
                               jsonValue(last_aq, "q" + std::to_string(i + 1));
    quaternion_equal += q_equal;
    const auto t_us = static_cast<long long>(jsonValue(line, "time_usec"));
    auto it = by_time.find(t_us);
    if (it == by_time.end()) it = by_time.find(t_us + 1);  // the CSV's 6 decimals may round up
    ASSERT_NE(it, by_time.end()) << "ODOMETRY at " << t_us << " us has no CSV row: " << line;
    const Row& r = *it->second;
    bool cov = std::isnan(jsonValue(line, "pose_covariance_0")) && std::isnan(jsonValue(line, "x"));
    const char* sigma_cols[3] = {"sigma_roll_deg", "sigma_pitch_deg", "sigma_yaw_deg"};
    const char* rate_sigma_cols[3] = {"sigma_p_dps", "sigma_q_dps", "sigma_r_dps"};
    const int diag[3] = {15, 18, 20};
    for (int k = 0; k < 3; ++k) {
      const double var = jsonValue(line, "pose_covariance_" + std::to_string(diag[k]));
      cov = cov && std::isfinite(var) && var > 0.0 &&
            std::fabs(core::rad2deg(std::sqrt(var)) - run.num(r, sigma_cols[k])) <= 0.51e-4 + 1e-6;
      const double rate_var = jsonValue(line, "velocity_covariance_" + std::to_string(diag[k]));
      cov = cov && std::isfinite(rate_var) && rate_var > 0.0 &&
            std::fabs(core::rad2deg(std::sqrt(rate_var)) - run.num(r, rate_sigma_cols[k])) <=
                0.51e-4 + 1e-6 * run.num(r, rate_sigma_cols[k]);
    }
    covariance_ok += cov;
    const int reset = static_cast<int>(jsonValue(line, "reset_counter"));
    ++reset_values[reset];
    if (reset == reinits_so_far[&r] % 256) {
      ++reset_ok;
    } else if (reset_ok + 5 > odometry) {
      ADD_FAILURE() << "reset_counter " << reset << " where the CSV shows " << reinits_so_far[&r]
                    << " re-initialisations: " << line.substr(0, 200);
    }
    EXPECT_EQ(static_cast<int>(jsonValue(line, "estimator_type")), 2);
    const double quality = jsonValue(line, "quality");
    EXPECT_TRUE(quality >= 1 && quality <= 100) << quality;
  }
  for (const Row& r : run.rows)
    initialised_rows += (static_cast<unsigned>(run.num(r, "flags")) & 1u) != 0;
  std::printf(
      "node-mavlink: %g packets, %g CRC errors; %d ODOMETRY (one per initialised frame: "
      "%d), quaternion equal to ATTITUDE_QUATERNION %d, covariance = CSV sigma %d, "
      "reset_counter = CSV re-initialisations %d (%d in the run, %zu distinct values)\n",
      packets, crc_errors, odometry, initialised_rows, quaternion_equal, covariance_ok, reset_ok,
      reinit_rows, reset_values.size());
  EXPECT_EQ(crc_errors, 0);
  EXPECT_EQ(odometry, initialised_rows);
  EXPECT_EQ(quaternion_equal, odometry);
  EXPECT_EQ(covariance_ok, odometry);
  EXPECT_EQ(reset_ok, odometry);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace tagtruth
