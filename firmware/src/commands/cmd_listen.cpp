// tagtruth listen [--port N] [--group ADDR] [--interface IF] [--csv OUT] [--count N]
// [--timeout S]: a consumer of the native telemetry packet, for users and for tests.
// Every datagram is checked (core::decodeTelemetry); rejected ones are counted by
// reason, and gaps in the packet sequence are counted as lost packets.
#include <arpa/inet.h>
#include <net/if.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "app/args.hpp"
#include "app/commands.hpp"
#include "config/config.hpp"
#include "outputs/output_config.hpp"
#include "tagtruth/core/geometry/rotation.hpp"
#include "tagtruth/core/wire/telemetry_packet.hpp"

namespace tagtruth::firmware {

namespace {

std::atomic<bool> g_listen_stop{false};
extern "C" void onListenStop(int) {
  g_listen_stop.store(true);
}

void printListenHelp(std::FILE* out) {
  std::fprintf(out,
               "usage: tagtruth listen [--port N] [--group ADDR] [--interface IF] [--csv OUT]\n"
               "                       [--count N] [--timeout S]\n\n"
               "Receives tagtruth's native telemetry packets (UDP), checks and decodes them, and\n"
               "prints one line per packet, or with --csv writes every field to a CSV file.\n"
               "At the end it reports the datagrams rejected (by reason) and the sequence gaps.\n\n"
               "  --port N        UDP port (default %d)\n"
               "  --group ADDR    join this multicast group (IPv4 or IPv6)\n"
               "  --interface IF  the interface to join the group on (default: routing table's)\n"
               "  --csv OUT       write packets to OUT (header row; seq column first)\n"
               "  --count N       stop after N valid packets (exit 1 if fewer came)\n"
               "  --timeout S     stop when no datagram arrived for S seconds\n\n"
               "Ctrl-C stops. Exit 0 on a clean stop, 1 on socket errors or a short --count,\n"
               "2 on bad usage.\n",
               kNativeDefaultPort);
}

struct ListenStats {
  std::uint64_t datagrams = 0;
  std::uint64_t accepted = 0;
  std::uint64_t rejected[core::kTelemetryDecodeStatusCount] = {};
  std::uint64_t gaps = 0;          // places where the sequence jumped forward
  std::uint64_t missing = 0;       // packets those jumps skipped
  std::uint64_t out_of_order = 0;  // sequence went backwards or repeated
  std::uint64_t restarts = 0;      // the sender started a new sequence (resynchronised)
};

const char* kCsvHeader =
    "seq,version,frame,capture_us,send_us,wall_offset_us,roll_rad,pitch_rad,yaw_rad,"
    "roll_rate_rad_s,pitch_rate_rad_s,yaw_rate_rad_s,p_rad_s,q_rad_s,r_rad_s,"
    "sigma_roll_rad,sigma_pitch_rad,sigma_yaw_rad,sigma_p_rad_s,sigma_q_rad_s,sigma_r_rad_s,"
    "qw,qx,qy,qz,flags,tags_used,"
    // Version 2 only (empty in the rows of version-1 packets).
    "tracking,pivot_state,mid_exposure_us,cov_rr,cov_rp,cov_ry,cov_pp,cov_py,cov_yy,nis,"
    "loop_latency_us,reinitialisations\n";

void writeCsvRow(std::FILE* f, const core::TelemetryPacket& p) {
  std::fprintf(f, "%u,%u,%llu,%lld,%lld,%lld", p.sequence, static_cast<unsigned>(p.version),
               static_cast<unsigned long long>(p.frame), static_cast<long long>(p.capture_time_us),
               static_cast<long long>(p.send_time_us), static_cast<long long>(p.wall_offset_us));
  // %.17g: every double survives the text round trip exactly.
  for (const auto* a :
       {&p.attitude, &p.euler_rates, &p.body_rates, &p.sigma_attitude, &p.sigma_body_rates})
    for (const double v : *a) std::fprintf(f, ",%.17g", v);
  for (const double v : p.q_IB) std::fprintf(f, ",%.17g", v);
  std::fprintf(f, ",%u,%u", p.flags, static_cast<unsigned>(p.tags_used));
  if (p.version < core::kTelemetryVersion2) {
    std::fputs(",,,,,,,,,,,,\n", f);
    return;
  }
  std::fprintf(f, ",%u,%u,%lld", static_cast<unsigned>(p.tracking_state),
               static_cast<unsigned>(p.pivot_state), static_cast<long long>(p.mid_exposure_us));
  for (const double v : p.attitude_covariance) std::fprintf(f, ",%.17g", v);
  std::fprintf(f, ",%.17g,%u,%u\n", p.nis, p.loop_latency_us, p.reinitialisations);
}

void printLine(const core::TelemetryPacket& p) {
  std::printf(
      "seq %u frame %llu t %.6f s  roll %8.3f pitch %8.3f yaw %8.3f deg  "
      "p %7.2f q %7.2f r %7.2f deg/s  flags 0x%02x tags %u\n",
      p.sequence, static_cast<unsigned long long>(p.frame),
      static_cast<double>(p.capture_time_us) * 1e-6, core::rad2deg(p.attitude[0]),
      core::rad2deg(p.attitude[1]), core::rad2deg(p.attitude[2]), core::rad2deg(p.body_rates[0]),
      core::rad2deg(p.body_rates[1]), core::rad2deg(p.body_rates[2]), p.flags,
      static_cast<unsigned>(p.tags_used));
}

bool parseUnsigned(const char* text, unsigned long long max, unsigned long long& out) {
  char* end = nullptr;
  errno = 0;
  const unsigned long long v = std::strtoull(text, &end, 10);
  if (end == text || *end != '\0' || text[0] == '-' || errno != 0 || v > max) return false;
  out = v;
  return true;
}

// Opens the receiving socket: IPv6 dual-stack (IPv4 too) unless the group is IPv4.
int openSocket(int port, const std::string& group, const std::string& interface,
               std::string& error) {
  in_addr group4{};
  in6_addr group6{};
  const bool is4 = !group.empty() && ::inet_pton(AF_INET, group.c_str(), &group4) == 1;
  const bool is6 = !group.empty() && !is4 && ::inet_pton(AF_INET6, group.c_str(), &group6) == 1;
  if (!group.empty() && !is4 && !is6) {
    error = "--group '" + group + "' is not an IPv4 or IPv6 address";
    return -1;
  }
  if ((is4 && !IN_MULTICAST(ntohl(group4.s_addr))) || (is6 && !IN6_IS_ADDR_MULTICAST(&group6))) {
    error = "--group '" + group + "' is not a multicast address";
    return -1;
  }
  unsigned int if_index = 0;
  if (!interface.empty()) {
    if_index = ::if_nametoindex(interface.c_str());
    if (if_index == 0) {
      error = "unknown network interface '" + interface + "'";
      return -1;
    }
  }
  const int family = is4 ? AF_INET : AF_INET6;
  int fd = ::socket(family, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  bool v4_only = is4;
  if (fd < 0 && family == AF_INET6 && group.empty()) {  // no IPv6 on this host
    fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    v4_only = true;
  }
  if (fd < 0) {
    error = std::string("socket: ") + std::strerror(errno);
    return -1;
  }
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);  // several listeners on a group
  int rc = 0;
  if (v4_only) {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    a.sin_addr.s_addr = is4 ? group4.s_addr : htonl(INADDR_ANY);
    rc = ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
    if (rc == 0 && is4) {
      ip_mreqn mreq{};
      mreq.imr_multiaddr = group4;
      mreq.imr_ifindex = static_cast<int>(if_index);
      rc = ::setsockopt(fd, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof mreq);
    }
  } else {
    const int zero = 0;
    ::setsockopt(fd, IPPROTO_IPV6, IPV6_V6ONLY, &zero, sizeof zero);
    sockaddr_in6 a{};
    a.sin6_family = AF_INET6;
    a.sin6_port = htons(static_cast<std::uint16_t>(port));
    a.sin6_addr = in6addr_any;
    rc = ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
    if (rc == 0 && is6) {
      ipv6_mreq mreq{};
      mreq.ipv6mr_multiaddr = group6;
      mreq.ipv6mr_interface = if_index;
      rc = ::setsockopt(fd, IPPROTO_IPV6, IPV6_JOIN_GROUP, &mreq, sizeof mreq);
    }
  }
  if (rc != 0) {
    error = "cannot listen on port " + std::to_string(port) +
            (group.empty() ? "" : " group " + group) + ": " + std::strerror(errno);
    ::close(fd);
    return -1;
  }
  return fd;
}

// Sequence accounting of the accepted packets: gaps (and the packets they skipped),
// packets out of order, and sender restarts.
class SequenceTracker {
 public:
  void onPacket(std::uint32_t seq, ListenStats& st) {
    bool resync = false;
    if (have_seq_) {
      const std::uint32_t expected = last_seq_ + 1;  // wraps at 2^32 like the sender
      const auto ahead = static_cast<std::uint32_t>(seq - expected);
      if (ahead == 0) {
        have_behind_ = false;
      } else if (ahead < 0x80000000u) {
        ++st.gaps;
        st.missing += ahead;
        have_behind_ = false;
      } else if (have_behind_ && seq == behind_seq_ + 1) {
        // Two packets in a row that continue each other behind the last one: the
        // sender restarted its sequence, not a reordering. Follow the new sequence
        // (the first of the two was counted out of order).
        ++st.restarts;
        resync = true;
        have_behind_ = false;
      } else {
        ++st.out_of_order;
        have_behind_ = true;
        behind_seq_ = seq;
      }
    }
    if (!have_seq_ || resync || static_cast<std::int32_t>(seq - last_seq_) > 0) last_seq_ = seq;
    have_seq_ = true;
  }

 private:
  bool have_seq_ = false;
  std::uint32_t last_seq_ = 0;
  bool have_behind_ = false;  // the last packet was behind last_seq_
  std::uint32_t behind_seq_ = 0;
};

// Opens OUT and writes the header row; nullptr after printing why.
std::FILE* openCsv(const std::string& csv_path) {
  std::FILE* csv = std::fopen(csv_path.c_str(), "w");
  if (csv == nullptr) {
    std::fprintf(stderr, "tagtruth listen: cannot write %s: %s\n", csv_path.c_str(),
                 std::strerror(errno));
    return nullptr;
  }
  if (std::fputs(kCsvHeader, csv) < 0 || std::fflush(csv) != 0) {
    std::fprintf(stderr, "tagtruth listen: cannot write %s: %s\n", csv_path.c_str(),
                 std::strerror(errno));
    std::fclose(csv);
    return nullptr;
  }
  return csv;
}

struct ListenLimits {
  unsigned long long count = 0;  // stop after this many accepted packets (0: never)
  double timeout_s = 0.0;        // stop after this long without a datagram (0: never)
};

enum class ListenEnd { kStopped, kSocketFailed, kCsvFailed };

// Receives, checks and writes (CSV) or prints packets until Ctrl-C, --count or --timeout.
ListenEnd receivePackets(int fd, const ListenLimits& limits, std::FILE* csv,
                         const std::string& csv_path, ListenStats& st) {
  SequenceTracker sequence;
  double quiet_s = 0.0;
  std::uint8_t buf[65536];
  constexpr int kPollMs = 100;
  while (!g_listen_stop.load() && (limits.count == 0 || st.accepted < limits.count)) {
    pollfd p{fd, POLLIN, 0};
    const int r = ::poll(&p, 1, kPollMs);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) {
      std::fprintf(stderr, "tagtruth listen: poll: %s\n", std::strerror(errno));
      return ListenEnd::kSocketFailed;
    }
    if (r == 0) {
      quiet_s += kPollMs * 1e-3;
      if (limits.timeout_s > 0.0 && quiet_s >= limits.timeout_s) break;
      continue;
    }
    quiet_s = 0.0;
    const ssize_t n = ::recv(fd, buf, sizeof buf, MSG_TRUNC);
    if (n < 0) {
      if (errno == EINTR || errno == EAGAIN) continue;
      std::fprintf(stderr, "tagtruth listen: recv: %s\n", std::strerror(errno));
      return ListenEnd::kSocketFailed;
    }
    ++st.datagrams;
    // MSG_TRUNC returns the real length: an oversized datagram counts as bad length.
    const std::size_t len =
        static_cast<std::size_t>(n) > sizeof buf ? sizeof buf + 1 : static_cast<std::size_t>(n);
    core::TelemetryPacket pkt;
    const core::TelemetryDecodeStatus ds = len > sizeof buf
                                               ? core::TelemetryDecodeStatus::kBadLength
                                               : core::decodeTelemetry({buf, len}, pkt);
    if (ds != core::TelemetryDecodeStatus::kOk) {
      ++st.rejected[static_cast<int>(ds)];
      continue;
    }
    ++st.accepted;
    sequence.onPacket(pkt.sequence, st);
    if (csv != nullptr) {
      writeCsvRow(csv, pkt);
      // Each row to the kernel as it comes (a few hundred a second at most): a full disk
      // is seen at once and ends the listen with an error instead of losing packets.
      if (std::fflush(csv) != 0 || std::ferror(csv) != 0) {
        std::fprintf(stderr, "tagtruth listen: writing %s failed: %s\n", csv_path.c_str(),
                     std::strerror(errno));
        return ListenEnd::kCsvFailed;
      }
    } else {
      printLine(pkt);
    }
  }
  return ListenEnd::kStopped;
}

void printSummary(const ListenStats& st) {
  std::uint64_t rejected = 0;
  for (const std::uint64_t r : st.rejected) rejected += r;
  std::fprintf(
      stderr,
      "tagtruth listen: %llu datagrams, %llu packets accepted, %llu rejected "
      "(bad length %llu, bad magic %llu, bad version %llu, bad CRC %llu); "
      "sequence gaps %llu (%llu packets missing), out of order %llu, sender "
      "restarts %llu\n",
      static_cast<unsigned long long>(st.datagrams), static_cast<unsigned long long>(st.accepted),
      static_cast<unsigned long long>(rejected), static_cast<unsigned long long>(st.rejected[1]),
      static_cast<unsigned long long>(st.rejected[2]),
      static_cast<unsigned long long>(st.rejected[3]),
      static_cast<unsigned long long>(st.rejected[4]), static_cast<unsigned long long>(st.gaps),
      static_cast<unsigned long long>(st.missing), static_cast<unsigned long long>(st.out_of_order),
      static_cast<unsigned long long>(st.restarts));
}

}  // namespace

int cmdListen(int argc, char** argv) {
  int port = kNativeDefaultPort;
  std::string group, interface, csv_path;
  ListenLimits limits;
  ArgParser args("tagtruth listen", " (try tagtruth listen --help)");
  args.help(printListenHelp)
      .option({"--port"},
              [&](const std::string&, const std::string& v) -> std::string {
                unsigned long long n = 0;
                if (!parseUnsigned(v.c_str(), 65535, n) || n == 0)
                  return "--port: expected 1..65535, got '" + v + "'";
                port = static_cast<int>(n);
                return "";
              })
      .option({"--count"},
              [&](const std::string&, const std::string& v) -> std::string {
                unsigned long long n = 0;
                if (!parseUnsigned(v.c_str(), ~0ull, n) || n == 0)
                  return "--count: expected a positive integer, got '" + v + "'";
                limits.count = n;
                return "";
              })
      .option({"--timeout"},
              [&](const std::string&, const std::string& v) -> std::string {
                char* end = nullptr;
                limits.timeout_s = std::strtod(v.c_str(), &end);
                if (end == v.c_str() || *end != '\0' || !(limits.timeout_s > 0.0) ||
                    limits.timeout_s > 1e6)
                  return "--timeout: expected seconds > 0, got '" + v + "'";
                return "";
              })
      .option({"--group"}, group)
      .option({"--interface"}, interface)
      .option({"--csv"}, csv_path);
  int exit_code = kExitOk;
  if (!args.parseOrExit(argc, argv, exit_code)) return exit_code;

  std::string error;
  const int fd = openSocket(port, group, interface, error);
  if (fd < 0) {
    std::fprintf(stderr, "tagtruth listen: %s\n", error.c_str());
    return kExitFailure;
  }
  std::FILE* csv = nullptr;
  if (!csv_path.empty()) {
    csv = openCsv(csv_path);
    if (csv == nullptr) {
      ::close(fd);
      return kExitFailure;
    }
  }
  std::fprintf(stderr, "tagtruth listen: listening on UDP port %d%s%s\n", port,
               group.empty() ? "" : " group ", group.c_str());
  std::fflush(stderr);

  g_listen_stop.store(false);
  struct sigaction sa {};
  sa.sa_handler = onListenStop;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  ListenStats st;
  const ListenEnd end = receivePackets(fd, limits, csv, csv_path, st);
  signal(SIGINT, SIG_DFL);
  signal(SIGTERM, SIG_DFL);
  ::close(fd);
  bool csv_failed = end == ListenEnd::kCsvFailed;
  if (csv != nullptr && std::fclose(csv) != 0 && !csv_failed) {
    std::fprintf(stderr, "tagtruth listen: writing %s failed: %s\n", csv_path.c_str(),
                 std::strerror(errno));
    csv_failed = true;
  }
  if (csv == nullptr) std::fflush(stdout);

  printSummary(st);
  if (end == ListenEnd::kSocketFailed || csv_failed) return kExitFailure;
  if (limits.count > 0 && st.accepted < limits.count) {
    std::fprintf(stderr, "tagtruth listen: only %llu of the %llu packets asked for arrived\n",
                 static_cast<unsigned long long>(st.accepted), limits.count);
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace tagtruth::firmware
