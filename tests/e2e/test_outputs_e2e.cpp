// `tagtruth run` on the simulated testbed with four outputs at once — UDP unicast,
// UDP multicast (on loopback), a pty serial line (all native packets) and MAVLink over
// UDP — for 10,000 frames. Every packet must arrive and decode, each stream's sequence
// must be contiguous, the three native streams must agree, and their values must equal
// the CSV log's for the same frames. The capture-to-send latency is printed (measured,
// not asserted: the machine is shared).
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <net/if.h>
#include <netinet/in.h>
#include <poll.h>
#include <spawn.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "stream_text.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/wire/cobs.hpp"
#include "tagtruth/core/wire/mavlink.hpp"
#include "tagtruth/core/wire/telemetry_packet.hpp"
#include "tagtruth_process.hpp"

extern char** environ;

namespace tagtruth {
namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<std::uint8_t>;
constexpr int kFrames = 10'000;
constexpr const char* kGroup = "239.255.47.90";

int udpSocket(const char* bind_ip, int& port) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  const int big = 4 << 20;
  ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  ::inet_pton(AF_INET, bind_ip, &a.sin_addr);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) return -1;
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  port = ntohs(a.sin_port);
  return fd;
}

// Collects datagrams (or, for the pty, bytes) on a thread until stopped.
class Collector {
 public:
  Collector(int fd, bool stream) : fd_(fd), stream_(stream) {
    thread_ = std::thread([this] { run(); });
  }
  ~Collector() { stop(); }
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  std::vector<Bytes> datagrams;
  Bytes bytes;

 private:
  void run() {
    std::vector<std::uint8_t> buf(65536);
    while (!stop_) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 50) <= 0) continue;
      const ssize_t n =
          stream_ ? ::read(fd_, buf.data(), buf.size()) : ::recv(fd_, buf.data(), buf.size(), 0);
      if (n <= 0) {
        if (stream_) std::this_thread::sleep_for(std::chrono::milliseconds(5));  // pty not open yet
        continue;
      }
      if (stream_) {
        bytes.insert(bytes.end(), buf.begin(), buf.begin() + n);
      } else {
        datagrams.emplace_back(buf.begin(), buf.begin() + n);
      }
    }
  }
  int fd_;
  bool stream_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

struct Stream {
  std::vector<core::TelemetryPacket> packets;
  int rejected = 0;
};

Stream decodeDatagrams(const std::vector<Bytes>& ds) {
  Stream s;
  for (const Bytes& d : ds) {
    core::TelemetryPacket p;
    if (core::decodeTelemetry(d, p) == core::TelemetryDecodeStatus::kOk) {
      s.packets.push_back(p);
    } else {
      ++s.rejected;
    }
  }
  return s;
}

Stream decodeSerial(const Bytes& bytes) {
  Stream s;
  Bytes frame, out(512);
  for (const std::uint8_t b : bytes) {
    if (b != 0) {
      frame.push_back(b);
      continue;
    }
    if (frame.empty()) continue;  // the delimiter sent at open
    const std::ptrdiff_t n = core::cobsDecode(frame, out);
    core::TelemetryPacket p;
    if (n > 0 && core::decodeTelemetry({out.data(), static_cast<std::size_t>(n)}, p) ==
                     core::TelemetryDecodeStatus::kOk) {
      s.packets.push_back(p);
    } else {
      ++s.rejected;
    }
    frame.clear();
  }
  return s;
}

using testing::slurp;
using testing::splitCsv;

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

TEST(OutputsE2e, RunFeedsUnicastMulticastSerialAndMavlinkWithEveryPacketEqualToTheCsv) {
  const fs::path dir =
      fs::temp_directory_path() / ("tagtruth_outputs_e2e_" + std::to_string(::getpid()));
  fs::create_directories(dir);

  int unicast_port = 0, mavlink_port = 0, multicast_port = 0;
  const int unicast_fd = udpSocket("127.0.0.1", unicast_port);
  const int mavlink_fd = udpSocket("127.0.0.1", mavlink_port);
  const int probe = udpSocket("127.0.0.1", multicast_port);  // pick a free port number
  ::close(probe);
  const int multicast_fd = udpSocket(kGroup, multicast_port);
  ASSERT_GE(multicast_fd, 0);
  ip_mreqn mreq{};
  ::inet_pton(AF_INET, kGroup, &mreq.imr_multiaddr);
  mreq.imr_ifindex = static_cast<int>(::if_nametoindex("lo"));
  ASSERT_EQ(::setsockopt(multicast_fd, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof mreq), 0);
  const int master = ::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
  ASSERT_GE(master, 0);
  ASSERT_EQ(::grantpt(master), 0);
  ASSERT_EQ(::unlockpt(master), 0);
  char pts[128] = {};
  ASSERT_EQ(::ptsname_r(master, pts, sizeof pts), 0);
  ::fcntl(master, F_SETFL, ::fcntl(master, F_GETFL) | O_NONBLOCK);

  // The hard preset at 320x240 keeps the run short on a shared 2-core machine; the
  // sim runs in real time at 120 fps (frames the loop cannot take are dropped by the
  // camera, which shows as gaps in the frame numbers, not in the packet sequence).
  const fs::path config = dir / "outputs.toml";
  {
    std::ofstream f(config);
    f << "[camera]\nsource = \"sim\"\npreset = \"hard\"\nwidth = 320\nheight = 240\nfps = 120\n\n"
      << "[[outputs]]\nkind = \"udp\"\nformat = \"native\"\ndestination = \"127.0.0.1:"
      << unicast_port << "\"\n\n"
      << "[[outputs]]\nkind = \"udp\"\ndestination = \"" << kGroup << ":" << multicast_port
      << "\"\nttl = 1\ninterface = \"lo\"\n\n"
      << "[[outputs]]\nkind = \"serial\"\ndestination = \"" << pts << "\"\nbaud = 921600\n\n"
      << "[[outputs]]\nkind = \"udp\"\nformat = \"mavlink\"\ndestination = \"127.0.0.1:"
      << mavlink_port << "\"\nsystem_id = 3\n";
  }
  const fs::path csv = dir / "run.csv", out = dir / "stdout", err = dir / "stderr";

  Collector unicast(unicast_fd, false), multicast(multicast_fd, false), mavlink(mavlink_fd, false),
      serial(master, true);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  const std::string frames = std::to_string(kFrames);
  std::vector<std::string> args = tagtruth::testing::tagtruthArgv(
      {"run", "--no-live", "--config", config.string(), "--frames", frames, "--csv", csv.string()});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = -1;
  ASSERT_EQ(::posix_spawn(&pid, args[0].c_str(), &fa, nullptr, argv.data(), environ), 0);
  posix_spawn_file_actions_destroy(&fa);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  unicast.stop();
  multicast.stop();
  mavlink.stop();
  serial.stop();
  const std::string stdout_text = slurp(out);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << stdout_text << slurp(err);

  // The CSV log, by frame number.
  std::ifstream f(csv);
  std::string line;
  ASSERT_TRUE(std::getline(f, line));
  const std::vector<std::string> header = splitCsv(line);
  auto col = [&](const std::string& name) {
    const auto it = std::find(header.begin(), header.end(), name);
    return it == header.end() ? -1 : static_cast<int>(it - header.begin());
  };
  std::map<std::uint64_t, std::vector<std::string>> rows;
  while (std::getline(f, line)) {
    const auto cells = splitCsv(line);
    rows[std::stoull(cells[0])] = cells;
  }
  ASSERT_EQ(rows.size(), static_cast<std::size_t>(kFrames));

  const Stream streams[3] = {decodeDatagrams(unicast.datagrams),
                             decodeDatagrams(multicast.datagrams), decodeSerial(serial.bytes)};
  const char* names[3] = {"unicast", "multicast", "serial"};
  for (int k = 0; k < 3; ++k) {
    const Stream& s = streams[k];
    EXPECT_EQ(s.rejected, 0) << names[k];
    ASSERT_EQ(s.packets.size(), static_cast<std::size_t>(kFrames)) << names[k];
    for (std::size_t i = 0; i < s.packets.size(); ++i) {
      ASSERT_EQ(s.packets[i].sequence, i) << names[k];
      ASSERT_EQ(s.packets[i].frame, streams[0].packets[i].frame) << names[k];
      // The same sample went to every output: identical values.
      ASSERT_EQ(s.packets[i].attitude, streams[0].packets[i].attitude) << names[k];
      ASSERT_EQ(s.packets[i].body_rates, streams[0].packets[i].body_rates) << names[k];
      ASSERT_EQ(s.packets[i].capture_time_us, streams[0].packets[i].capture_time_us) << names[k];
    }
  }

  // Values equal to the CSV row of the same frame (the CSV prints degrees with 4 decimals).
  const struct {
    const char* column;
    int group;  // 0 attitude, 1 body rates, 2 sigma attitude, 3 euler rates, 4 sigma rates
    int index;
  } checks[] = {{"roll_deg", 0, 0},       {"pitch_deg", 0, 1},       {"yaw_deg", 0, 2},
                {"p_dps", 1, 0},          {"q_dps", 1, 1},           {"r_dps", 1, 2},
                {"sigma_roll_deg", 2, 0}, {"sigma_pitch_deg", 2, 1}, {"sigma_yaw_deg", 2, 2},
                {"roll_rate_dps", 3, 0},  {"pitch_rate_dps", 3, 1},  {"yaw_rate_dps", 3, 2},
                {"sigma_p_dps", 4, 0},    {"sigma_q_dps", 4, 1},     {"sigma_r_dps", 4, 2}};
  const int t_col = col("t_s"), tags_col = col("tags"), flags_col = col("flags");
  ASSERT_GE(t_col, 0);
  int compared = 0;
  std::vector<double> latency_ms;
  for (const core::TelemetryPacket& p : streams[0].packets) {
    const auto it = rows.find(p.frame);
    ASSERT_NE(it, rows.end()) << "packet for frame " << p.frame << " has no CSV row";
    const auto& cells = it->second;
    EXPECT_NEAR(std::stod(cells[static_cast<std::size_t>(t_col)]),
                static_cast<double>(p.capture_time_us) * 1e-6, 1.5e-6);
    if (tags_col >= 0) {
      EXPECT_EQ(std::stoul(cells[static_cast<std::size_t>(tags_col)]), p.tags_used);
    }
    if (flags_col >= 0) {
      EXPECT_EQ(std::stoul(cells[static_cast<std::size_t>(flags_col)]), p.flags);
    }
    for (const auto& c : checks) {
      const int ci = col(c.column);
      if (ci < 0 || cells.size() <= static_cast<std::size_t>(ci) ||
          cells[static_cast<std::size_t>(ci)].empty())
        continue;  // not logged (e.g. before the filter is initialised)
      const std::array<double, 3>* groups[] = {&p.attitude, &p.body_rates, &p.sigma_attitude,
                                               &p.euler_rates, &p.sigma_body_rates};
      const double packet_deg =
          core::rad2deg((*groups[c.group])[static_cast<std::size_t>(c.index)]);
      ASSERT_NEAR(std::stod(cells[static_cast<std::size_t>(ci)]), packet_deg, 0.51e-4)
          << c.column << " frame " << p.frame;
      ++compared;
    }
    latency_ms.push_back(static_cast<double>(p.send_time_us - p.capture_time_us) * 1e-3);
  }
  EXPECT_GT(compared, kFrames * 14);

  // MAVLink (the default message set): a HEARTBEAT and a SYSTEM_TIME a second, ATTITUDE
  // + ATTITUDE_QUATERNION per frame and ODOMETRY per initialised frame, each with a
  // correct checksum, one contiguous sequence byte.
  int attitude = 0, quaternion = 0, heartbeat = 0, system_time = 0, odometry = 0, bad = 0;
  std::uint8_t expect_seq = 0;
  for (const Bytes& m : mavlink.datagrams) {
    if (m.size() < 12 || m[0] != 0xFD || m.size() != 12u + m[1]) {
      ++bad;
      continue;
    }
    const std::uint32_t msgid = m[7] | (m[8] << 8) | (m[9] << 16);
    std::uint8_t extra = 0;
    if (!core::mavlinkCrcExtra(msgid, extra)) {
      ++bad;
      continue;
    }
    Bytes covered(m.begin() + 1, m.end() - 2);
    covered.push_back(extra);
    const std::uint16_t crc = core::crcX25(covered);
    if ((m[m.size() - 2] | (m[m.size() - 1] << 8)) != crc || m[4] != expect_seq || m[5] != 3) ++bad;
    expect_seq = static_cast<std::uint8_t>(m[4] + 1);
    heartbeat += m[7] == 0;
    attitude += m[7] == 30;
    quaternion += m[7] == 31;
    system_time += msgid == core::kMavlinkMsgSystemTime;
    odometry += msgid == core::kMavlinkMsgOdometry;
  }
  int initialised = 0;
  for (const auto& [frame, cells] : rows)
    initialised +=
        flags_col >= 0 && (std::stoul(cells[static_cast<std::size_t>(flags_col)]) & 1u) != 0;
  EXPECT_EQ(odometry, initialised);
  EXPECT_EQ(system_time, heartbeat);
  EXPECT_EQ(bad, 0);
  EXPECT_EQ(attitude, kFrames);
  EXPECT_EQ(quaternion, kFrames);
  const double run_s = static_cast<double>(streams[0].packets.back().capture_time_us -
                                           streams[0].packets.front().capture_time_us) *
                       1e-6;
  EXPECT_NEAR(heartbeat, run_s, 3.0 + 0.01 * run_s);  // 1 Hz on average

  // Latency, as the run's statistics print it and as the packets carry it.
  const std::size_t at = stdout_text.find("latency capture->send");
  ASSERT_NE(at, std::string::npos) << stdout_text;
  std::printf("tagtruth run statistics: %s\n",
              stdout_text.substr(at, stdout_text.find('\n', at) - at).c_str());
  std::printf(
      "from the packets (send_us - capture_us over %zu frames): p50 %.3f ms, p99 %.3f ms, "
      "max %.3f ms\n",
      latency_ms.size(), percentile(latency_ms, 0.5), percentile(latency_ms, 0.99),
      *std::max_element(latency_ms.begin(), latency_ms.end()));
  ::close(unicast_fd);
  ::close(multicast_fd);
  ::close(mavlink_fd);
  ::close(master);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace tagtruth
