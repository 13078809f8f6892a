// OutputSet's own logic — pacing, message selection, error bookkeeping, backoff, the
// TIMESYNC responder — on in-memory links (tests/support/fake_links.hpp) and a clock
// the test moves, so every figure is exact and no socket or tty is involved. The same
// set on the platform's links is tested in test_output_set.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "fake_links.hpp"
#include "output_samples.hpp"
#include "outputs/output_set.hpp"
#include "stream_text.hpp"
#include "tagtruth/core/wire/cobs.hpp"
#include "tagtruth/core/wire/mavlink.hpp"
#include "tagtruth/core/wire/telemetry_packet.hpp"

namespace tagtruth::firmware {
namespace {

using testing::Bytes;
using testing::countOf;
using testing::FakeClock;
using testing::FakeDatagramLink;
using testing::FakeLinks;
using testing::FakeSerialLink;
using testing::kMs;
using testing::readAll;
using testing::sampleFor;

OutputConfig udpNative() {
  OutputConfig c;
  c.kind = "udp";
  c.format = "native";
  c.destination = "192.0.2.1:47800";
  c.line = 7;
  return c;
}

OutputConfig udpMavlink(std::uint32_t messages) {
  OutputConfig c = udpNative();
  c.format = "mavlink";
  c.messages = messages;
  return c;
}

// The MAVLink message ids in a run of datagrams (or of serial writes), in order.
std::vector<std::uint32_t> messageIds(const std::vector<Bytes>& chunks) {
  std::vector<std::uint32_t> ids;
  core::MavlinkParser parser;
  for (const Bytes& b : chunks)
    for (const std::uint8_t byte : b)
      if (parser.push(byte)) ids.push_back(parser.message().msgid);
  return ids;
}

std::vector<core::MavlinkMessage> messagesOf(const std::vector<Bytes>& chunks, std::uint32_t id) {
  std::vector<core::MavlinkMessage> out;
  core::MavlinkParser parser;
  for (const Bytes& b : chunks)
    for (const std::uint8_t byte : b)
      if (parser.push(byte) && parser.message().msgid == id) out.push_back(parser.message());
  return out;
}

Bytes timesyncRequest(core::MavlinkEncoder& gcs, std::int64_t ts1, std::uint8_t target = 0,
                      std::int64_t tc1 = 0) {
  core::MavlinkTimesync t;
  t.ts1 = ts1;
  t.tc1 = tc1;
  t.target_system = target;
  std::array<std::uint8_t, core::kMavlinkMaxFrame> frame{};
  const std::size_t n = gcs.encode(t, frame);
  return Bytes(frame.begin(), frame.begin() + static_cast<std::ptrdiff_t>(n));
}

std::uint64_t errorsOf(const OutputCounters& c, hal::LinkError kind) {
  return c.errors[static_cast<int>(kind)];
}

// One OutputSet on fakes. Members in this order: the set goes first, before the clock
// and the links it borrows.
struct Rig {
  FakeClock clock;
  FakeLinks links;
  std::FILE* log = std::tmpfile();
  OutputSet set;
  std::uint64_t frame = 0;

  Rig() { set.setLog(log); }
  ~Rig() {
    set.setLog(nullptr);
    std::fclose(log);
  }
  bool open(const std::vector<OutputConfig>& outputs) {
    std::string error;
    const bool ok = set.open(outputs, links, clock, error);
    EXPECT_TRUE(ok) << error;
    return ok;
  }
  // Publishes `n` frames, `step_ns` apart (the clock moves before each).
  void run(int n, std::int64_t step_ns, bool initialised = true) {
    for (int i = 0; i < n; ++i) {
      clock.advance(step_ns);
      core::AttitudeSample s = sampleFor(frame++, clock.monotonicNs() - 2 * kMs, initialised);
      set.publish(s);
    }
  }
  std::string text() const { return readAll(log); }
};

// ---- configuration

TEST(OutputSetFakes, ConfigurationErrorsNameTheEntryAndItsLineAndKeepTheLinksMessage) {
  Rig rig;
  std::string error;
  OutputConfig bad = udpNative();
  bad.kind = "tcp";
  bad.line = 12;
  EXPECT_FALSE(rig.set.open({bad}, rig.links, rig.clock, error));
  EXPECT_EQ(error, "[[outputs]] entry 1 (line 12): kind 'tcp' is not one of udp, serial");
  EXPECT_TRUE(rig.links.udp_requests.empty());  // rejected before any link was asked for

  // What the platform says of a destination is passed on behind the entry and line.
  rig.links.reject_with = "destination '::1:5': put an IPv6 address in brackets";
  OutputConfig second = udpNative();
  second.line = 9;
  error.clear();
  EXPECT_FALSE(rig.set.open({udpNative(), second}, rig.links, rig.clock, error));
  EXPECT_EQ(error, "[[outputs]] entry 1 (line 7): " + rig.links.reject_with);
  EXPECT_EQ(rig.set.size(), 0);

  rig.links.reject_with.clear();
  OutputConfig serial;
  serial.kind = "serial";
  serial.format = "native";
  serial.line = 3;
  EXPECT_FALSE(rig.set.open({udpNative(), serial}, rig.links, rig.clock, error));
  EXPECT_EQ(error,
            "[[outputs]] entry 2 (line 3): a serial output needs destination = the device path "
            "(e.g. /dev/ttyUSB0)");
  EXPECT_EQ(rig.set.size(), 0);  // nothing of a half-opened set is kept
}

TEST(OutputSetFakes, AnEmptyDestinationIsLoopbackOnTheFormatsDefaultPort) {
  Rig rig;
  OutputConfig native = udpNative();
  native.destination.clear();
  OutputConfig mavlink = udpMavlink(kSendAttitude);
  mavlink.destination.clear();
  OutputConfig given = udpNative();
  ASSERT_TRUE(rig.open({native, mavlink, given}));
  ASSERT_EQ(rig.links.udp_requests.size(), 3u);
  EXPECT_EQ(rig.links.udp_requests[0].destination, "127.0.0.1");
  EXPECT_EQ(rig.links.udp_requests[0].default_port, kNativeDefaultPort);
  EXPECT_EQ(rig.links.udp_requests[1].destination, "127.0.0.1");
  EXPECT_EQ(rig.links.udp_requests[1].default_port, kMavlinkDefaultPort);
  EXPECT_EQ(rig.links.udp_requests[2].destination, "192.0.2.1:47800");
}

TEST(OutputSetFakes, StatisticsNameEachOutputByKindFormatAndDestination) {
  Rig rig;
  rig.links.multicast = true;
  OutputConfig c = udpNative();
  c.destination = "239.1.2.3:47800";
  c.packet_version = 2;
  ASSERT_TRUE(rig.open({c}));
  rig.run(3, 10 * kMs);
  std::FILE* out = std::tmpfile();
  rig.set.printStats(out);
  const std::string text = readAll(out);
  std::fclose(out);
  EXPECT_NE(text.find("output 1 (udp multicast native v2 239.1.2.3:47800, line 7): 3 frames, 3 "
                      "packets sent, 0 dropped, 0 reopens; no errors"),
            std::string::npos)
      << text;
}

// ---- pacing and encoding

TEST(OutputSetFakes, RateDividerSendsEveryNthFrameWithAContiguousPacketSequence) {
  Rig rig;
  OutputConfig c = udpNative();
  c.rate_divider = 3;
  ASSERT_TRUE(rig.open({c}));
  rig.run(10, 10 * kMs);
  const std::vector<Bytes> sent = rig.links.udp(0).sent();
  ASSERT_EQ(sent.size(), 4u);  // frames 0, 3, 6, 9
  for (std::size_t i = 0; i < sent.size(); ++i) {
    core::TelemetryPacket p;
    ASSERT_EQ(core::decodeTelemetry(sent[i], p), core::TelemetryDecodeStatus::kOk);
    EXPECT_EQ(p.frame, 3 * i);
    EXPECT_EQ(p.sequence, i);  // the packet sequence counts packets, not frames
  }
  const OutputCounters& k = rig.set.counters(0);
  EXPECT_EQ(k.frames_seen, 10u);
  EXPECT_EQ(k.sent, 4u);
  EXPECT_EQ(k.dropped, 0u);
}

TEST(OutputSetFakes, NativePacketVersionPicksTheLayoutAndStampsTheSendTime) {
  for (const int version : {1, 2}) {
    Rig rig;
    OutputConfig c = udpNative();
    c.packet_version = version;
    ASSERT_TRUE(rig.open({c}));
    rig.clock.advance(10 * kMs);
    core::AttitudeSample s = sampleFor(41, rig.clock.monotonicNs() - 3 * kMs);
    rig.set.publish(s);
    EXPECT_EQ(s.send_time_ns, rig.clock.monotonicNs());
    const std::vector<Bytes> sent = rig.links.udp(0).sent();
    ASSERT_EQ(sent.size(), 1u);
    EXPECT_EQ(sent[0].size(),
              version == 1 ? core::kTelemetryPacketSize : core::kTelemetryV2PacketSize);
    core::TelemetryPacket p;
    ASSERT_EQ(core::decodeTelemetry(sent[0], p), core::TelemetryDecodeStatus::kOk);
    EXPECT_EQ(p.version, version);
    EXPECT_EQ(p.frame, 41u);
    EXPECT_EQ(p.send_time_us, rig.clock.monotonicNs() / 1000);
    EXPECT_EQ(p.wall_offset_us, FakeClock::kWallOffsetNs / 1000);  // the set's own mapping
  }
}

TEST(OutputSetFakes, MavlinkSendsExactlyTheMessagesItsListNames) {
  struct Case {
    std::uint32_t messages;
    std::vector<std::uint32_t> first_frame;  // the heartbeats are due on the first frame
    std::vector<std::uint32_t> next_frame;   // 10 ms later
  };
  const Case cases[] = {
      {kSendHeartbeat | kSendAttitude,
       {core::kMavlinkMsgHeartbeat, core::kMavlinkMsgAttitude},
       {core::kMavlinkMsgAttitude}},
      {kSendAttitudeQuaternion,
       {core::kMavlinkMsgAttitudeQuaternion},
       {core::kMavlinkMsgAttitudeQuaternion}},
      {kSendSystemTime, {core::kMavlinkMsgSystemTime}, {}},
      {kSendOdometry, {core::kMavlinkMsgOdometry}, {core::kMavlinkMsgOdometry}},
      {kDefaultMavlinkMessages,
       {core::kMavlinkMsgHeartbeat, core::kMavlinkMsgSystemTime, core::kMavlinkMsgAttitude,
        core::kMavlinkMsgAttitudeQuaternion, core::kMavlinkMsgOdometry},
       {core::kMavlinkMsgAttitude, core::kMavlinkMsgAttitudeQuaternion, core::kMavlinkMsgOdometry}},
  };
  for (const Case& k : cases) {
    Rig rig;
    ASSERT_TRUE(rig.open({udpMavlink(k.messages)}));
    FakeDatagramLink& link = rig.links.udp(0);
    rig.run(1, 10 * kMs);
    EXPECT_EQ(messageIds(link.sent()), k.first_frame) << k.messages;
    const std::size_t after_first = link.sentCount();
    rig.run(1, 10 * kMs);
    const std::vector<Bytes> all = link.sent();
    EXPECT_EQ(messageIds({all.begin() + static_cast<std::ptrdiff_t>(after_first), all.end()}),
              k.next_frame)
        << k.messages;
    EXPECT_EQ(rig.set.counters(0).sent, all.size());
  }
}

TEST(OutputSetFakes, OdometryWaitsForTheFiltersFirstState) {
  Rig rig;
  ASSERT_TRUE(rig.open({udpMavlink(kSendOdometry | kSendAttitude)}));
  FakeDatagramLink& link = rig.links.udp(0);
  rig.run(3, 10 * kMs, /*initialised=*/false);
  EXPECT_EQ(messageIds(link.sent()), std::vector<std::uint32_t>(3, core::kMavlinkMsgAttitude));
  EXPECT_EQ(rig.set.counters(0).dropped, 0u);  // not sent is not lost
  rig.run(1, 10 * kMs, /*initialised=*/true);
  const std::vector<std::uint32_t> ids = messageIds(link.sent());
  ASSERT_EQ(ids.size(), 5u);
  EXPECT_EQ(ids[4], core::kMavlinkMsgOdometry);
}

TEST(OutputSetFakes, HeartbeatKeepsOneHertzAndSendsOneNotABurstAfterAStall) {
  Rig rig;
  ASSERT_TRUE(rig.open({udpMavlink(kSendHeartbeat)}));
  FakeDatagramLink& link = rig.links.udp(0);
  rig.run(299, 10 * kMs);  // frames at 10 ms ... 2.99 s: heartbeats at 10 ms, 1 s and 2 s
  EXPECT_EQ(link.sentCount(), 3u);
  rig.clock.advance(10'000 * kMs);  // the loop stalls for 10 s
  rig.run(50, 10 * kMs);
  EXPECT_EQ(link.sentCount(), 4u);
  rig.run(100, 10 * kMs);  // and the next one a second after that
  EXPECT_EQ(link.sentCount(), 5u);
  EXPECT_EQ(rig.set.counters(0).frames_seen, 449u);
}

TEST(OutputSetFakes, SystemTimeMapsTheMonotonicClockOntoUnixTime) {
  Rig rig;
  ASSERT_TRUE(rig.open({udpMavlink(kSendSystemTime)}));
  rig.run(1, 10 * kMs);
  const auto m = messagesOf(rig.links.udp(0).sent(), core::kMavlinkMsgSystemTime);
  ASSERT_EQ(m.size(), 1u);
  std::uint64_t unix_usec = 0;  // SYSTEM_TIME: time_unix_usec (uint64) then time_boot_ms
  std::uint32_t boot_ms = 0;
  std::memcpy(&unix_usec, m[0].payload.data(), sizeof unix_usec);  // little-endian host
  std::memcpy(&boot_ms, m[0].payload.data() + 8, sizeof boot_ms);
  EXPECT_EQ(unix_usec, static_cast<std::uint64_t>(rig.clock.wallNs() / 1000));
  EXPECT_EQ(boot_ms, core::mavlinkTimeBootMs(rig.clock.monotonicNs()));
}

// ---- errors, backoff, drops

TEST(OutputSetFakes, EachErrorKindIsCountedUnderItsKindAndReportedOnce) {
  Rig rig;
  ASSERT_TRUE(rig.open({udpNative()}));
  FakeDatagramLink& link = rig.links.udp(0);
  const hal::LinkError kinds[] = {hal::LinkError::kRefused, hal::LinkError::kUnreachable,
                                  hal::LinkError::kDeviceGone, hal::LinkError::kIo,
                                  hal::LinkError::kOther};
  std::uint64_t failed_before = 0;
  for (const hal::LinkError kind : kinds) {
    link.failSends(kind);
    const int calls_before = link.sendCalls();
    rig.run(150, 10 * kMs);  // 1.5 s: several retries with backoff
    const std::uint64_t failed = static_cast<std::uint64_t>(link.sendCalls() - calls_before);
    EXPECT_GE(failed, 3u) << hal::linkErrorName(kind);
    EXPECT_EQ(errorsOf(rig.set.counters(0), kind), failed) << hal::linkErrorName(kind);
    failed_before += failed;
    link.failSends(hal::LinkError::kNone);
    rig.run(600, 10 * kMs);  // healthy for over 5 s: the backoff starts again at 50 ms
  }
  const OutputCounters& k = rig.set.counters(0);
  std::uint64_t total = 0;
  for (const std::uint64_t e : k.errors) total += e;
  EXPECT_EQ(total, failed_before);  // no error went under a kind it is not
  EXPECT_EQ(k.sent + k.dropped, k.frames_seen);
  EXPECT_GE(k.dropped, 150u * 5);

  const std::string text = rig.text();
  for (const hal::LinkError kind : kinds) {
    const std::string name = hal::linkErrorName(kind);
    EXPECT_EQ(countOf(text, "): " + name + " ("), 1) << name << "\n" << text;
    EXPECT_NE(text.find(std::strerror(testing::errnoFor(kind))), std::string::npos) << name;
  }
  EXPECT_EQ(countOf(text, "config line 7"), 5);
  EXPECT_EQ(countOf(text, "the link is reopened with backoff"), 5);
}

TEST(OutputSetFakes, ErrorsAfterTheFirstReportAreSummarisedEveryTenSeconds) {
  Rig rig;
  ASSERT_TRUE(rig.open({udpNative()}));
  rig.links.udp(0).failSends(hal::LinkError::kRefused);
  rig.run(2'500, 10 * kMs);  // 25 s
  const std::string text = rig.text();
  EXPECT_EQ(countOf(text, "): connection refused (nobody listening) ("), 1) << text;
  EXPECT_EQ(countOf(text, "in the last 10 s"), 2) << text;
  // The summaries and the first report together account for every error.
  std::uint64_t summarised = 0;
  for (std::size_t at = text.find("(nobody listening) "); at != std::string::npos;
       at = text.find("(nobody listening) ", at + 1)) {
    const char* digits = text.c_str() + at + std::strlen("(nobody listening) ");
    if (*digits >= '0' && *digits <= '9') summarised += std::strtoull(digits, nullptr, 10);
  }
  const std::uint64_t errors = errorsOf(rig.set.counters(0), hal::LinkError::kRefused);
  EXPECT_GT(summarised, 0u);
  EXPECT_LE(summarised + 1, errors);  // the last errors may fall after the last summary
}

TEST(OutputSetFakes, ABufferFullDropsThatPacketOnlyAndDoesNotReopen) {
  Rig rig;
  ASSERT_TRUE(rig.open({udpNative()}));
  FakeDatagramLink& link = rig.links.udp(0);
  link.failSends(hal::LinkError::kWouldBlock);
  rig.run(20, 10 * kMs);
  link.failSends(hal::LinkError::kNone);
  rig.run(1, 1 * kMs);  // the next frame goes out: no backoff
  const OutputCounters& k = rig.set.counters(0);
  EXPECT_EQ(errorsOf(k, hal::LinkError::kWouldBlock), 20u);
  EXPECT_EQ(k.dropped, 20u);
  EXPECT_EQ(k.sent, 1u);
  EXPECT_EQ(k.reopens, 0u);
  EXPECT_EQ(link.reopenCalls(), 1);  // the first open only
  const std::string text = rig.text();
  EXPECT_EQ(countOf(text, "packets are dropped while the device does not drain"), 1) << text;
}

// The reopen attempts of a link that fails again on each first send: 50 ms after the
// failure, then 100, 200, ... up to 2 s between attempts.
TEST(OutputSetFakes, ReopenBacksOffExponentiallyUpToTwoSeconds) {
  Rig rig;
  ASSERT_TRUE(rig.open({udpNative()}));
  FakeDatagramLink& link = rig.links.udp(0);
  link.failSends(hal::LinkError::kRefused);
  const std::int64_t t0 = rig.clock.monotonicNs();
  std::vector<std::int64_t> attempts_ms;
  int reopens_seen = link.reopenCalls();
  for (int i = 0; i < 12'000; ++i) {  // 12 s in 1 ms frames
    rig.run(1, 1 * kMs);
    if (link.reopenCalls() != reopens_seen) {
      reopens_seen = link.reopenCalls();
      attempts_ms.push_back((rig.clock.monotonicNs() - t0) / kMs);
    }
  }
  // First failure at 1 ms.
  const std::vector<std::int64_t> expected = {51,   151,  351,  751,  1551,
                                              3151, 5151, 7151, 9151, 11151};
  EXPECT_EQ(attempts_ms, expected);
  const OutputCounters& k = rig.set.counters(0);
  EXPECT_EQ(k.reopens, expected.size());  // each reopen succeeded; the send after it failed
  EXPECT_EQ(errorsOf(k, hal::LinkError::kRefused), expected.size() + 1);
  EXPECT_EQ(k.sent + k.dropped, 12'000u);
}

TEST(OutputSetFakes, BackoffStartsAgainOnlyAfterTheLinkStayedHealthyFiveSeconds) {
  // Fails, heals, fails again after `healthy_ms`: the time to the next attempt.
  auto retryAfterSecondFailure = [](int healthy_ms) {
    Rig rig;
    EXPECT_TRUE(rig.open({udpNative()}));
    FakeDatagramLink& link = rig.links.udp(0);
    link.failSends(hal::LinkError::kRefused);
    rig.run(400, 1 * kMs);  // attempts at 51, 151, 351: the next step is 400 ms
    link.failSends(hal::LinkError::kNone);
    rig.run(400, 1 * kMs);  // the attempt at 751 ms succeeds
    EXPECT_EQ(rig.set.counters(0).reopens, 4u);
    rig.run(healthy_ms, 1 * kMs);
    link.failSends(hal::LinkError::kRefused);
    const int before = link.reopenCalls();
    rig.run(1, 1 * kMs);  // fails here
    const std::int64_t failed_at = rig.clock.monotonicNs();
    for (int i = 0; i < 5'000 && link.reopenCalls() == before; ++i) rig.run(1, 1 * kMs);
    return (rig.clock.monotonicNs() - failed_at) / kMs;
  };
  EXPECT_EQ(retryAfterSecondFailure(6'000), 50);   // a healthy link starts again at 50 ms
  EXPECT_EQ(retryAfterSecondFailure(1'000), 800);  // a flapping one keeps backing off
}

TEST(OutputSetFakes, AFirstOpenThatFailsIsRetriedNotAConfigurationError) {
  Rig rig;
  rig.links.nextUdp().failReopens(hal::LinkError::kUnreachable);
  ASSERT_TRUE(rig.open({udpNative()}));  // a route may appear later
  FakeDatagramLink& link = rig.links.udp(0);
  EXPECT_EQ(errorsOf(rig.set.counters(0), hal::LinkError::kUnreachable), 1u);
  rig.run(5, 10 * kMs);  // the attempt at 50 ms fails too: next at 150 ms
  EXPECT_EQ(link.reopenCalls(), 2);
  EXPECT_EQ(errorsOf(rig.set.counters(0), hal::LinkError::kUnreachable), 2u);
  link.failReopens(hal::LinkError::kNone);
  rig.run(9, 10 * kMs);  // 140 ms: still waiting
  EXPECT_EQ(link.reopenCalls(), 2);
  rig.run(1, 10 * kMs);  // 150 ms: opens and sends
  const OutputCounters& k = rig.set.counters(0);
  EXPECT_EQ(k.reopens, 1u);
  EXPECT_EQ(k.sent, 1u);
  EXPECT_EQ(k.dropped, 14u);
  EXPECT_EQ(link.sentCount(), 1u);
  EXPECT_EQ(link.sendCalls(), 1);  // nothing was sent on the closed link
}

TEST(OutputSetFakes, EveryMavlinkMessageLostIsCountedAsDropped) {
  Rig rig;
  rig.set.setLog(nullptr);
  ASSERT_TRUE(rig.open(
      {udpMavlink(kSendHeartbeat | kSendSystemTime | kSendAttitude | kSendAttitudeQuaternion)}));
  FakeDatagramLink& link = rig.links.udp(0);
  link.failSends(hal::LinkError::kIo);
  rig.run(300, 10 * kMs);  // down for 3 s
  link.failSends(hal::LinkError::kNone);
  rig.run(299, 10 * kMs);
  // 599 frames of 2 messages; at 10 ms, 1 s, ... 5 s 2 periodic ones.
  const OutputCounters& k = rig.set.counters(0);
  EXPECT_EQ(k.sent, link.sentCount());
  EXPECT_EQ(k.sent + k.dropped, 599u * 2 + 6u * 2);
  EXPECT_GT(k.sent, 500u);
}

// ---- TIMESYNC

TEST(OutputSetFakes, TimesyncRequestIsAnsweredAtOnceThroughTheLink) {
  Rig rig;
  OutputConfig c = udpMavlink(kSendHeartbeat | kAnswerTimesync);
  c.system_id = 5;
  ASSERT_TRUE(rig.open({c}));
  FakeDatagramLink& link = rig.links.udp(0);
  core::MavlinkEncoder gcs(255, 190);
  // Ignored: a request for another system, and an answer (tc1 != 0).
  link.inject(timesyncRequest(gcs, 111, 77));
  link.inject(timesyncRequest(gcs, 222, 0, 42));
  constexpr int kRequests = 20;
  std::vector<double> wait_us;
  for (int i = 0; i < kRequests; ++i) {
    const std::int64_t ts1 = 3'000'000'000'000 + i;
    const auto t0 = std::chrono::steady_clock::now();
    link.inject(timesyncRequest(gcs, ts1, i % 2 ? 5 : 0));
    ASSERT_TRUE(link.waitForSent(static_cast<std::size_t>(i) + 1, std::chrono::seconds(2))) << i;
    wait_us.push_back(
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    const auto answers = messagesOf(link.sent(), core::kMavlinkMsgTimesync);
    ASSERT_EQ(answers.size(), static_cast<std::size_t>(i) + 1);
    const core::MavlinkTimesync a = core::decodeMavlinkTimesync(answers.back());
    EXPECT_EQ(a.ts1, ts1);
    // The fake clock stands still: received and answered at the same instant.
    EXPECT_EQ(a.tc1, rig.clock.monotonicNs());
    EXPECT_EQ(a.target_system, 255);
    EXPECT_EQ(a.target_component, 190);
    EXPECT_EQ(answers.back().sysid, 5);
    EXPECT_EQ(answers.back().compid, 197);
  }
  // The answer counts once it is sent: give the responder the moment after its send.
  for (int i = 0; i < 1'000 && rig.set.timesyncAnswers(0) < kRequests; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  EXPECT_EQ(rig.set.timesyncAnswers(0), static_cast<std::uint64_t>(kRequests));
  EXPECT_EQ(link.sentCount(), static_cast<std::size_t>(kRequests));  // nothing else answered
  std::sort(wait_us.begin(), wait_us.end());
  std::printf("TIMESYNC on the fake link, %d requests: answered after p50 %.1f us, max %.1f us\n",
              kRequests, wait_us[kRequests / 2], wait_us.back());
  // The responder waits on the link, not on a timer: a poll every 50 ms would make the
  // median wait about 25 ms.
  EXPECT_LT(wait_us[kRequests / 2], 10'000.0);
}

TEST(OutputSetFakes, AnErrorTheResponderReadsIsCountedAndBackedOffLikeASendError) {
  Rig rig;
  ASSERT_TRUE(rig.open({udpMavlink(kSendAttitude | kAnswerTimesync)}));
  FakeDatagramLink& link = rig.links.udp(0);
  link.failNextReceive(hal::LinkError::kRefused);  // ICMP port unreachable, read first
  for (int i = 0; i < 2'000 && link.receiveErrorPending(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  ASSERT_FALSE(link.receiveErrorPending()) << "the responder never read";
  rig.run(1, 10 * kMs);  // this frame's message is lost to that error
  const OutputCounters& k = rig.set.counters(0);
  EXPECT_EQ(errorsOf(k, hal::LinkError::kRefused), 1u);
  EXPECT_EQ(k.dropped, 1u);
  EXPECT_EQ(link.sendCalls(), 0);
  rig.run(5, 10 * kMs);  // 50 ms later: reopened, sending again
  EXPECT_EQ(k.reopens, 1u);
  EXPECT_EQ(link.reopenCalls(), 2);
  EXPECT_EQ(k.sent, 1u);
  EXPECT_EQ(k.dropped, 5u);
}

// ---- serial

// Splits a byte stream at 0x00 and decodes each COBS frame as a native packet.
std::vector<core::TelemetryPacket> decodeStream(const Bytes& stream, int& bad) {
  std::vector<core::TelemetryPacket> out;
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
      out.push_back(p);
    } else {
      ++bad;
    }
    frame.clear();
  }
  return out;
}

TEST(OutputSetFakes, SerialNativeWritesOneCobsFramePerPacketAndADelimiterAfterEachOpen) {
  Rig rig;
  OutputConfig c;
  c.kind = "serial";
  c.format = "native";
  c.destination = "/dev/ttyFAKE0";
  ASSERT_TRUE(rig.open({c}));
  FakeSerialLink& port = rig.links.serial(0);
  rig.run(3, 10 * kMs);
  port.failWrites(hal::LinkError::kDeviceGone);  // unplugged
  rig.run(2, 10 * kMs);
  port.failWrites(hal::LinkError::kNone);
  rig.run(5, 10 * kMs);  // replugged: reopened by the attempt 50 ms after the failure

  const std::vector<Bytes> writes = port.writes();
  // A delimiter after the first open and after the reopen ends any half frame a reader
  // holds; every other write is one whole frame ending in the delimiter.
  ASSERT_GE(writes.size(), 2u);
  EXPECT_EQ(writes[0], Bytes{core::kCobsDelimiter});
  int delimiters_alone = 0;
  for (const Bytes& w : writes) {
    ASSERT_FALSE(w.empty());
    EXPECT_EQ(w.back(), core::kCobsDelimiter);
    EXPECT_EQ(std::count(w.begin(), w.end(), core::kCobsDelimiter), 1);
    delimiters_alone += w.size() == 1;
  }
  EXPECT_EQ(delimiters_alone, 2);
  int bad = 0;
  const std::vector<core::TelemetryPacket> packets = decodeStream(port.stream(), bad);
  EXPECT_EQ(bad, 0);
  const OutputCounters& k = rig.set.counters(0);
  ASSERT_EQ(packets.size(), k.sent);
  EXPECT_EQ(k.sent, 3u + 2u);  // frames 0-2, then 8 and 9 after the reopen at 90 ms
  EXPECT_EQ(packets.back().frame, 9u);
  for (std::size_t i = 0; i < packets.size(); ++i) EXPECT_EQ(packets[i].sequence, i);
  EXPECT_EQ(k.reopens, 1u);
  EXPECT_EQ(errorsOf(k, hal::LinkError::kDeviceGone), 1u);
  EXPECT_GE(port.flushCalls(), 5);  // queued bytes are pushed on before each frame
}

TEST(OutputSetFakes, SerialMavlinkAnswersTimesyncSplitAcrossReads) {
  Rig rig;
  OutputConfig c;
  c.kind = "serial";
  c.format = "mavlink";
  c.destination = "/dev/ttyFAKE0";
  c.messages = kSendAttitude | kAnswerTimesync;
  ASSERT_TRUE(rig.open({c}));
  FakeSerialLink& port = rig.links.serial(0);
  core::MavlinkEncoder gcs(255, 190);
  const Bytes request = timesyncRequest(gcs, 987'654'321);
  port.inject({request.begin(), request.begin() + 5});  // the line delivers it in two reads
  std::this_thread::sleep_for(std::chrono::milliseconds(5));
  port.inject({request.begin() + 5, request.end()});
  ASSERT_TRUE(port.waitForWrites(1, std::chrono::seconds(2)));
  const auto answers = messagesOf(port.writes(), core::kMavlinkMsgTimesync);
  ASSERT_EQ(answers.size(), 1u);
  EXPECT_EQ(core::decodeMavlinkTimesync(answers[0]).ts1, 987'654'321);
  for (int i = 0; i < 1'000 && rig.set.timesyncAnswers(0) < 1; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  EXPECT_EQ(rig.set.timesyncAnswers(0), 1u);
}

}  // namespace
}  // namespace tagtruth::firmware
