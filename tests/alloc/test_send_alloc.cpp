// The send path allocates nothing per packet (STYLE.md "Fixed allocation"): OutputSet::
// publish() to four outputs at once — UDP native, UDP MAVLink, serial native over a pty
// and a UDP destination nobody listens on (the error path) — under the counting allocator.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "alloc_counter.hpp"
#include "app/output_links.hpp"
#include "outputs/output_set.hpp"
#include "tagtruth/core/wire/mavlink.hpp"
#include "tagtruth/platform/linux/system_clock.hpp"

namespace tagtruth::firmware {
namespace {

// The program's links: real sockets and a pty.
OutputLinks& links() {
  static PlatformOutputLinks platform_links;
  return platform_links;
}

int udpReceiver(int& port) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  port = ntohs(a.sin_port);
  return fd;
}

void drainUdp(int fd) {
  char buf[2048];
  while (::recv(fd, buf, sizeof buf, MSG_DONTWAIT) > 0) {
  }
}

void drainPty(int fd) {
  char buf[4096];
  while (::read(fd, buf, sizeof buf) > 0) {
  }
}

TEST(SendAlloc, CounterSeesAnAllocation) {  // positive control
  testing::AllocationScope scope;
  std::vector<int>* v = new std::vector<int>(100);
  EXPECT_GE(scope.allocations(), 2u);
  delete v;
}

TEST(SendAlloc, PublishAllocatesNothingPerPacket) {
  int native_port = 0, mavlink_port = 0, dead_port = 0;
  const int native_rx = udpReceiver(native_port);
  const int mavlink_rx = udpReceiver(mavlink_port);
  ::close(udpReceiver(dead_port));  // nobody listens there: ICMP port unreachable
  const int master = ::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
  ASSERT_GE(master, 0);
  ASSERT_EQ(::grantpt(master), 0);
  ASSERT_EQ(::unlockpt(master), 0);
  char pts[128] = {};
  ASSERT_EQ(::ptsname_r(master, pts, sizeof pts), 0);
  ::fcntl(master, F_SETFL, ::fcntl(master, F_GETFL) | O_NONBLOCK);

  std::vector<OutputConfig> outputs(4);
  outputs[0].kind = "udp";
  outputs[0].format = "native";
  outputs[0].destination = "127.0.0.1:" + std::to_string(native_port);
  outputs[0].packet_version = 2;
  outputs[1].kind = "udp";  // the default messages: ODOMETRY, SYSTEM_TIME, TIMESYNC answers
  outputs[1].format = "mavlink";
  outputs[1].destination = "127.0.0.1:" + std::to_string(mavlink_port);
  outputs[2].kind = "serial";
  outputs[2].format = "native";
  outputs[2].destination = pts;
  outputs[3].kind = "udp";
  outputs[3].format = "native";
  outputs[3].destination = "127.0.0.1:" + std::to_string(dead_port);
  platform::SystemClock clock;
  OutputSet set;
  std::string error;
  ASSERT_TRUE(set.open(outputs, links(), clock, error)) << error;

  core::AttitudeSample s;
  s.flags = core::kFlagFilterInitialised;  // ODOMETRY is sent only with a filter state
  s.attitude_covariance.setIdentity();
  s.rate_covariance.setIdentity();
  s.euler_rates.setConstant(0.1);
  s.body_rates.setConstant(0.2);
  s.sigma_attitude.setConstant(0.01);
  s.sigma_body_rates.setConstant(0.02);
  // A ground station that sends TIMESYNC requests back to the box's MAVLink socket, so
  // the responder thread answers inside the counted scope too.
  sockaddr_storage box{};
  socklen_t box_len = 0;
  core::MavlinkEncoder gcs(255, 190);
  std::array<std::uint8_t, core::kMavlinkMaxFrame> request{};
  auto publishFrames = [&](int n, std::uint64_t first) {
    for (int i = 0; i < n; ++i) {
      s.sequence = first + static_cast<std::uint64_t>(i);
      s.capture_time_ns = clock.monotonicNs();
      s.mid_exposure_ns = s.capture_time_ns;
      s.acquired_time_ns = s.capture_time_ns;
      s.attitude.roll = 1e-3 * static_cast<double>(i);
      set.publish(s);
      if (box_len > 0 && i % 4 == 0) {
        core::MavlinkTimesync t;
        t.ts1 = clock.monotonicNs();
        const std::size_t len = gcs.encode(t, request);
        (void)::sendto(mavlink_rx, request.data(), len, 0, reinterpret_cast<sockaddr*>(&box),
                       box_len);
      }
      if (i % 16 == 0) {
        drainUdp(native_rx);
        drainUdp(mavlink_rx);
        drainPty(master);
      }
      if (i % 8 == 0) std::this_thread::sleep_for(std::chrono::microseconds(500));
    }
  };
  // Warm-up: the first heartbeat, the first error reports (printed once per kind).
  s.capture_time_ns = clock.monotonicNs();
  set.publish(s);  // the ground station learns the box's address from it
  box_len = sizeof box;
  std::array<std::uint8_t, 512> first{};
  pollfd ready{mavlink_rx, POLLIN, 0};
  ASSERT_EQ(::poll(&ready, 1, 1000), 1);
  ASSERT_GT(::recvfrom(mavlink_rx, first.data(), first.size(), 0, reinterpret_cast<sockaddr*>(&box),
                       &box_len),
            0);
  publishFrames(199, 1);
  const std::uint64_t answers_before = set.timesyncAnswers(1);

  constexpr int kFrames = 5000;
  const std::uint64_t sent_before =
      set.counters(0).sent + set.counters(1).sent + set.counters(2).sent + set.counters(3).sent;
  std::uint64_t allocations = 0;
  {
    testing::AllocationScope scope;
    publishFrames(kFrames, 200);
    allocations = scope.allocations();
  }
  const std::uint64_t sent = set.counters(0).sent + set.counters(1).sent + set.counters(2).sent +
                             set.counters(3).sent - sent_before;
  const auto refused = set.counters(3).errors[static_cast<int>(hal::LinkError::kRefused)];
  std::printf(
      "send path: %llu allocations over %d frames, %llu packets/messages sent "
      "(%.4f allocations per packet); error path exercised: %llu refused, %llu reopens\n",
      static_cast<unsigned long long>(allocations), kFrames, static_cast<unsigned long long>(sent),
      sent > 0 ? static_cast<double>(allocations) / static_cast<double>(sent) : 0.0,
      static_cast<unsigned long long>(refused),
      static_cast<unsigned long long>(set.counters(3).reopens));
  const std::uint64_t answers = set.timesyncAnswers(1) - answers_before;
  std::printf("TIMESYNC answers inside the scope: %llu\n",
              static_cast<unsigned long long>(answers));
  EXPECT_EQ(allocations, 0u);
  // native v2 + 3 MAVLink (ATTITUDE, ATTITUDE_QUATERNION, ODOMETRY) + serial per frame
  EXPECT_GT(sent, static_cast<std::uint64_t>(kFrames) * 4);
  EXPECT_GT(answers, static_cast<std::uint64_t>(kFrames) / 8);  // most of the kFrames / 4 asked
  EXPECT_GT(set.counters(3).reopens, 0u);  // the reopen path ran inside the scope too
  ::close(native_rx);
  ::close(mavlink_rx);
  ::close(master);
}

}  // namespace
}  // namespace tagtruth::firmware
