// `tagtruth listen` and the README's Python reader, against real packets on loopback:
// valid packets with sequence gaps, garbage, truncated packets, other versions and bad
// CRCs must be told apart and counted; the CSV must carry every field exactly.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/wire/crc32.hpp"
#include "tagtruth/core/wire/telemetry_packet.hpp"
#include "tagtruth_process.hpp"

extern char** environ;

namespace tagtruth::core {
namespace {

using Bytes = std::vector<std::uint8_t>;
namespace fs = std::filesystem;

fs::path tempPath(const std::string& name) {
  return fs::temp_directory_path() / ("tagtruth_listen_" + std::to_string(::getpid()) + "_" + name);
}

std::string slurp(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Starts argv with stdout and stderr redirected to files; returns the pid.
pid_t spawn(const std::vector<std::string>& args, const fs::path& out, const fs::path& err) {
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = -1;
  if (::posix_spawnp(&pid, argv[0], &fa, nullptr, argv.data(), environ) != 0) pid = -1;
  posix_spawn_file_actions_destroy(&fa);
  return pid;
}

int freeUdpPort() {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

class Sender {
 public:
  explicit Sender(int port) {
    fd_ = ::socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
  }
  ~Sender() { ::close(fd_); }
  void send(const Bytes& b) {
    (void)::send(fd_, b.data(), b.size(), 0);
    std::this_thread::sleep_for(std::chrono::microseconds(200));  // keep the receiver's queue short
  }

 private:
  int fd_ = -1;
};

TelemetryPacket packetFor(std::uint32_t seq) {
  TelemetryPacket p;
  p.sequence = seq;
  p.frame = 1000 + seq;
  p.flags = kFlagFilterInitialised | kFlagCalibrated;
  p.capture_time_us = 5'000'000 + 33'333 * static_cast<std::int64_t>(seq);
  p.send_time_us = p.capture_time_us + 1234;
  p.wall_offset_us = 1'765'000'000'000'000;
  p.attitude = {0.1 + 1e-3 * seq, -0.2, 1.0 / 3.0};
  p.euler_rates = {1e-9, -2.5, 0.0};
  p.body_rates = {0.3, 0.4, -0.5};
  p.sigma_attitude = {0.01, 0.02, 0.03};
  p.sigma_body_rates = {0.04, 0.05, 0.06};
  p.q_IB = {0.9, 0.1, -0.3, std::sqrt(1 - 0.81 - 0.01 - 0.09)};
  p.tags_used = static_cast<std::uint16_t>(seq % 4);
  if (seq % 3 == 0) {  // every third packet of the stream is version 2: listen reads both
    p.version = kTelemetryVersion2;
    p.tracking_state = kTrackingTracked;
    p.pivot_state = 1;
    p.mid_exposure_us = p.capture_time_us + 7;
    p.attitude_covariance = {1e-4, 1e-6, -2e-6, 4e-4, 3e-6, 9e-4};
    p.nis = seq % 2 ? 2.5 : std::nan("");
    p.loop_latency_us = 800 + seq;
    p.reinitialisations = seq / 100;
  }
  return p;
}

Bytes encoded(const TelemetryPacket& p) {
  Bytes b(kTelemetryMaxPacketSize);
  b.resize(encodeTelemetry(p, b));
  EXPECT_EQ(b.size(), p.version == 1 ? kTelemetryPacketSize : kTelemetryV2PacketSize);
  return b;
}

bool waitFor(const fs::path& file, const std::string& text, int timeout_ms) {
  for (int t = 0; t < timeout_ms; t += 20) {
    if (slurp(file).find(text) != std::string::npos) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

TEST(Listen, CountsEveryKindOfBadDatagramAndTheSequenceGapsAndLogsExactCsv) {
  const int port = freeUdpPort();
  const fs::path csv = tempPath("out.csv"), out = tempPath("stdout"), err = tempPath("stderr");
  const pid_t pid =
      spawn(tagtruth::testing::tagtruthArgv({"listen", "--port", std::to_string(port), "--csv",
                                             csv.string(), "--timeout", "1.5"}),
            out, err);
  ASSERT_GT(pid, 0);
  ASSERT_TRUE(waitFor(err, "listening on UDP port", 5000)) << slurp(err);

  Sender tx(port);
  std::mt19937 rng(99);
  std::vector<std::uint32_t> valid;
  int garbage = 0, truncated = 0, version = 0, crc = 0;
  for (std::uint32_t seq = 0; seq < 400; ++seq) {
    if (seq == 100 || seq == 101 || seq == 102 || seq == 250) continue;  // lost: 2 gaps, 4 missing
    tx.send(encoded(packetFor(seq)));
    valid.push_back(seq);
    if (seq % 20 == 0) {
      Bytes g(4 + rng() % 300);  // at least the size of a magic: garbage, not a stub
      for (auto& x : g) x = static_cast<std::uint8_t>(rng());
      tx.send(g);
      ++garbage;
    }
    if (seq % 30 == 0) {
      Bytes t = encoded(packetFor(seq));
      t.resize(rng() % (t.size() - 1) + 1);
      if (t.size() < 4) t.resize(4);  // keep the magic so it is a truncated packet, not garbage
      tx.send(t);
      ++truncated;
    }
    if (seq % 40 == 0) {
      Bytes v = encoded(packetFor(seq));
      v[4] = 3;  // a version listen does not know, with a correct CRC
      const std::uint32_t c = crc32({v.data(), v.size() - 4});
      std::memcpy(v.data() + v.size() - 4, &c, 4);
      tx.send(v);
      ++version;
    }
    if (seq % 50 == 0) {
      Bytes b = encoded(packetFor(seq));
      b[60] ^= 0x10;
      tx.send(b);
      ++crc;
    }
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  const std::string summary = slurp(err);
  ASSERT_TRUE(WIFEXITED(status)) << summary;
  EXPECT_EQ(WEXITSTATUS(status), 0) << summary;
  const int datagrams = static_cast<int>(valid.size()) + garbage + truncated + version + crc;
  char expect[512];
  std::snprintf(expect, sizeof expect,
                "%d datagrams, %zu packets accepted, %d rejected (bad length %d, bad magic %d, "
                "bad version %d, bad CRC %d); sequence gaps 2 (4 packets missing), out of order 0",
                datagrams, valid.size(), garbage + truncated + version + crc, truncated, garbage,
                version, crc);
  EXPECT_NE(summary.find(expect), std::string::npos)
      << "expected: " << expect << "\ngot: " << summary;

  // The CSV: a header and one exact row per valid packet.
  std::ifstream f(csv);
  std::string line;
  ASSERT_TRUE(std::getline(f, line));
  EXPECT_EQ(line.rfind("seq,version,frame,capture_us,send_us,wall_offset_us,roll_rad,", 0), 0u);
  EXPECT_NE(line.find(",qw,qx,qy,qz,flags,tags_used"), std::string::npos);
  std::size_t rows = 0, v2_rows = 0;
  while (std::getline(f, line)) {
    ASSERT_LT(rows, valid.size());
    const TelemetryPacket p = packetFor(valid[rows]);
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    // 39 columns; a version-1 row ends in 12 empty cells, which this split drops but one.
    ASSERT_EQ(cells.size(), p.version == 1 ? 38u : 39u) << line;
    EXPECT_EQ(std::stoul(cells[0]), p.sequence);
    EXPECT_EQ(cells[1], std::to_string(p.version));
    EXPECT_EQ(std::stoull(cells[2]), p.frame);
    EXPECT_EQ(std::stoll(cells[3]), p.capture_time_us);
    EXPECT_EQ(std::stoll(cells[4]), p.send_time_us);
    EXPECT_EQ(std::stoll(cells[5]), p.wall_offset_us);
    const double expect_doubles[] = {p.attitude[0],
                                     p.attitude[1],
                                     p.attitude[2],
                                     p.euler_rates[0],
                                     p.euler_rates[1],
                                     p.euler_rates[2],
                                     p.body_rates[0],
                                     p.body_rates[1],
                                     p.body_rates[2],
                                     p.sigma_attitude[0],
                                     p.sigma_attitude[1],
                                     p.sigma_attitude[2],
                                     p.sigma_body_rates[0],
                                     p.sigma_body_rates[1],
                                     p.sigma_body_rates[2],
                                     p.q_IB[0],
                                     p.q_IB[1],
                                     p.q_IB[2],
                                     p.q_IB[3]};
    for (int k = 0; k < 19; ++k)
      EXPECT_EQ(std::stod(cells[6 + static_cast<std::size_t>(k)]), expect_doubles[k])
          << "column " << 6 + k;
    EXPECT_EQ(std::stoul(cells[25]), p.flags);
    EXPECT_EQ(std::stoul(cells[26]), p.tags_used);
    if (p.version == 2) {
      EXPECT_EQ(std::stoul(cells[27]), p.tracking_state);
      EXPECT_EQ(std::stoul(cells[28]), p.pivot_state);
      EXPECT_EQ(std::stoll(cells[29]), p.mid_exposure_us);
      for (int k = 0; k < 6; ++k)
        EXPECT_EQ(std::stod(cells[30 + static_cast<std::size_t>(k)]),
                  p.attitude_covariance[static_cast<std::size_t>(k)]);
      if (std::isnan(p.nis)) {
        EXPECT_EQ(cells[36], "nan");
      } else {
        EXPECT_EQ(std::stod(cells[36]), p.nis);
      }
      EXPECT_EQ(std::stoul(cells[37]), p.loop_latency_us);
      EXPECT_EQ(std::stoul(cells[38]), p.reinitialisations);
      ++v2_rows;
    }
    ++rows;
  }
  EXPECT_EQ(rows, valid.size());
  EXPECT_GT(v2_rows, 100u);
  fs::remove(csv);
  fs::remove(out);
  fs::remove(err);
}

TEST(Listen, ShortCountExitsWithFailureAndBadOptionsAreUsageErrors) {
  const fs::path out = tempPath("o2"), err = tempPath("e2");
  pid_t pid =
      spawn(tagtruth::testing::tagtruthArgv({"listen", "--port", std::to_string(freeUdpPort()),
                                             "--count", "5", "--timeout", "0.3"}),
            out, err);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  EXPECT_EQ(WEXITSTATUS(status), 1);
  EXPECT_NE(slurp(err).find("only 0 of the 5 packets"), std::string::npos) << slurp(err);
  for (const char* bad : {"--port=5", "--bogus"}) {
    pid = spawn(tagtruth::testing::tagtruthArgv({"listen", bad}), out, err);
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    EXPECT_EQ(WEXITSTATUS(status), 2) << bad;
  }
  pid = spawn(tagtruth::testing::tagtruthArgv({"listen", "--port", "70000"}), out, err);
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  EXPECT_EQ(WEXITSTATUS(status), 2);
  pid = spawn(tagtruth::testing::tagtruthArgv({"listen", "--group", "10.0.0.1"}), out,
              err);  // not multicast
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  EXPECT_EQ(WEXITSTATUS(status), 1);
  EXPECT_NE(slurp(err).find("not a multicast address"), std::string::npos);
  fs::remove(out);
  fs::remove(err);
}

// The ten-line reader printed in the README, run as written.
TEST(Listen, TheReadmePythonReaderDecodesRealPackets) {
  const std::string doc = slurp(fs::path(TAGTRUTH_SOURCE_DIR) / "README.md");
  const std::size_t start = doc.find("```python\n");
  ASSERT_NE(start, std::string::npos) << "no ```python block in README.md";
  const std::size_t end = doc.find("```", start + 10);
  const std::string code = doc.substr(start + 10, end - start - 10);
  int lines = 0;
  for (const char c : code) lines += c == '\n';
  EXPECT_LE(lines, 10);
  const fs::path script = tempPath("reader.py"), out = tempPath("py_out"), err = tempPath("py_err");
  { std::ofstream(script) << code; }
  const int port = freeUdpPort();
  const pid_t pid = spawn({"python3", "-u", script.string(), std::to_string(port)}, out, err);
  ASSERT_GT(pid, 0) << "python3 not found";
  Sender tx(port);
  // Until the reader has bound its socket our packets go nowhere: keep sending (a
  // garbage datagram and a bad-CRC packet in between, which it must skip).
  std::uint32_t seq = 0;
  for (int i = 0; i < 250 && slurp(out).size() < 200; ++i) {
    tx.send(encoded(packetFor(seq)));
    Bytes bad = encoded(packetFor(seq + 1));
    bad[100] ^= 1;
    tx.send(bad);
    tx.send(Bytes(208, 0x55));
    ++seq;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(pid, SIGTERM);
  int status = 0;
  ::waitpid(pid, &status, 0);
  const std::string printed = slurp(out);
  ASSERT_FALSE(printed.empty()) << slurp(err);
  std::stringstream ss(printed);
  std::string line;
  int checked = 0;
  while (std::getline(ss, line)) {
    std::stringstream ls(line);
    std::uint32_t s = 0;
    std::uint64_t frame = 0;
    double roll = 0, pitch = 0, yaw = 0;
    ASSERT_TRUE(static_cast<bool>(ls >> s >> frame >> roll >> pitch >> yaw)) << line;
    const TelemetryPacket p = packetFor(s);
    EXPECT_EQ(frame, p.frame);  // only the valid packet of each triple got through
    // The version rule: this version-1 reader drops the version-2 packets, never misreads them.
    EXPECT_EQ(p.version, 1) << "the version-1 reader took a version-2 packet: " << line;
    EXPECT_NEAR(roll, rad2deg(p.attitude[0]), 1e-4);
    EXPECT_NEAR(pitch, rad2deg(p.attitude[1]), 1e-4);
    EXPECT_NEAR(yaw, rad2deg(p.attitude[2]), 1e-4);
    ++checked;
  }
  EXPECT_GE(checked, 3);
  fs::remove(script);
  fs::remove(out);
  fs::remove(err);
}

// A sender that restarts begins again at sequence 0: listen follows the new sequence
// after two packets that continue each other, instead of counting every later packet
// as out of order.
TEST(Listen, ASenderRestartIsFollowedNotCountedAsEndlessReordering) {
  const int port = freeUdpPort();
  const fs::path out = tempPath("restart_out"), err = tempPath("restart_err");
  const pid_t pid = spawn(
      tagtruth::testing::tagtruthArgv({"listen", "--port", std::to_string(port), "--timeout", "1"}),
      out, err);
  ASSERT_GT(pid, 0);
  ASSERT_TRUE(waitFor(err, "listening on UDP port", 5000)) << slurp(err);
  Sender tx(port);
  for (std::uint32_t seq = 1000; seq < 1050; ++seq) tx.send(encoded(packetFor(seq)));
  for (std::uint32_t seq = 0; seq < 50; ++seq) tx.send(encoded(packetFor(seq)));
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  const std::string summary = slurp(err);
  EXPECT_NE(summary.find("100 packets accepted"), std::string::npos) << summary;
  EXPECT_NE(summary.find("sequence gaps 0 (0 packets missing), out of order 1, sender restarts 1"),
            std::string::npos)
      << summary;
  fs::remove(out);
  fs::remove(err);
}

}  // namespace
}  // namespace tagtruth::core
