// OutputSet end to end on real loopback sockets and ptys, with a hand-driven clock so
// heartbeats, backoff and summaries are deterministic. The integration test of the
// platform's links; OutputSet's logic alone is tested on in-memory links in
// test_output_set_fakes.cpp.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sched.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "app/output_links.hpp"
#include "output_samples.hpp"
#include "outputs/output_set.hpp"
#include "stream_text.hpp"
#include "tagtruth/core/wire/cobs.hpp"
#include "tagtruth/core/wire/mavlink.hpp"
#include "tagtruth/core/wire/telemetry_packet.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"

namespace tagtruth::firmware {
namespace {

// The program's links: real sockets and ptys (the fakes are in test_output_set_fakes.cpp).
OutputLinks& links() {
  static PlatformOutputLinks platform_links;
  return platform_links;
}

using Bytes = std::vector<std::uint8_t>;
using testing::countOf;
using testing::kMs;
using testing::readAll;
using testing::sampleFor;

class ManualClock final : public hal::Clock {
 public:
  std::int64_t mono = 1'000 * kMs;
  std::int64_t wall_offset = 1'765'000'000'000'000'000;
  [[nodiscard]] std::int64_t monotonicNs() const override { return mono; }
  [[nodiscard]] std::int64_t wallNs() const override { return mono + wall_offset; }
};

int boundUdp(const char* ip, int port, int& bound_port) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  ::inet_pton(AF_INET, ip, &a.sin_addr);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  bound_port = ntohs(a.sin_port);
  return fd;
}

std::vector<Bytes> receiveAll(int fd, int quiet_ms = 100) {
  std::vector<Bytes> out;
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, quiet_ms) <= 0) break;
    Bytes b(2048);
    const ssize_t n = ::recv(fd, b.data(), b.size(), 0);
    if (n < 0) break;
    b.resize(static_cast<std::size_t>(n));
    out.push_back(std::move(b));
  }
  return out;
}

OutputConfig udpNative(int port) {
  OutputConfig c;
  c.kind = "udp";
  c.format = "native";
  c.destination = "127.0.0.1:" + std::to_string(port);
  c.line = 7;
  return c;
}

TEST(OutputSet, OpenRejectsBadEntriesNamingEntryAndLine) {
  ManualClock clock;
  OutputSet set;
  std::string error;
  OutputConfig c = udpNative(47800);
  c.kind = "tcp";
  c.line = 12;
  EXPECT_FALSE(set.open({c}, links(), clock, error));
  EXPECT_NE(error.find("entry 1 (line 12)"), std::string::npos) << error;
  EXPECT_NE(error.find("tcp"), std::string::npos);
  struct Case {
    void (*mutate)(OutputConfig&);
    const char* expect;
  };
  const Case cases[] = {
      {[](OutputConfig& o) { o.format = "json"; }, "json"},
      {[](OutputConfig& o) { o.rate_divider = 0; }, "rate_divider"},
      {[](OutputConfig& o) { o.system_id = 0; }, "system_id"},
      {[](OutputConfig& o) { o.component_id = 256; }, "component_id"},
      {[](OutputConfig& o) { o.destination = "::1:5"; }, "brackets"},
      {[](OutputConfig& o) { o.destination = "127.0.0.1:99999"; }, "port"},
      {[](OutputConfig& o) { o.ttl = -1; }, "ttl"},
      {[](OutputConfig& o) {
         o.destination = "239.1.2.3:5";
         o.interface = "nosuch9";
       },
       "nosuch9"},
      {[](OutputConfig& o) {
         o.kind = "serial";
         o.destination = "";
       },
       "device path"},
      {[](OutputConfig& o) {
         o.kind = "serial";
         o.destination = "/dev/null";
         o.baud = 1234;
       },
       "1234"},
  };
  for (const Case& k : cases) {
    OutputConfig o = udpNative(47800);
    k.mutate(o);
    std::string e;
    EXPECT_FALSE(set.open({udpNative(47800), o}, links(), clock, e)) << k.expect;
    EXPECT_NE(e.find("entry 2"), std::string::npos) << e;
    EXPECT_NE(e.find(k.expect), std::string::npos) << e;
  }
}

TEST(OutputSet, NativeUdpDeliversEveryFrameWithContiguousSequenceAndEqualValues) {
  int port = 0;
  const int rx = boundUdp("127.0.0.1", 0, port);
  ASSERT_GE(rx, 0);
  ManualClock clock;
  OutputSet set;
  std::string error;
  ASSERT_TRUE(set.open({udpNative(port)}, links(), clock, error)) << error;
  std::vector<core::AttitudeSample> sent;
  std::vector<core::TelemetryPacket> got;
  for (std::uint64_t f = 0; f < 300; ++f) {
    clock.mono += 10 * kMs;
    core::AttitudeSample s = sampleFor(f, clock.mono - 3 * kMs);
    set.publish(s);
    EXPECT_EQ(s.send_time_ns, clock.mono);
    sent.push_back(s);
    if (f % 50 == 49) {  // drain before the socket buffer overflows
      for (const Bytes& d : receiveAll(rx, 50)) {
        core::TelemetryPacket p;
        ASSERT_EQ(core::decodeTelemetry(d, p), core::TelemetryDecodeStatus::kOk);
        got.push_back(p);
      }
    }
  }
  ::close(rx);
  ASSERT_EQ(got.size(), sent.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    const core::TelemetryPacket& p = got[i];
    const core::AttitudeSample& s = sent[i];
    EXPECT_EQ(p.sequence, i);
    EXPECT_EQ(p.frame, s.sequence);
    EXPECT_EQ(p.capture_time_us, s.capture_time_ns / 1000);
    EXPECT_EQ(p.send_time_us, s.send_time_ns / 1000);
    EXPECT_EQ(p.wall_offset_us, clock.wall_offset / 1000);
    EXPECT_EQ(p.attitude[0], s.attitude.roll);
    EXPECT_EQ(p.attitude[2], s.attitude.yaw);
    EXPECT_EQ(p.euler_rates[2], s.euler_rates.z());
    EXPECT_EQ(p.body_rates[0], s.body_rates.x());
    EXPECT_EQ(p.sigma_attitude[2], s.sigma_attitude.z());
    EXPECT_EQ(p.q_IB[1], s.q_IB.x());
    EXPECT_EQ(p.flags, s.flags);
    EXPECT_EQ(p.tags_used, s.tags_used);
  }
  EXPECT_EQ(set.counters(0).sent, 300u);
  EXPECT_EQ(set.latencyCount(), 300u);
  // Every frame had 3 ms capture->send: the histogram's p50 and max say so (within 3 %).
  EXPECT_NEAR(static_cast<double>(set.latencyQuantileNs(0.5)), 3e6, 3e6 * 0.035);
  EXPECT_EQ(set.latencyMaxNs(), 3 * kMs);
}

TEST(OutputSet, RateDividerSendsEveryNthFrame) {
  int port = 0;
  const int rx = boundUdp("127.0.0.1", 0, port);
  ManualClock clock;
  OutputSet set;
  std::string error;
  OutputConfig c = udpNative(port);
  c.rate_divider = 3;
  ASSERT_TRUE(set.open({c}, links(), clock, error)) << error;
  for (std::uint64_t f = 0; f < 100; ++f) {
    clock.mono += kMs;
    core::AttitudeSample s = sampleFor(f, clock.mono);
    set.publish(s);
  }
  const auto got = receiveAll(rx);
  ::close(rx);
  ASSERT_EQ(got.size(), 34u);
  for (std::size_t i = 0; i < got.size(); ++i) {
    core::TelemetryPacket p;
    ASSERT_EQ(core::decodeTelemetry(got[i], p), core::TelemetryDecodeStatus::kOk);
    EXPECT_EQ(p.sequence, i);   // the packet counter has no gaps
    EXPECT_EQ(p.frame, 3 * i);  // frames 0, 3, 6, ...
  }
}

TEST(OutputSet, MavlinkSendsHeartbeatAt1HzAndBothAttitudeMessagesPerFrame) {
  int port = 0;
  const int rx = boundUdp("127.0.0.1", 0, port);
  ManualClock clock;
  OutputSet set;
  std::string error;
  OutputConfig c = udpNative(port);
  c.format = "mavlink";
  c.system_id = 7;
  c.component_id = 99;
  c.messages = kSendHeartbeat | kSendAttitude | kSendAttitudeQuaternion;
  ASSERT_TRUE(set.open({c}, links(), clock, error)) << error;
  for (std::uint64_t f = 0; f < 30; ++f) {  // 3 s at 10 Hz
    core::AttitudeSample s = sampleFor(f, clock.mono);
    set.publish(s);
    clock.mono += 100 * kMs;
  }
  const auto got = receiveAll(rx);
  ::close(rx);
  ASSERT_EQ(got.size(), 3u + 60u);
  int heartbeats = 0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    const Bytes& m = got[i];
    ASSERT_GE(m.size(), 12u);
    EXPECT_EQ(m[0], 0xFD);
    EXPECT_EQ(m[4], static_cast<std::uint8_t>(i));  // one sequence per link
    EXPECT_EQ(m[5], 7);
    EXPECT_EQ(m[6], 99);
    EXPECT_EQ(m.size(), 10u + m[1] + 2u);
    const std::uint32_t id = m[7];
    const std::uint8_t extra = id == 0 ? 50 : id == 30 ? 39 : 246;
    Bytes covered(m.begin() + 1, m.end() - 2);
    covered.push_back(extra);
    const std::uint16_t crc = core::crcX25(covered);
    EXPECT_EQ(m[m.size() - 2] | (m[m.size() - 1] << 8), crc);
    if (id == 0) ++heartbeats;
  }
  EXPECT_EQ(heartbeats, 3);
  EXPECT_EQ(got[0][7], 0);  // the first message is a heartbeat
  EXPECT_EQ(got[1][7], 30);
  EXPECT_EQ(got[2][7], 31);
}

TEST(OutputSet, MavlinkDefaultAddsSystemTimeAndOdometryOnceTheFilterHasAState) {
  int port = 0;
  const int rx = boundUdp("127.0.0.1", 0, port);
  ManualClock clock;
  OutputSet set;
  std::string error;
  OutputConfig c = udpNative(port);
  c.format = "mavlink";
  c.messages = kDefaultMavlinkMessages & ~kAnswerTimesync;  // no responder thread here
  ASSERT_TRUE(set.open({c}, links(), clock, error)) << error;
  for (std::uint64_t f = 0; f < 20; ++f) {  // 2 s at 10 Hz; the filter initialises at frame 5
    core::AttitudeSample s = sampleFor(f, clock.mono);
    if (f < 5) s.flags = 0;
    s.mid_exposure_ns = clock.mono + 3 * kMs;
    set.publish(s);
    clock.mono += 100 * kMs;
  }
  const auto got = receiveAll(rx);
  ::close(rx);
  int counts[400] = {};
  core::MavlinkParser parser;
  std::uint64_t first_odometry_us = 0;
  for (const Bytes& m : got) {
    int messages = 0;
    for (const std::uint8_t b : m) {
      if (!parser.push(b)) continue;
      ++messages;
      ++counts[parser.message().msgid];
      if (parser.message().msgid == core::kMavlinkMsgOdometry && first_odometry_us == 0)
        std::memcpy(&first_odometry_us, parser.message().payload.data(), 8);
      if (parser.message().msgid == core::kMavlinkMsgSystemTime) {
        std::uint64_t unix_us = 0;
        std::memcpy(&unix_us, parser.message().payload.data(), 8);
        EXPECT_GT(unix_us, 1'700'000'000'000'000ull);
      }
    }
    EXPECT_EQ(messages, 1);  // one message per datagram, each with a good CRC
  }
  EXPECT_EQ(parser.crcErrors(), 0u);
  EXPECT_EQ(counts[core::kMavlinkMsgHeartbeat], 2);
  EXPECT_EQ(counts[core::kMavlinkMsgSystemTime], 2);
  EXPECT_EQ(counts[core::kMavlinkMsgAttitude], 20);
  EXPECT_EQ(counts[core::kMavlinkMsgAttitudeQuaternion], 20);
  EXPECT_EQ(counts[core::kMavlinkMsgOdometry], 15);  // none before the filter's state
  // time_usec: the mid-exposure of frame 5 (1.5 s after the start, + 3 ms).
  EXPECT_EQ(first_odometry_us, static_cast<std::uint64_t>((1'000 + 500 + 3) * 1000));
}

TEST(OutputSet, MessagesListSendsOnlyWhatItNames) {
  int port = 0;
  const int rx = boundUdp("127.0.0.1", 0, port);
  ManualClock clock;
  OutputSet set;
  std::string error;
  OutputConfig c = udpNative(port);
  c.format = "mavlink";
  c.messages = kSendOdometry;
  ASSERT_TRUE(set.open({c}, links(), clock, error)) << error;
  for (std::uint64_t f = 0; f < 12; ++f) {
    core::AttitudeSample s = sampleFor(f, clock.mono);
    set.publish(s);
    clock.mono += 100 * kMs;
  }
  const auto got = receiveAll(rx);
  ::close(rx);
  ASSERT_EQ(got.size(), 12u);
  for (const Bytes& m : got) EXPECT_EQ(m[7] | (m[8] << 8), 331);
  EXPECT_EQ(set.counters(0).sent, 12u);
}

TEST(OutputSet, NativeVersion2CarriesTheCovarianceAndLoopLatency) {
  int port = 0;
  const int rx = boundUdp("127.0.0.1", 0, port);
  ManualClock clock;
  OutputSet set;
  std::string error;
  OutputConfig c = udpNative(port);
  c.packet_version = 2;
  ASSERT_TRUE(set.open({c}, links(), clock, error)) << error;
  core::AttitudeSample s = sampleFor(3, clock.mono - 20 * kMs);
  s.acquired_time_ns = clock.mono - 2 * kMs;
  s.attitude_covariance = core::Mat3::Identity() * 1e-6;
  set.publish(s);
  const auto got = receiveAll(rx);
  ::close(rx);
  ASSERT_EQ(got.size(), 1u);
  ASSERT_EQ(got[0].size(), core::kTelemetryV2PacketSize);
  core::TelemetryPacket p;
  ASSERT_EQ(core::decodeTelemetry(got[0], p), core::TelemetryDecodeStatus::kOk);
  EXPECT_EQ(p.version, 2);
  EXPECT_EQ(p.loop_latency_us, 2000u);
  EXPECT_EQ(p.attitude_covariance[0], 1e-6);
  EXPECT_EQ(p.attitude_covariance[1], 0.0);
}

// A ground station on loopback: binds the port the output sends to, and answers from
// it, as QGroundControl and MAVProxy do. Real sockets, the real clock.
TEST(OutputSet, TimesyncRequestIsAnsweredAtOnceWithTheRequestersTimeAndOurs) {
  int port = 0;
  const int gcs = boundUdp("127.0.0.1", 0, port);
  platform::SystemClock clock;
  OutputSet set;
  std::string error;
  OutputConfig c = udpNative(port);
  c.format = "mavlink";
  c.system_id = 5;
  ASSERT_TRUE(set.open({c}, links(), clock, error)) << error;
  core::AttitudeSample s = sampleFor(1, clock.monotonicNs());
  set.publish(s);  // the ground station learns our address from this datagram
  sockaddr_storage box{};
  socklen_t box_len = sizeof box;
  Bytes first(2048);
  pollfd pf{gcs, POLLIN, 0};
  ASSERT_EQ(::poll(&pf, 1, 1000), 1);
  ASSERT_GT(
      ::recvfrom(gcs, first.data(), first.size(), 0, reinterpret_cast<sockaddr*>(&box), &box_len),
      0);
  while (!receiveAll(gcs, 50).empty()) {
  }

  core::MavlinkEncoder gcs_encoder(255, 190);
  std::array<std::uint8_t, core::kMavlinkMaxFrame> frame{};
  constexpr int kRequests = 200;
  std::vector<double> rtt_us, offset_us;
  int answered = 0, wrong = 0;
  for (int i = 0; i < kRequests; ++i) {
    core::MavlinkTimesync request;
    request.ts1 =
        clock.monotonicNs() + 1'000'000'000'000 * 3;  // the ground station's clock: 3000 s ahead
    request.target_system = i % 2 ? 5 : 0;            // addressed to us, or broadcast
    const std::size_t n = gcs_encoder.encode(request, frame);
    const std::int64_t sent_ns = clock.monotonicNs();
    ASSERT_EQ(::sendto(gcs, frame.data(), n, 0, reinterpret_cast<sockaddr*>(&box), box_len),
              static_cast<ssize_t>(n));
    bool got = false;
    while (!got) {
      pollfd p{gcs, POLLIN, 0};
      if (::poll(&p, 1, 500) != 1) break;
      Bytes b(2048);
      const ssize_t m = ::recv(gcs, b.data(), b.size(), 0);
      const std::int64_t received_ns = clock.monotonicNs();
      core::MavlinkParser parser;
      for (ssize_t k = 0; k < m; ++k) {
        if (!parser.push(b[static_cast<std::size_t>(k)]) ||
            parser.message().msgid != core::kMavlinkMsgTimesync)
          continue;
        const core::MavlinkTimesync answer = core::decodeMavlinkTimesync(parser.message());
        got = true;
        ++answered;
        if (answer.ts1 != request.ts1 || answer.target_system != 255 ||
            answer.target_component != 190 || parser.message().sysid != 5)
          ++wrong;
        rtt_us.push_back(static_cast<double>(received_ns - sent_ns) * 1e-3);
        // The offset the requester estimates, against the truth (both clocks are one here
        // except for the 3000 s we added): its error is the sync error.
        const double estimate =
            static_cast<double>(answer.tc1) - 0.5 * static_cast<double>(sent_ns + received_ns);
        offset_us.push_back(estimate * 1e-3);
      }
    }
    // A request for another system and an answer (tc1 != 0) must be ignored.
    if (i == 0) {
      core::MavlinkTimesync other = request;
      other.target_system = 77;
      std::size_t k = gcs_encoder.encode(other, frame);
      ::sendto(gcs, frame.data(), k, 0, reinterpret_cast<sockaddr*>(&box), box_len);
      other.target_system = 0;
      other.tc1 = 42;
      k = gcs_encoder.encode(other, frame);
      ::sendto(gcs, frame.data(), k, 0, reinterpret_cast<sockaddr*>(&box), box_len);
    }
  }
  EXPECT_TRUE(receiveAll(gcs, 200).empty());  // nothing answered the two ignored messages
  ::close(gcs);
  ASSERT_EQ(answered, kRequests);
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(set.timesyncAnswers(0), static_cast<std::uint64_t>(kRequests));
  // tc1 lies between our receive and our send, both inside the requester's round trip:
  // each estimate is off by at most half of its own round trip.
  for (std::size_t i = 0; i < offset_us.size(); ++i)
    EXPECT_LE(std::fabs(offset_us[i]), 0.5 * rtt_us[i] + 1.0) << i;
  std::sort(rtt_us.begin(), rtt_us.end());
  std::vector<double> abs_offset;
  for (const double o : offset_us) abs_offset.push_back(std::fabs(o));
  std::sort(abs_offset.begin(), abs_offset.end());
  std::printf(
      "TIMESYNC on loopback, %d requests: round trip p50 %.1f us, p99 %.1f us, max %.1f us; "
      "|offset error| p50 %.1f us, p99 %.1f us, max %.1f us\n",
      kRequests, rtt_us[kRequests / 2], rtt_us[kRequests * 99 / 100], rtt_us.back(),
      abs_offset[kRequests / 2], abs_offset[kRequests * 99 / 100], abs_offset.back());
  // PX4 uses a round trip only below 10 ms; the median here is far below that.
  EXPECT_LT(rtt_us[kRequests / 2], 10'000.0);
}

// With the TIMESYNC responder reading the socket, "nobody listening" (ICMP port
// unreachable) may surface on its read instead of the next send: it must still be
// counted and backed off like a send error.
TEST(OutputSet, MavlinkWithTimesyncStillCountsNobodyListeningAndReopens) {
  int port = 0;
  ::close(boundUdp("127.0.0.1", 0, port));  // nobody listens there
  ManualClock clock;
  OutputSet set;
  set.setLog(nullptr);
  std::string error;
  OutputConfig c = udpNative(port);
  c.format = "mavlink";
  ASSERT_TRUE(set.open({c}, links(), clock, error)) << error;
  for (std::uint64_t f = 0; f < 60; ++f) {
    core::AttitudeSample s = sampleFor(f, clock.mono);
    set.publish(s);
    clock.mono += 100 * kMs;
    std::this_thread::sleep_for(std::chrono::milliseconds(3));  // the ICMP error comes back
  }
  const OutputCounters& k = set.counters(0);
  EXPECT_GT(k.errors[static_cast<int>(hal::LinkError::kRefused)], 2u);
  EXPECT_GT(k.reopens, 2u);
  EXPECT_GT(k.dropped, 0u);
}

// A free UDP port on 127.0.0.1 below the kernel's ephemeral range: the test needs it
// closed for 30 s and then binds it, and other tests (run in parallel) bind port 0, which
// the kernel serves from the ephemeral range only, so they cannot take it meanwhile.
int closedPortOutsideEphemeralRange() {
  int low = 32768;
  if (std::FILE* f = std::fopen("/proc/sys/net/ipv4/ip_local_port_range", "r")) {
    if (std::fscanf(f, "%d", &low) != 1) low = 32768;
    std::fclose(f);
  }
  const int first = 10000;
  if (low <= first + 1) return -1;
  const int span = low - first;
  for (int i = 0; i < span; ++i) {
    const int candidate = first + (static_cast<int>(::getpid()) + i * 7919) % span;
    int bound = 0;
    const int fd = boundUdp("127.0.0.1", candidate, bound);
    if (fd < 0) continue;
    ::close(fd);
    return candidate;
  }
  return -1;
}

TEST(OutputSet, NobodyListeningIsCountedReportedOnceAndRetriedWithBackoffUntilSomeoneListens) {
  const int port = closedPortOutsideEphemeralRange();
  ASSERT_GT(port, 0) << "no free UDP port below the ephemeral range";
  // The port is closed: ICMP port unreachable.
  ManualClock clock;
  OutputSet set;
  std::FILE* log = std::tmpfile();
  set.setLog(log);
  std::string error;
  ASSERT_TRUE(set.open({udpNative(port)}, links(), clock, error)) << error;
  constexpr int kFrames = 3000;  // 30 s at 100 Hz
  for (int f = 0; f < kFrames; ++f) {
    clock.mono += 10 * kMs;
    core::AttitudeSample s = sampleFor(static_cast<std::uint64_t>(f), clock.mono);
    set.publish(s);
    // Give the ICMP reply time to come back: in real life frames are apart anyway.
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  const OutputCounters& c = set.counters(0);
  const auto refused = c.errors[static_cast<int>(hal::LinkError::kRefused)];
  EXPECT_GT(refused, 3u);
  EXPECT_GT(c.reopens, 3u);
  // Backoff up to 2 s: over 30 s far fewer attempts than frames.
  EXPECT_LT(c.sent + refused, 200u);
  EXPECT_EQ(c.sent + c.dropped, static_cast<std::uint64_t>(kFrames));
  const std::string text = readAll(log);
  EXPECT_EQ(countOf(text, "): connection refused"), 1) << text;  // reported once ...
  EXPECT_GE(countOf(text, "in the last 10 s"), 2) << text;       // ... then summarised
  EXPECT_NE(text.find("config line 7"), std::string::npos);

  // Someone starts listening: within one backoff period packets arrive again.
  int again = 0;
  const int rx = boundUdp("127.0.0.1", port, again);
  ASSERT_GE(rx, 0) << "port " << port << " was taken in the meantime";
  for (int f = 0; f < 400; ++f) {
    clock.mono += 10 * kMs;
    core::AttitudeSample s = sampleFor(static_cast<std::uint64_t>(kFrames + f), clock.mono);
    set.publish(s);
  }
  const auto got = receiveAll(rx);
  ::close(rx);
  EXPECT_GE(got.size(), 150u);  // at most ~2.5 s of the 4 s lost to the last backoff step
  std::fclose(log);
}

TEST(OutputSet, AHostThatDoesNotResolveIsRetriedLikeAMissingSerialDevice) {
  // Before: open() failed ("cannot resolve"), so `run` would not start while the lab's
  // DNS or network was down; a missing serial device was already retried.
  ManualClock clock;
  OutputSet set;
  std::FILE* log = std::tmpfile();
  set.setLog(log);
  OutputConfig c = udpNative(0);
  c.destination = "ground-station.invalid:47800";  // RFC 6761: never resolves
  std::string error;
  ASSERT_TRUE(set.open({c}, links(), clock, error)) << error;
  for (int f = 0; f < 500; ++f) {  // 5 s at 100 Hz
    clock.mono += 10 * kMs;
    core::AttitudeSample s = sampleFor(static_cast<std::uint64_t>(f), clock.mono);
    set.publish(s);
  }
  const OutputCounters& counters = set.counters(0);
  EXPECT_EQ(counters.sent, 0u);
  EXPECT_EQ(counters.dropped, 500u);
  const auto unresolved = counters.errors[static_cast<int>(hal::LinkError::kUnresolved)];
  EXPECT_GE(unresolved, 3u);    // retried ...
  EXPECT_LT(unresolved, 100u);  // ... with backoff, not every frame
  const std::string text = readAll(log);
  EXPECT_EQ(countOf(text, "host name does not resolve"), 1) << text;
  EXPECT_NE(text.find("ground-station.invalid:47800"), std::string::npos) << text;
  EXPECT_NE(text.find("config line 7"), std::string::npos) << text;
  EXPECT_NE(text.find("looked up again"), std::string::npos) << text;
  std::fclose(log);
}

// A pty pair whose slave is reached through a symlink, like /dev/serial/by-id/...
class LabSerial {
 public:
  LabSerial() {
    dir_ = std::filesystem::temp_directory_path() /
           ("tagtruth_outputs_" + std::to_string(::getpid()) + "_" + std::to_string(counter_++));
    std::filesystem::create_directories(dir_);
    link_ = dir_ / "ttyLAB";
    plug();
  }
  ~LabSerial() {
    unplug();
    std::filesystem::remove_all(dir_);
  }
  void plug() {
    master_ = ::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
    ::grantpt(master_);
    ::unlockpt(master_);
    char name[128] = {};
    ::ptsname_r(master_, name, sizeof name);
    ::fcntl(master_, F_SETFL, ::fcntl(master_, F_GETFL) | O_NONBLOCK);
    std::filesystem::remove(link_);
    std::filesystem::create_symlink(name, link_);
  }
  void unplug() {
    if (master_ >= 0) ::close(master_);
    master_ = -1;
  }
  [[nodiscard]] std::string path() const { return link_.string(); }
  ssize_t write(std::span<const std::uint8_t> bytes) {
    return ::write(master_, bytes.data(), bytes.size());
  }
  Bytes drain(int quiet_ms = 100) {
    Bytes out;
    std::uint8_t buf[4096];
    for (;;) {
      pollfd p{master_, POLLIN, 0};
      if (::poll(&p, 1, quiet_ms) <= 0) break;
      const ssize_t n = ::read(master_, buf, sizeof buf);
      if (n <= 0) break;
      out.insert(out.end(), buf, buf + n);
    }
    return out;
  }

 private:
  static inline int counter_ = 0;
  std::filesystem::path dir_;
  std::filesystem::path link_;
  int master_ = -1;
};

// Splits a byte stream at 0x00 and decodes each COBS frame as a native packet.
struct SerialDecode {
  std::vector<core::TelemetryPacket> packets;
  int bad = 0;
};
SerialDecode decodeStream(const Bytes& stream) {
  SerialDecode out;
  Bytes frame;
  Bytes decoded(512);
  for (const std::uint8_t b : stream) {
    if (b != 0) {
      frame.push_back(b);
      continue;
    }
    if (frame.empty()) continue;
    const std::ptrdiff_t n = core::cobsDecode(frame, decoded);
    core::TelemetryPacket p;
    if (n > 0 && core::decodeTelemetry({decoded.data(), static_cast<std::size_t>(n)}, p) ==
                     core::TelemetryDecodeStatus::kOk) {
      out.packets.push_back(p);
    } else {
      ++out.bad;
    }
    frame.clear();
  }
  return out;
}

TEST(OutputSet, SerialNativeIsCobsFramedAndSurvivesTheDeviceGoingAway) {
  LabSerial serial;
  ManualClock clock;
  OutputSet set;
  std::FILE* log = std::tmpfile();
  set.setLog(log);
  OutputConfig c;
  c.kind = "serial";
  c.format = "native";
  c.destination = serial.path();
  c.line = 30;
  std::string error;
  ASSERT_TRUE(set.open({c}, links(), clock, error)) << error;
  std::uint64_t frame = 0;
  auto publishFrames = [&](int n) {
    for (int i = 0; i < n; ++i) {
      clock.mono += 10 * kMs;
      core::AttitudeSample s = sampleFor(frame++, clock.mono);
      set.publish(s);
    }
  };
  publishFrames(40);
  SerialDecode first = decodeStream(serial.drain());
  ASSERT_EQ(first.packets.size(), 40u);
  EXPECT_EQ(first.bad, 0);
  for (std::size_t i = 0; i < 40; ++i) EXPECT_EQ(first.packets[i].sequence, i);

  serial.unplug();     // device gone
  publishFrames(500);  // 5 s without the device
  const OutputCounters& k = set.counters(0);
  EXPECT_GE(k.errors[static_cast<int>(hal::LinkError::kIo)], 1u);
  EXPECT_GT(k.errors[static_cast<int>(hal::LinkError::kDeviceGone)], 1u);  // reopen: no such file
  EXPECT_LT(k.errors[static_cast<int>(hal::LinkError::kDeviceGone)],
            20u);  // backoff, not per frame
  serial.plug();
  Bytes stream;
  for (int chunk = 0; chunk < 20; ++chunk) {  // 4 s: the backoff (at most 2 s) brings it back
    publishFrames(20);
    const Bytes got = serial.drain(5);
    stream.insert(stream.end(), got.begin(), got.end());
  }
  const SerialDecode after = decodeStream(stream);
  EXPECT_GE(k.reopens, 1u);
  EXPECT_GE(after.packets.size(), 150u);
  EXPECT_EQ(after.bad, 0);
  for (std::size_t i = 1; i < after.packets.size(); ++i)
    EXPECT_EQ(after.packets[i].sequence, after.packets[i - 1].sequence + 1);
  const std::string text = readAll(log);
  EXPECT_EQ(countOf(text, "): device gone"), 1) << text;
  EXPECT_EQ(countOf(text, "): I/O error"), 1) << text;
  std::fclose(log);
}

TEST(OutputSet, SerialNotDrainingDropsWholePacketsAndNeverBlocks) {
  LabSerial serial;
  ManualClock clock;
  OutputSet set;
  std::FILE* log = std::tmpfile();
  set.setLog(log);
  OutputConfig c;
  c.kind = "serial";
  c.format = "native";
  c.destination = serial.path();
  std::string error;
  ASSERT_TRUE(set.open({c}, links(), clock, error)) << error;
  for (std::uint64_t f = 0; f < 3000; ++f) {  // nobody reads
    clock.mono += 10 * kMs;
    core::AttitudeSample s = sampleFor(f, clock.mono);
    set.publish(s);
  }
  const OutputCounters& k = set.counters(0);
  const auto would_block = k.errors[static_cast<int>(hal::LinkError::kWouldBlock)];
  EXPECT_GT(would_block, 100u);
  EXPECT_EQ(k.sent + k.dropped, 3000u);
  EXPECT_EQ(k.reopens, 0u);  // a full buffer is not a broken link
  // What the reader finally gets is whole packets only; the sequence counts those sent.
  Bytes stream = serial.drain();
  for (int i = 0; i < 20; ++i) {  // let the queued tail through
    clock.mono += 10 * kMs;
    core::AttitudeSample s = sampleFor(3000 + static_cast<std::uint64_t>(i), clock.mono);
    set.publish(s);
    const Bytes more = serial.drain(20);
    stream.insert(stream.end(), more.begin(), more.end());
  }
  const SerialDecode d = decodeStream(stream);
  EXPECT_EQ(d.bad, 0);
  EXPECT_EQ(d.packets.size(), k.sent);
  for (std::size_t i = 0; i < d.packets.size(); ++i) EXPECT_EQ(d.packets[i].sequence, i);
  const std::string text = readAll(log);
  EXPECT_EQ(countOf(text, "): buffer full"), 1) << text;
  std::fclose(log);
}

TEST(OutputSet, NetworkUnreachableIsRetriedWithBackoffUntilTheRouteAppears) {
  // In a fresh network namespace nothing but loopback exists; 10.200.0.1 has no route
  // until the test adds it (the lab network coming up).
  bool entered = false;
  std::string why;
  std::uint64_t unreachable = 0, attempts_while_down = 0, reopens = 0;
  std::size_t received = 0;
  std::string text;
  std::thread t([&] {
    if (::unshare(CLONE_NEWNET) != 0) {
      why = std::strerror(errno);
      return;
    }
    entered = true;
    if (std::system("ip link set lo up") != 0) return;
    ManualClock clock;
    OutputSet set;
    std::FILE* log = std::tmpfile();
    set.setLog(log);
    std::string error;
    OutputConfig c = udpNative(47899);
    c.destination = "10.200.0.1:47899";
    if (!set.open({c}, links(), clock, error)) return;
    for (int f = 0; f < 1000; ++f) {  // 10 s down
      clock.mono += 10 * kMs;
      core::AttitudeSample s = sampleFor(static_cast<std::uint64_t>(f), clock.mono);
      set.publish(s);
    }
    unreachable = set.counters(0).errors[static_cast<int>(hal::LinkError::kUnreachable)];
    attempts_while_down = unreachable + set.counters(0).sent;
    if (std::system("ip addr add 10.200.0.1/32 dev lo") != 0) return;
    int port = 0;
    const int rx = boundUdp("10.200.0.1", 47899, port);
    for (int f = 0; f < 300; ++f) {
      clock.mono += 10 * kMs;
      core::AttitudeSample s = sampleFor(static_cast<std::uint64_t>(1000 + f), clock.mono);
      set.publish(s);
    }
    received = receiveAll(rx).size();
    ::close(rx);
    reopens = set.counters(0).reopens;
    text = readAll(log);
    std::fclose(log);
  });
  t.join();
  if (!entered) GTEST_SKIP() << "needs CAP_SYS_ADMIN for a network namespace: " << why;
  EXPECT_GT(unreachable, 3u);
  EXPECT_LT(attempts_while_down, 20u);  // 50 ms, 100 ms, ... 2 s: about 9 attempts in 10 s
  EXPECT_EQ(reopens, 1u);
  EXPECT_GE(received, 100u);
  EXPECT_EQ(countOf(text, "): network unreachable"), 1) << text;
}

// MAVLink over a serial line (a pty): the output reads the line and answers TIMESYNC on it.
TEST(OutputSet, SerialMavlinkAnswersTimesyncOnTheLine) {
  LabSerial lab;
  platform::SystemClock clock;
  OutputSet set;
  std::string error;
  OutputConfig c = udpNative(0);
  c.kind = "serial";
  c.format = "mavlink";
  c.destination = lab.path();
  c.baud = 921600;
  ASSERT_TRUE(set.open({c}, links(), clock, error)) << error;
  core::AttitudeSample s = sampleFor(1, clock.monotonicNs());
  set.publish(s);
  (void)lab.drain(50);
  core::MavlinkEncoder gcs(255, 190);
  std::array<std::uint8_t, core::kMavlinkMaxFrame> frame{};
  constexpr int kRequests = 50;
  int answered = 0;
  std::vector<double> rtt_us;
  for (int i = 0; i < kRequests; ++i) {
    core::MavlinkTimesync request;
    request.ts1 = 1'000'000 + i;
    const std::size_t n = gcs.encode(request, frame);
    const std::int64_t sent_ns = clock.monotonicNs();
    ASSERT_EQ(lab.write({frame.data(), n}), static_cast<ssize_t>(n));
    core::MavlinkParser parser;
    bool got = false;
    for (int tries = 0; tries < 50 && !got; ++tries) {
      for (const std::uint8_t b : lab.drain(2)) {
        if (parser.push(b) && parser.message().msgid == core::kMavlinkMsgTimesync) {
          const core::MavlinkTimesync a = core::decodeMavlinkTimesync(parser.message());
          got = a.ts1 == request.ts1 && a.tc1 != 0 && a.target_system == 255;
        }
      }
    }
    if (got) {
      ++answered;
      rtt_us.push_back(static_cast<double>(clock.monotonicNs() - sent_ns) * 1e-3);
    }
  }
  ASSERT_EQ(answered, kRequests);
  std::sort(rtt_us.begin(), rtt_us.end());
  std::printf(
      "TIMESYNC over a pty, %d requests: round trip p50 %.1f us, max %.1f us "
      "(includes this test's 2 ms quiet wait)\n",
      kRequests, rtt_us[kRequests / 2], rtt_us.back());
}

}  // namespace
}  // namespace tagtruth::firmware
